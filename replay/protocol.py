"""The Section V protocol of the abort paper on recorded grasps: fit M_i, choose cut-offs,
test on fresh grasps.

``crossfit`` (the default) cross-fits the M_i and chooses a policy by cross-validation,
measuring it once on held-out grasps; ``paper`` splits train / tune / held-out as the paper
did and searches the cut-offs on Prop. 1 with the P_i of Eq. 5 (abort paper).  Both are
described in docs/replay.md, "The protocols".  Pure computation on arrays; loading sessions
and saving artefacts is :mod:`grasplog.replay.artifacts`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
from grasplog.replay.chain import (
    abort_indices,
    baseline_expected_time,
    expected_time,
    improvement,
    reach_from_aborts,
    simulate_chain,
    transition_from_reach,
)
from grasplog.replay.config import BOOTSTRAP, ReplayConfig
from grasplog.replay.information import information_curve
from grasplog.replay.models import AbortPointModels
from grasplog.replay.policy import choose
from grasplog.replay.thresholds import search
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.progress import Progress, in_stage, report
from grasplog.schemas.ground.stats import percentile_interval

SPLITS = ("train", "tune", "holdout")
MIN_PER_SPLIT = 4  # grasps of each outcome class a split needs


@dataclass
class Split:
    """Indices into the session arrays of each part of the protocol."""

    train: np.ndarray
    tune: np.ndarray
    holdout: np.ndarray
    folds: np.ndarray | None = None  # crossfit: fold of each train (= tune) grasp

    @property
    def crossfit(self) -> bool:
        return self.folds is not None

    def labels(self, K: int) -> np.ndarray:
        out = np.empty(K, dtype=object)
        if self.crossfit:
            out[self.train] = "crossfit"
            out[self.holdout] = "holdout"
            return out
        for name in SPLITS:
            out[getattr(self, name)] = name
        return out


def split_grasps(success: np.ndarray, fractions, seed: int) -> Split:
    """Random split, stratified by outcome so each part sees both classes.

    Raises :class:`DataError` when there are too few grasps of a class for the split.
    """
    success = np.asarray(success, dtype=bool)
    rng = np.random.default_rng([seed, 0x5B])
    parts: dict[str, list[np.ndarray]] = {name: [] for name in SPLITS}
    for cls in (True, False):
        idx = rng.permutation(np.flatnonzero(success == cls))
        cuts = np.round(np.cumsum(fractions)[:2] * len(idx)).astype(int)
        for name, chunk in zip(SPLITS, np.split(idx, cuts), strict=True):
            parts[name].append(chunk)
    split = Split(**{k: np.sort(np.concatenate(v)) for k, v in parts.items()})
    for name, frac in zip(SPLITS, fractions, strict=True):
        if frac == 0:
            continue
        s = success[getattr(split, name)]
        if s.sum() < MIN_PER_SPLIT or (~s).sum() < MIN_PER_SPLIT:
            raise DataError(
                f"too few grasps for the protocol: the {name} split has {int(s.sum())} "
                f"successes and {int((~s).sum())} failures (needs {MIN_PER_SPLIT} of each); "
                f"record more grasps (have {len(success)}, {int(success.sum())} successes)"
            )
    return split


def split_crossfit(success: np.ndarray, holdout: float, folds: int, seed: int) -> Split:
    """Held-out grasps apart, the rest in ``folds`` cross-fitting folds; seeded.

    Which grasps are held out depends on the seed and the number of grasps only, never on
    an outcome, so nothing about the held-out grasps (not even their labels) can move any
    other part of the protocol; the folds are stratified by outcome within the rest.
    Raises :class:`DataError` when a fold or the held-out part would miss an outcome.
    """
    success = np.asarray(success, dtype=bool)
    K = len(success)
    order = np.random.default_rng([seed, 0x5C]).permutation(K)
    cut = int(round(holdout * K))
    hold_idx, dev_idx = np.sort(order[:cut]), np.sort(order[cut:])
    rng = np.random.default_rng([seed, 0x5D])
    fold = np.empty(len(dev_idx), dtype=np.int64)
    for cls in (True, False):
        members = rng.permutation(np.flatnonzero(success[dev_idx] == cls))
        fold[members] = np.arange(len(members)) % folds
    s_dev = success[dev_idx]
    need = folds * 2
    if s_dev.sum() < need or (~s_dev).sum() < need:
        fits = int(min(s_dev.sum(), (~s_dev).sum())) // 2  # the most folds these grasps allow
        raise DataError(
            f"too few grasps for {folds}-fold cross-fitting: {int(s_dev.sum())} successes and "
            f"{int((~s_dev).sum())} failures outside the held-out part (needs {need} of each); "
            f"record more grasps (have {len(success)}, {int(success.sum())} successes)"
            + (" or use fewer folds" if fits >= 2 else ""),
            use={"folds": fits} if fits >= 2 else None,
        )
    if holdout > 0:
        s_h = success[hold_idx]
        if s_h.sum() < 1 or (~s_h).sum() < 1:
            raise DataError(
                "too few grasps for the protocol: the held-out part has no "
                + ("success" if s_h.sum() < 1 else "failure")
                + f"; record more grasps (have {len(success)}) or hold out a larger share"
            )
    return Split(train=dev_idx, tune=dev_idx, holdout=hold_idx, folds=fold)


@dataclass
class Evaluation:
    """tau of fixed cut-offs on a set of grasps, with what the aborts did."""

    tau: float
    tau_ci: tuple[float, float]
    P: list[float]
    grasps: int
    aborted: int  # grasps aborted by rule (1) before the end
    wrongly_aborted: int  # successes aborted (any abort point, including at t_n)
    time_saved: float  # sum of (T - t_abort) over early aborts, units of T

    def as_dict(self) -> dict:
        return asdict(self)


def tau_bootstrap(
    p, success, cutoffs, abort_cost: float, bootstrap=BOOTSTRAP, seed=0
) -> np.ndarray:
    """``bootstrap`` values of Prop. 1 (abort paper) for fixed cut-offs, each on grasps
    resampled with replacement (the resamples behind :func:`evaluate_cutoffs`'s CI; the
    arguments are its)."""
    return _bootstrap_first(
        abort_indices(p, cutoffs), success, p.shape[1], abort_cost, bootstrap, seed
    )


def _bootstrap_first(first, success, n: int, abort_cost: float, bootstrap: int, seed: int):
    """:func:`tau_bootstrap` from each grasp's first abort index (``abort_indices``)."""
    K = len(first)
    rng = np.random.default_rng([seed, 0xB0])
    idx = rng.integers(0, K, size=(bootstrap, K))
    boot_reach = reach_from_aborts(first[idx], success[idx], n)
    return np.asarray(expected_time(transition_from_reach(boot_reach), 1.0 / n, abort_cost))


