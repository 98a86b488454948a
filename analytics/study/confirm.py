"""The confirmation: the best motion of a study and the default motion, each re-recorded
on a fresh seed and judged by the same replay protocol, compared with their 95% CIs.

The trials chose the best motion on their own grasps, so its trial value is biased
towards luck (the winner's curse); only grasps recorded after the choice can say whether
it beats the default.  Both arms use the same fresh seed (the same settled bins and
noise draws), which no trial used.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import optuna
from grasplog.analytics.stats import wilson_interval
from grasplog.analytics.study.config import (
    CONFIRM_DIR,
    CONFIRMATION_FILE,
    StudyConfig,
    derived_seed,
)
from grasplog.analytics.study.motion import motion_of, with_motion
from grasplog.analytics.study.session import Judged, judge, record_until, recorded_counts
from grasplog.schemas.ground.files import atomic_json
from grasplog.schemas.ground.pool import Backend
from grasplog.schemas.ground.progress import Progress, report

ARMS = ("best", "default")


@dataclass
class Confirmation:
    """The two arms and the verdict."""

    grasps: int  # per arm
    seed: int
    best_trial: int  # the trial number whose motion is the best arm
    objective: str
    arms: dict  # arm -> {"motion": {...}, "judged": Judged.as_dict(), "f_ci": [lo, hi]}
    beats: bool  # the best beats the default beyond noise (95% CIs apart)
    verdict: str  # one line saying so, or saying that it does not
    recorded: int = 0  # grasps simulated by this call

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d.pop("recorded")
        return d


def verdict(objective: str, best: dict, default: dict) -> tuple[bool, str]:
    """Whether the best arm beats the default beyond noise: its 95% CI lies entirely on
    the better side of the default's (seconds to success with abort, or f)."""
    if objective == "time":
        b, d = best["judged"], default["judged"]
        b_lo, b_hi = b["seconds_ci"]
        d_lo, d_hi = d["seconds_ci"]
        what = (
            f"best {b['seconds']:.2f} s [{b_lo:.2f}, {b_hi:.2f}] vs default "
            f"{d['seconds']:.2f} s [{d_lo:.2f}, {d_hi:.2f}] to a success with abort"
        )
        beats = math.isfinite(b_hi) and b_hi < d_lo
    else:
        b_lo, b_hi = best["f_ci"]
        d_lo, d_hi = default["f_ci"]
        what = (
            f"best f = {best['judged']['successes'] / best['judged']['grasps']:.3f} "
            f"[{b_lo:.3f}, {b_hi:.3f}] vs default "
            f"f = {default['judged']['successes'] / default['judged']['grasps']:.3f} "
            f"[{d_lo:.3f}, {d_hi:.3f}]"
        )
        beats = b_lo > d_hi
    if beats:
        return True, f"the best motion beats the default beyond noise: {what} (95% CIs apart)"
    return False, f"the best motion does not beat the default beyond noise: {what} (CIs overlap)"


def _arm(cfg: StudyConfig, name: str, motion: dict, seed: int, backend, progress) -> tuple:
    out = Path(cfg.out) / CONFIRM_DIR / name
    scene = with_motion(cfg.world, motion)
    before, _ = recorded_counts(out)
    stage = f"confirm {name}"

    def on_grasp(_g: int, _n: int) -> None:
        on_grasp.done += 1
        report(progress, on_grasp.done, cfg.confirm, stage)

    on_grasp.done = before
    if before < cfg.confirm:
        record_until(out, cfg.confirm, seed, scene, cfg.workers, backend, on_grasp)
    judged: Judged = judge(out, cfg.replay_for(scene.grasp_duration))
    arm = {
        "motion": motion,
        "session": str(out.relative_to(cfg.out)),
        "judged": judged.as_dict(),
        "f_ci": list(wilson_interval(judged.successes, judged.grasps)),
    }
    return arm, judged.grasps - before


def confirm_best(
    cfg: StudyConfig,
    best: optuna.trial.FrozenTrial,
    backend: Backend | None = None,
    progress: Progress | None = None,
) -> Confirmation:
    """Record and judge the best trial's motion and the default motion on ``cfg.confirm``
    fresh grasps each; the result is also written to ``OUT/confirmation.json``.

    A confirmation already written for the same best trial and grasp count is read back;
    a killed one resumes its recordings.  Raises ``DataError`` when an arm's grasps
    cannot support the replay protocol (confirm on more grasps).
    """
    path = Path(cfg.out) / CONFIRMATION_FILE
    if path.exists():
        try:
            saved = json.loads(path.read_text())
            if saved["best_trial"] == best.number and saved["grasps"] == cfg.confirm:
                return Confirmation(**saved)
        except (OSError, ValueError, KeyError, TypeError):
            pass  # unreadable or of another best: confirmed again
    seed = derived_seed(cfg.seed, "confirm")
    names = [r.name for r in cfg.params]
    motions = {"best": dict(best.params), "default": motion_of(cfg.world, names)}
    arms, recorded = {}, 0
    for name in ARMS:
        arms[name], n = _arm(cfg, name, motions[name], seed, backend, progress)
        recorded += n
    beats, line = verdict(cfg.objective, arms["best"], arms["default"])
    result = Confirmation(
        grasps=cfg.confirm, seed=seed, best_trial=best.number, objective=cfg.objective,
        arms=arms, beats=beats, verdict=line,
    )  # fmt: skip
    atomic_json(path, json.loads(json.dumps(result.as_dict(), default=float)))
    result.recorded = recorded
    return result
