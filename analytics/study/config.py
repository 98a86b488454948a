"""What ``grasplog study`` is asked to do: :class:`StudyConfig`, the one home of its defaults.

Light on purpose (the standard library and the light config modules only), so
``grasplog study --help`` shows the defaults without importing Optuna or MuJoCo.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

from grasplog.analytics.study.motion import ParamRange
from grasplog.recorder.config import MAX_GRASPS, SceneParams
from grasplog.replay.config import ReplayConfig
from grasplog.schemas.ground.errors import ConfigError
from grasplog.schemas.ground.pool import BACKENDS, address_needs_ray

OBJECTIVES = ("time", "success")
STUDY_FILE = "study.json"
DB_FILE = "study.db"
TRIALS_DIR = "trials"
CONFIRM_DIR = "confirm"
CONFIRMATION_FILE = "confirmation.json"


def derived_seed(seed: int, *what) -> int:
    """A seed of its own for ``what`` (a trial index, ``"confirm"``...) under the study
    ``seed``: the first 31 bits of a BLAKE2b hash, the same on every machine."""
    key = ":".join(str(w) for w in (seed, *what)).encode()
    return int.from_bytes(hashlib.blake2b(key, digest_size=8).digest(), "big") >> 33


@dataclass(frozen=True)
class StudyConfig:
    """Options of ``grasplog study``.

    Every trial is a session of ``grasps`` grasps of one motion, recorded in chunks of
    ``chunk`` grasps (the pruner looks after each); its value is the expected seconds to
    a successful grasp with the recommended abort policy on the held-out grasps of the
    replay protocol ``replay`` (``objective="time"``, minimised) or the success rate f
    (``"success"``, maximised).  ``world`` is the scene the motions are tried in (the
    library's; the command uses the scene version's defaults); its motion fields are the
    default motion that the confirmation compares the best one with.
    """

    out: Path  # the study directory
    params: tuple[ParamRange, ...]  # the motion parameters searched, and their ranges
    trials: int = 30  # trials to finish (complete, pruned or failed on their data)
    grasps: int = 200  # grasps per trial (pruned trials stop earlier)
    objective: str = "time"  # "time" (seconds to success, with abort) | "success" (f)
    storage: str | None = None  # SQLAlchemy URL (None: sqlite:///OUT/study.db)
    seed: int = 0  # the study seed: the sampler's, and every trial's recording seed
    chunk: int = 50  # grasps between two reports to the pruner
    prune: bool = True  # stop trials that are already much worse (pruner.py)
    startup_trials: int = 5  # trials finished before the pruner may stop one
    confirm: int = 1000  # grasps per motion in the confirmation (0: none)
    abort_cost: float = 0.0  # R in seconds (the abort motion), the same for every motion
    workers: int = 0  # worker processes recording grasps and fitting models (0: per core)
    backend: str = "local"  # "local" | "ray"
    address: str | None = None  # ray: the cluster to join
    replay: ReplayConfig = field(default_factory=ReplayConfig)  # the protocol of each trial
    world: SceneParams = SceneParams()

    def __post_init__(self) -> None:
        if not self.params:
            raise ConfigError("params", "needs at least one motion parameter")
        if self.objective not in OBJECTIVES:
            raise ConfigError("objective", f"must be one of {', '.join(OBJECTIVES)}")
        if not 1 <= self.trials <= 10_000:
            raise ConfigError("trials", f"must be between 1 and 10000 (got {self.trials})")
        if not 1 <= self.grasps <= MAX_GRASPS:
            raise ConfigError("grasps", f"must be between 1 and {MAX_GRASPS} (got {self.grasps})")
        if self.chunk < 1:
            raise ConfigError("chunk", f"must be at least 1 grasp (got {self.chunk})")
        if self.startup_trials < 0:
            raise ConfigError("startup_trials", "must be 0 or more")
        if not 0 <= self.confirm <= MAX_GRASPS:
            raise ConfigError("confirm", f"must be between 0 and {MAX_GRASPS} (got {self.confirm})")
        if self.seed < 0:
            raise ConfigError("seed", f"must be a non-negative integer (got {self.seed})")
        if not math.isfinite(self.abort_cost) or self.abort_cost < 0:
            raise ConfigError("abort_cost", "must be a finite number of seconds >= 0")
        if self.workers < 0:
            raise ConfigError("workers", "must be >= 0 (0 = one per core)")
        if self.backend not in BACKENDS:
            raise ConfigError("backend", f"must be one of {', '.join(BACKENDS)}")
        if self.address and self.backend != "ray":
            raise address_needs_ray()
        if self.replay.protocol != "crossfit" or self.replay.holdout <= 0:
            raise ConfigError(
                "protocol",
                "a study judges every motion on held-out grasps: it needs the cross-fitted "
                "protocol with a held-out share above 0",
            )

    @property
    def direction(self) -> str:
        return "minimize" if self.objective == "time" else "maximize"

    @property
    def storage_url(self) -> str:
        """The SQLAlchemy URL of the study's storage."""
        return self.storage or f"sqlite:///{(Path(self.out) / DB_FILE).resolve()}"

    @property
    def study_name(self) -> str:
        """The name of a new study: one study per SQLite file by default (so the directory
        may move), named after the directory in a storage given by URL (study.json keeps
        the name a study was created with)."""
        if self.storage is None:
            return "grasplog-study"
        return f"grasplog-study-{Path(self.out).resolve().name}"

    def replay_for(self, T: float) -> ReplayConfig:
        """The replay protocol of a motion whose grasp lasts ``T`` seconds: the abort cost
        R in units of that T (the same seconds are more or less of a shorter motion)."""
        return dataclasses.replace(
            self.replay, abort_cost=self.abort_cost / T, workers=self.workers, split=None,
            search=None, backend=self.backend, address=self.address,
        )  # fmt: skip

    def settings(self) -> dict:
        """What a resumed study must share with the one in ``out`` (``trials`` and
        ``confirm`` may change: a study may be extended and confirmed again)."""
        replay = dataclasses.asdict(self.replay)
        for k in ("workers", "backend", "address"):
            replay.pop(k)
        return {
            "params": [r.spec() for r in self.params],
            "grasps": self.grasps,
            "objective": self.objective,
            "seed": self.seed,
            "chunk": self.chunk,
            "prune": self.prune,
            "startup_trials": self.startup_trials,
            "abort_cost": self.abort_cost,
            "replay": replay,
            "world": self.world.to_dict(),
        }