def evaluate_cutoffs(
    p: np.ndarray,
    success: np.ndarray,
    cutoffs: np.ndarray,
    abort_cost: float,
    bootstrap: int = BOOTSTRAP,
    seed: int = 0,
) -> Evaluation:
    """Prop. 1 with the P_i of Eq. 5 (abort paper) for fixed cut-offs, plus a bootstrap 95% CI."""
    K, n = p.shape
    first = abort_indices(p, cutoffs)
    reach = reach_from_aborts(first[None, :], success, n)[0]
    P = transition_from_reach(reach)
    tau = float(expected_time(P, 1.0 / n, abort_cost))
    lo = hi = float("nan")
    if bootstrap and K:
        boot = _bootstrap_first(first, success, n, abort_cost, bootstrap, seed)
        lo, hi = percentile_interval(boot)  # a resample without a success: tau = inf stays
    early = first < n - 1 if n > 1 else np.zeros(K, dtype=bool)
    t_abort = (first + 1) / n
    return Evaluation(
        tau=tau,
        tau_ci=(lo, hi),
        P=[float(x) for x in P],
        grasps=K,
        aborted=int(early.sum()),
        wrongly_aborted=int((success & (first < n)).sum()),
        time_saved=float(np.sum(1.0 - t_abort[early])),
    )


@dataclass
class TableRow:
    """One line of Table I for this data."""

    n: int
    cutoffs: list[float]
    search_seconds: float
    tuned: Evaluation  # the cut-offs on the grasps they were tuned on (in-sample)
    holdout: Evaluation | None
    tau_monte_carlo: float  # the chain of Fig. 5 simulated with the tuned P_i
    stopping_tuned: float = float("nan")  # the one-parameter optimal-stopping family...
    stopping_holdout: float = float("nan")  # ...tuned on the same grasps: less prone to overfit
    improvement_tuned: float = float("nan")
    improvement_holdout: float = float("nan")
    policy: str = ""  # crossfit: the policy chosen for this n (never / stopping / exact)
    cv: dict[str, float] = field(default_factory=dict)  # crossfit: cross-validated tau per policy
    confidence: float = float("nan")  # crossfit: share of resamples the best beat never in

    @property
    def tau_cv(self) -> float:
        """Cross-validated tau of the chosen policy (crossfit), else the tuned tau."""
        return self.cv.get(self.policy, self.tuned.tau) if self.cv else self.tuned.tau


