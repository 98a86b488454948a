"""What a replay and a live run are asked to do: :class:`ReplayConfig`, :class:`RunConfig`.

The one home of their defaults and limits.  Light on purpose: it imports the standard
library, :mod:`grasplog.schemas.ground` and :mod:`grasplog.recorder.config` only, so ``grasplog replay
--help`` and ``grasplog run --help`` show the defaults without importing numpy or the
learning libraries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from grasplog.recorder.bin import BIN_MODES, DEFAULT_REFILL, RefillRule
from grasplog.recorder.config import SCENE_VERSION, SceneParams, check_scene_version
from grasplog.schemas.ground.errors import ConfigError
from grasplog.schemas.ground.pool import BACKENDS, address_needs_ray

PROTOCOLS = ("crossfit", "paper")
CLASSIFIERS = ("rvm", "logistic", "hgb")
FEATURE_SETS = ("state", "prefix")
CALIBRATIONS = ("platt", "none")
SEARCHES = ("exact", "evolutionary", "stopping")
#: the paper protocol's train / tune / held-out fractions and cut-off search, when not given
PAPER_SPLIT = (0.5, 0.25, 0.25)
PAPER_SEARCH = "exact"


def check_abort_cost(R: float) -> None:
    """R must be a finite number >= 0 (the abort cost, in units of T)."""
    if not math.isfinite(R) or R < 0:
        raise ConfigError(
            "abort_cost", "must be a finite number >= 0 (in units of the grasp duration T)"
        )


def check_bootstrap(resamples: int) -> None:
    """The bootstrap resamples must be >= 0."""
    if resamples < 0:
        raise ConfigError("bootstrap", "must be >= 0 (0 turns the confidence intervals off)")


#: resamples of every bootstrap interval of tau (Table I, a reapplied policy, a live run)
BOOTSTRAP = 1000


@dataclass(frozen=True)
class ReplayConfig:
    """Options of ``grasplog replay``.

    ``protocol="crossfit"`` (default): a held-out share of the grasps is set aside; every
    other grasp is cross-fitted (``folds`` models per abort point) and gets p_i from a
    model that did not train on it; the policy and its cut-offs are chosen by
    cross-validation on those grasps (:mod:`grasplog.replay.policy`).  ``protocol="paper"``:
    Section V as the paper did it -- ``split`` into train / tune / held-out, one model per
    abort point on the raw prefix, cut-offs searched by ``search`` on the tuning grasps.
    ``split`` and ``search`` belong to the paper protocol: given with ``crossfit`` they
    are a :class:`ConfigError`; not given, they are :data:`PAPER_SPLIT` and
    :data:`PAPER_SEARCH` (filled in, so ``dataclasses.replace`` of a paper config to
    ``crossfit`` passes ``split=None, search=None``).
    """

    abort_points: tuple[int, ...] = (1, 2, 4, 8, 16, 32, 64)  # the n of Table I
    abort_cost: float = 0.0  # R, in units of the grasp duration T
    split: tuple[float, float, float] | None = None  # paper: train, tune, held-out
    search: str | None = None  # paper: "exact" | "evolutionary" | "stopping"
    classifier: str = "rvm"  # "rvm" | "logistic" | "hgb"
    variance: float | None = None  # PCA retained variance (None: 0.99 state, 0.95 prefix)
    seed: int = 0  # split, folds and evolutionary-search seed
    bootstrap: int = BOOTSTRAP  # bootstrap resamples for confidence intervals
    protocol: str = "crossfit"
    features: str | None = None  # None: "state" for crossfit, "prefix" for paper
    holdout: float = 0.25  # crossfit: share of grasps that neither train, tune nor choose
    folds: int = 5  # crossfit: cross-fitting folds
    compare: str | None = None  # crossfit: also fit this classifier for the information curve
    calibration: str = "platt"  # crossfit: "platt" (inner out-of-fold Platt scaling) | "none"
    workers: int = 0  # processes fitting models (0 = one per core)
    backend: str = "local"  # "local" (joblib processes) | "ray" (tasks on a Ray cluster)
    address: str | None = None  # ray: the cluster to join (None: a local Ray instance)

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise ConfigError("protocol", f"must be one of {', '.join(PROTOCOLS)}")
        if not self.abort_points or any(int(n) != n or n < 1 for n in self.abort_points):
            raise ConfigError("abort_points", "must be positive integers, e.g. 1,2,4,8")
        check_abort_cost(self.abort_cost)
        given = [name for name in ("split", "search") if getattr(self, name) is not None]
        split = PAPER_SPLIT if self.split is None else self.split
        if (
            len(split) != 3
            or any(not math.isfinite(f) or f < 0 for f in split)
            or abs(sum(split) - 1) > 1e-6
        ):
            raise ConfigError(
                "split", "needs three non-negative fractions summing to 1, e.g. 0.5,0.25,0.25"
            )
        if split[0] <= 0 or split[1] <= 0:
            raise ConfigError("split", "needs training and tuning grasps (first two fractions > 0)")
        if given and self.protocol == "crossfit":
            raise ConfigError(
                given[0],
                "belongs to the paper's protocol (the cross-fitted protocol takes holdout and "
                "folds and chooses the cut-off policy by cross-validation)",
                add={"protocol": "paper"},
            )
        object.__setattr__(self, "split", split)  # frozen: the paper's defaults filled in
        object.__setattr__(self, "search", self.search or PAPER_SEARCH)
        if self.variance is not None and not 0 < self.variance <= 1:
            raise ConfigError("variance", "must be in (0, 1]")
        check_bootstrap(self.bootstrap)
        if not 0 <= self.holdout < 1:
            raise ConfigError("holdout", "must be in [0, 1), e.g. 0.25")
        if not 2 <= self.folds <= 20:
            raise ConfigError("folds", "must be between 2 and 20")
        if self.calibration not in CALIBRATIONS:
            raise ConfigError("calibration", "must be 'platt' or 'none'")
        if self.workers < 0:
            raise ConfigError("workers", "must be >= 0 (0 = one per core)")
        if self.backend not in BACKENDS:
            raise ConfigError("backend", "must be 'local' or 'ray'")
        if self.address and self.backend != "ray":
            raise address_needs_ray()

    @property
    def feature_set(self) -> str:
        return self.features or ("state" if self.protocol == "crossfit" else "prefix")

    @property
    def pca_variance(self) -> float:
        if self.variance is not None:
            return self.variance
        return 0.99 if self.feature_set == "state" else 0.95


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """Options of ``grasplog run``."""

    out: Path
    successes: int = 100  # stop after these (finished tasks with a post-grasp task)
    seed: int = 0
    scene: SceneParams
    policy: dict  # what session.json records of the policy ({"kind": "never"} or models)
    bin: str = "fresh"
    max_attempts: int | None = None  # default: 20 per success + 100
    task: dict | None = None  # what session.json records of the post-grasp stage (--task)
    refill: str = DEFAULT_REFILL  # sequential bin: the refill rule (recorder/bin.py)
    scene_version: int = SCENE_VERSION  # the simulation: the policy's (recorder/physics.py)

    def __post_init__(self) -> None:
        check_scene_version(self.scene_version)
        if self.successes < 1:
            raise ConfigError("successes", "must be at least 1")
        if self.bin not in BIN_MODES:
            raise ConfigError("bin", f"must be one of {', '.join(BIN_MODES)}")
        RefillRule.parse(self.refill)  # a ConfigError if it is not a rule
        if self.bin == "fresh" and self.refill != DEFAULT_REFILL:
            raise ConfigError("refill", "belongs to a sequential bin", add={"bin": "sequential"})
        if self.max_attempts is not None and self.max_attempts < 1:
            raise ConfigError("max_attempts", "must be at least 1")

    @property
    def refill_rule(self) -> RefillRule:
        return RefillRule.parse(self.refill)

    @property
    def attempt_limit(self) -> int:
        return self.max_attempts or 20 * self.successes + 100
