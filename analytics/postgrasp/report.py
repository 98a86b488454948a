"""The plain-text report of a post-grasp evaluation (post-grasp paper, Sec. III, Fig. 4).

Per task and decision rule: the calibration table (Fig. 4 centre) and the success under
rejection (Fig. 4 right), each rule scored with its own predicted probabilities.
"""

from __future__ import annotations

import numpy as np
from grasplog.analytics.postgrasp.config import task_eps
from grasplog.analytics.postgrasp.decision import MOST_LIKELY
from grasplog.analytics.postgrasp.results import PostgraspEvaluation, RuleResult
from grasplog.schemas.ground.text import ASCII_DASH, number


def _f(v: float, spec: str = ".3f") -> str:
    return number(v, spec, dash=ASCII_DASH)


def _render_rule(r: RuleResult, threshold: float) -> list[str]:
    c, rc = r.calibration, r.rejection
    lines = [
        f"  {r.rule}: success {_f(r.success_rate)} executing all, "
        f"{_f(r.accepted_success_rate)} of {int((~r.aborted).sum())} not aborted at "
        f"{threshold}; ECE {_f(c.ece)}",
        "    bin          n   predicted  observed [95% CI]",
    ]
    for b in np.flatnonzero(c.count):
        lines.append(
            f"    {c.edges[b]:.1f}-{c.edges[b + 1]:.1f}  {int(c.count[b]):5d}   "
            f"{c.mean_predicted[b]:.3f}      {c.observed_rate[b]:.3f} "
            f"[{c.ci_low[b]:.2f}, {c.ci_high[b]:.2f}]"
        )
    lines.append(
        "    success rejecting "
        + ", ".join(
            f"{int(100 * f)}%: {_f(s)} (n={int(n)})"
            for f, s, n in zip(rc.fractions, rc.success_rate, rc.n_accepted, strict=True)
        )
    )
    return lines


def render_report(ev: PostgraspEvaluation) -> str:
    """Plain-text report: per task, both rules' calibration (Fig. 4 centre) and rejection
    curve (Fig. 4 right), each scored with its own predicted probabilities."""
    cfg = ev.config
    lines = [
        f"post-grasp evaluation: {ev.n_single} single-marker grasps, "
        f"{len(ev.sensing_ids)} sensing, {len(ev.validation_ids)} validation; "
        f"{cfg.n_trials} trials/task, grid {cfg.grid_shape}, "
        f"seed {cfg.seed}, {cfg.labels} labels, {ev.seconds:.1f} s",
        f"  grid {tuple(round(v, 4) for v in ev.grid.lower)} .. "
        f"{tuple(round(v, 4) for v in ev.grid.upper)}; {ev.n_outside_grid} sensing grasps "
        "outside the grid left out of the fit",
    ]
    if ev.notes:
        lines.append("  " + ", ".join(f"{k.replace('_', ' ')}: {v}" for k, v in ev.notes.items()))
    if ev.timings:
        lines.append(
            "  timings: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in ev.timings.items())
        )
    for task, te in ev.tasks.items():
        lines.append(
            f"{task}: {len(te.trials.outcomes)} trials with eps +-"
            f"{task_eps(cfg.eps_half_width, task)} succeeded {te.trials.success_rate:.3f}, "
            f"phi(0) = {te.phi0:.3f}"
        )
        lines += _render_rule(te.belief, cfg.threshold)
        lines += _render_rule(te.most_likely, cfg.threshold)
        lines.append(
            f"    {MOST_LIKELY} action, Eq. 3 belief probability: mean "
            f"{_f(float(np.mean(te.most_likely.belief_probability)))} "
            f"(belief rule: {_f(float(np.mean(te.belief.predicted)))})"
        )
    return "\n".join(lines)