@dataclass
class ReplayResult:
    config: ReplayConfig
    split: Split
    models: AbortPointModels
    rows: list[TableRow]
    probabilities: dict[int, np.ndarray]  # n -> (K, n) p of every grasp
    baseline_tau: float  # never abort on the tuning grasps (n = 1): (1 + R (1 - f)) / f
    baseline_tau_holdout: float
    seconds: dict[str, float] = field(default_factory=dict)
    #: crossfit: n -> {"crossfit": [PointQuality], "holdout": [...]} for the classifier,
    #: and under "compare" the same for the reference classifier (``config.compare``)
    information: dict = field(default_factory=dict)
    recommended: int | None = None  # crossfit: the n whose policy cross-validated best

    @property
    def recommended_row(self) -> TableRow | None:
        return next((r for r in self.rows if r.n == self.recommended), None)


def _check_inputs(signature: np.ndarray, success: np.ndarray, cfg: ReplayConfig) -> None:
    K = len(success)
    if signature.ndim != 3 or signature.shape[0] != K:
        raise DataError("signature must be (K, S, C) with one row per grasp")
    if not np.isfinite(signature).all():
        raise DataError("signatures contain NaN or inf; the session has unusable grasps")
    if success.all() or not success.any():
        raise DataError(
            "every grasp "
            + ("succeeded" if success.all() else "failed")
            + ": abort and retry needs both successes and failures"
        )
    n_max = max(cfg.abort_points)
    if signature.shape[1] < n_max:
        raise DataError(
            f"{n_max} abort points need at least {n_max} signature samples "
            f"(have {signature.shape[1]}); use fewer abort points"
        )


def run_protocol(
    signature: np.ndarray,
    success: np.ndarray,
    cfg: ReplayConfig,
    progress: Progress | None = None,
    rate: float = 100.0,
) -> ReplayResult:
    """Run Section V on recorded signatures (K, S, C) with ground-truth ``success`` (K,).

    ``rate`` is the signature grid's samples per second.  ``cfg.protocol`` picks the
    cross-fitted protocol or the paper's (:class:`ReplayConfig`).  ``progress(done,
    total, stage)`` reports the stages ``"fit"`` (the M_i), ``"compare"`` (the reference
    classifier's M_i, crossfit with ``cfg.compare``) and ``"search"`` (one per n).
    """
    success = np.asarray(success, dtype=bool)
    _check_inputs(signature, success, cfg)
    if cfg.protocol == "paper":
        return _run_paper(signature, success, cfg, progress, rate)
    return _run_crossfit(signature, success, cfg, progress, rate)


def _cross_fitted(models, signature, split, n) -> np.ndarray:
    """p (K, n) of every grasp: out-of-fold for the cross-fitted ones, the mean of the fold
    models for the held-out ones (as a new grasp gets it)."""
    p = np.empty((signature.shape[0], n))
    p[split.train] = models.predict_out_of_fold(signature[split.train], n, split.folds)
    if len(split.holdout):
        p[split.holdout] = models.predict(signature[split.holdout], n)
    return p


def _information(p, success, split) -> dict:
    """The information curve of ``p`` (K, n) on the cross-fitted and held-out grasps."""
    out = {"crossfit": information_curve(p[split.train], success[split.train])}
    if len(split.holdout):
        out["holdout"] = information_curve(p[split.holdout], success[split.holdout])
    return out


def information_n(abort_points) -> int:
    """The n whose abort points the information curve is reported at (16 when evaluated)."""
    points = sorted(abort_points)
    under = [n for n in points if n <= 16]
    return under[-1] if under else points[0]


def _backend(cfg: ReplayConfig):
    """The Ray backend of ``--backend ray`` (None: joblib's local processes)."""
    if cfg.backend != "ray":
        return None
    from grasplog.schemas.ground.pool import make_backend

    return make_backend("ray", cfg.workers, cfg.address)


def _never_tau(success, split: Split, R: float) -> tuple[float, float]:
    """tau of never aborting, (1 + R (1 - f)) / f, on the tuning grasps (the cross-fitted
    ones in crossfit) and on the held-out ones (nan without any)."""
    hold = split.holdout
    base = baseline_expected_time(success[split.tune], 1.0, R)
    base_hold = baseline_expected_time(success[hold], 1.0, R) if len(hold) else float("nan")
    return float(base), float(base_hold)


def _measure(p, success, tuned_on, hold, cutoffs, cfg: ReplayConfig, n: int):
    """``(tuned, held-out, tau MC)`` of cut-offs: Prop. 1 (abort paper) on the grasps they
    were tuned on and on the held-out ones (None without any), and the Monte Carlo mean of
    the Fig. 5 chain with the tuned P_i."""
    R, boot, seed = cfg.abort_cost, cfg.bootstrap, cfg.seed
    tuned = evaluate_cutoffs(p[tuned_on], success[tuned_on], cutoffs, R, boot, seed)
    held = evaluate_cutoffs(p[hold], success[hold], cutoffs, R, boot, seed) if len(hold) else None
    rng = np.random.default_rng([seed, n])
    mc = simulate_chain(np.asarray(tuned.P), 1.0 / n, R, n_trials=20000, rng=rng)
    return tuned, held, float(mc.mean)


def _run_crossfit(signature, success, cfg: ReplayConfig, progress, rate) -> ReplayResult:
    split = split_crossfit(success, cfg.holdout, cfg.folds, cfg.seed)
    dev, hold = split.train, split.holdout
    t0 = time.perf_counter()

    def fit(classifier, points, stage):
        return AbortPointModels(
            n_samples=signature.shape[1],
            classifier=classifier,
            variance=cfg.pca_variance,
            features=cfg.feature_set,
            rate=rate,
            seed=cfg.seed,
            calibrate=cfg.calibration == "platt",
        ).fit(
            signature[dev],
            success[dev],
            points,
            folds=split.folds,
            workers=cfg.workers,
            backend=_backend(cfg),
            progress=in_stage(progress, stage),
        )

    models = fit(cfg.classifier, cfg.abort_points, "fit")
    seconds = {"fit": time.perf_counter() - t0}
    t0 = time.perf_counter()
    probabilities = {n: _cross_fitted(models, signature, split, n) for n in cfg.abort_points}
    seconds["predict"] = time.perf_counter() - t0
    R = cfg.abort_cost
    never = _never_tau(success, split, R)
    rows = []
    t0 = time.perf_counter()
    for k, n in enumerate(sorted(cfg.abort_points)):
        p = probabilities[n]
        started = time.perf_counter()
        choice = choose(p[dev], success[dev], split.folds, 1.0 / n, R, seed=cfg.seed)
        searched = time.perf_counter() - started
        tuned, held, mc = _measure(p, success, dev, hold, choice.cutoffs, cfg, n)
        row = TableRow(
            n=n,
            cutoffs=[float(c) for c in choice.cutoffs],
            search_seconds=searched,
            tuned=tuned,
            holdout=held,
            tau_monte_carlo=mc,
            stopping_tuned=float(choice.cv.get("stopping", np.nan)),
            policy=choice.policy,
            cv=choice.cv,
            confidence=choice.confidence,
        )
        row.improvement_tuned = float(improvement(never[0], row.tau_cv))
        if held is not None:
            row.improvement_holdout = float(improvement(never[1], held.tau))
        rows.append(row)
        report(progress, k + 1, len(cfg.abort_points), "search")
    seconds["search"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    n_info = information_n(cfg.abort_points)
    information = {n: _information(p, success, split) for n, p in probabilities.items()}
    if cfg.compare:
        reference = fit(cfg.compare, [n_info], "compare")
        p_ref = _cross_fitted(reference, signature, split, n_info)
        information["compare"] = {n_info: _information(p_ref, success, split)}
    seconds["information"] = time.perf_counter() - t0
    best = min(rows, key=lambda r: (r.tau_cv, r.n))
    result = ReplayResult(cfg, split, models, rows, probabilities, *never, seconds)
    result.information, result.recommended = information, best.n
    return result


def _run_paper(signature, success, cfg: ReplayConfig, progress, rate) -> ReplayResult:
    """Section V as the paper did it: one model per abort point on the train split, the
    cut-offs searched on the tune split, measured again on the held-out split."""
    split = split_grasps(success, cfg.split, cfg.seed)
    t0 = time.perf_counter()
    models = AbortPointModels(
        n_samples=signature.shape[1],
        classifier=cfg.classifier,
        variance=cfg.pca_variance,
        features=cfg.feature_set,
        rate=rate,
        seed=cfg.seed,
    ).fit(
        signature[split.train],
        success[split.train],
        cfg.abort_points,
        progress=in_stage(progress, "fit"),
        workers=cfg.workers,
        backend=_backend(cfg),
    )
    seconds = {"fit": time.perf_counter() - t0}
    t0 = time.perf_counter()
    probabilities = {n: models.predict(signature, n) for n in cfg.abort_points}
    seconds["predict"] = time.perf_counter() - t0
    tune, hold = split.tune, split.holdout
    R = cfg.abort_cost
    rows = []
    t0 = time.perf_counter()
    for k, n in enumerate(sorted(cfg.abort_points)):
        p = probabilities[n]
        res = search(p[tune], success[tune], 1.0 / n, R, method=cfg.search, seed=cfg.seed)
        tuned, held, mc = _measure(p, success, tune, hold, res.cutoffs, cfg, n)
        stop = search(p[tune], success[tune], 1.0 / n, R, method="stopping")
        stop_hold = (
            evaluate_cutoffs(p[hold], success[hold], stop.cutoffs, R, 0).tau
            if len(hold)
            else np.nan
        )
        rows.append(
            TableRow(
                n=n,
                cutoffs=[float(c) for c in res.cutoffs],
                search_seconds=res.seconds,
                tuned=tuned,
                holdout=held,
                tau_monte_carlo=mc,
                stopping_tuned=float(stop.tau),
                stopping_holdout=float(stop_hold),
            )
        )
        report(progress, k + 1, len(cfg.abort_points), "search")
    seconds["search"] = time.perf_counter() - t0
    never = _never_tau(success, split, R)
    for row in rows:
        row.improvement_tuned = float(improvement(never[0], row.tuned.tau))
        if row.holdout is not None:
            row.improvement_holdout = float(improvement(never[1], row.holdout.tau))
    return ReplayResult(cfg, split, models, rows, probabilities, *never, seconds)


@dataclass
class Reapplied:
    """A saved policy evaluated on new grasps (``grasplog replay --thresholds``)."""

    abort_cost: float  # R, units of T
    success: np.ndarray  # outcome of every evaluated grasp
    never: float  # tau of never aborting on them: (1 + R (1 - f)) / f
    evaluations: list[tuple[int, str, Evaluation]]  # (n, policy name, its evaluation), by n


def reapply_policy(data, success: np.ndarray, policy, abort_cost: float, bootstrap: int):
    """Rule (1) of a replay run's ``policy`` (:class:`grasplog.replay.artifacts.Policy`) re-applied
    to the recorded grasps of ``data`` that did not train its models, measured by Prop. 1
    (abort paper) with a bootstrap CI: a :class:`Reapplied`.

    Raises :class:`DataError` when the grasps are of another layout than the policy's,
    when every grasp trained the models, or when none of the others succeeded.
    """
    from grasplog.replay.layout import layout_of

    here = layout_of(data)
    if here != policy.layout:
        raise DataError(
            f"{policy.path} was tuned on {policy.layout.describe()}; these grasps are "
            f"{here.describe()}: record with the same scene, or re-run 'grasplog replay' on them"
        )
    trained = {tuple(k) for k in policy.saved["split"]["train"]}
    keys = [(str(s), int(g)) for s, g in zip(data.session_ids, data.grasp_ids, strict=True)]
    evaluate = np.array([k not in trained for k in keys])
    if evaluate.sum() == 0:
        raise DataError("every grasp trained the models; record new grasps to evaluate on")
    succ = success[evaluate]
    if not succ.any():
        raise DataError("no grasp to evaluate on succeeded: tau is infinite for every policy")
    models = policy.saved["models"]
    for n in policy.cutoffs:
        models.check(n)  # every n has its models: fail before evaluating any
    sig = data.signature[evaluate]
    evaluations = []
    for n, pi in sorted(policy.cutoffs.items()):
        ev = evaluate_cutoffs(models.predict(sig, n), succ, pi, abort_cost, bootstrap)
        evaluations.append((n, policy.policies.get(n, ""), ev))
    never = baseline_expected_time(succ, 1.0, abort_cost)
    return Reapplied(abort_cost, succ, float(never), evaluations)
