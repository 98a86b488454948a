"""Held-out tau of early abort: this project's policies beside aeon's and tslearn's early classifiers.

    .venv/bin/python bench/bench_replay_peers.py [SESSION ...] [--abort-points 4,16] [--seed 0]

aeon 1.6 and tslearn need numba < 0.64, and numba 0.63 needs numpy < 2.4, older than the
lock's: the peers get an environment of their own from the same lock (its ``peers`` fork,
numpy 2.3), made by ``bash scripts/setup.sh peers``; run this file with
``.venv-peers/bin/python``.

One set of signatures (default ``sessions/s7`` and ``sessions/s11`` read together), one
held-out split -- the cross-fitted protocol's ``split_crossfit`` (``--seed``, 25% of the
grasps, stratified) -- and for each ``n`` (default 4 and 16) the held-out ``tau`` of
Prop. 1 with the ``P_i`` of Eq. 5 (abort paper), in units of ``T``, with a bootstrap 95% CI
over the held-out grasps, of:

(a) ``crossfit`` -- ``run_protocol`` with the default ``ReplayConfig`` (cross-fitted M_i,
    policy never / stopping / exact chosen by cross-validation): ``row.holdout``;
(b) ``paper`` -- ``ReplayConfig(protocol="paper")`` run on the crossfit protocol's
    non-held-out grasps only, with ``split=(2/3, 1/3, 0)``: its train / tune parts are 50%
    / 25% of all grasps, as in the paper, and its M_i and cut-offs never see the held-out
    grasps.  Its cut-offs are then applied to the held-out grasps' p_i exactly as
    ``run_protocol`` computes ``row.holdout`` (``evaluate_cutoffs``).  Running the paper
    protocol on all grasps would hold out a *different* quarter (``split_grasps``), and
    its models would have trained on (a)'s held-out grasps;
(c) aeon's ``ProbabilityThresholdEarlyClassifier`` and ``TEASER`` (``pip install
    .[peers]``), trained on the same non-held-out grasps (``result.split.train``; a
    stratified ``--peer-train`` subsample of them when aeon is too slow, said in the
    output).  The signature (K, S, C) is given to aeon as (K, C, S): C channels, S time
    points; ``classification_points`` are the abort points' sample counts
    ``L_i = floor(i S / n)`` (:func:`grasplog.replay.models.prefix_length`), so aeon's decision
    points are our t_i and its last point is the full grasp.  Both wrap one base
    classifier per point (``--estimator``, default a 50-tree TimeSeriesForest, the same
    for both); neither looks at tau -- they trade accuracy against earliness.
    ``--peers teaser-prefix`` adds TEASER with its one-class SVMs trained on prefix
    probabilities (aeon 1.6 trains them on full-series ones; see ``make_peer``);
(d) tslearn's ``NonMyopicEarlyClassifier`` (ECONOMY-K), the cost-aware one: it minimises
    the expected misclassification plus a delay cost, one row per ``--delay-cost`` c (the
    cost of waiting the whole grasp; each is shown, none chosen), trained on the same
    grasps as (c); its series has one time stamp per abort slice (``peer_economy.py``).

Mapping of an early classifier's decisions to rule (1): every held-out grasp is streamed
through ``update_predict`` with the prefix ``g([0, t_i])`` at t_1, t_2, ...; a grasp the
classifier has not committed on goes on.  When it commits at t_i (i < n) to *failure*,
the grasp is aborted at t_i (it cost i dt and is no success, even if it would have
succeeded); when it commits to *success*, the grasp runs to the end, where its true
outcome decides.  A grasp that reaches t_n = T has run to the end whatever aeon's forced
final decision says (aborting at t_n saves no time, so rule (1) never gains from it).
This gives each grasp its first abort index (``n`` = not aborted), i.e. a ``p`` of 0 at
that abort point and 1 elsewhere under cut-offs of 0.5, evaluated with the same
``evaluate_cutoffs`` (Prop. 1 of Eq. 5 (abort paper), same bootstrap) as (a) and (b): tau = (dt *
sum of the slices spent + R * failures) / successes over the held-out grasps.

Prints a table; ``impr`` is Table I's ``(tau_1 - tau_n) / (tau_1 - 1)`` against the
held-out grasps' never-abort baseline ``1 / f``.  Prints only; never run as a test.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from sklearn.exceptions import ConvergenceWarning

sys.path.insert(0, str(Path(__file__).resolve().parent))
from grasplog.replay.chain import improvement
from grasplog.replay.config import ReplayConfig
from grasplog.replay.models import prefix_length
from grasplog.replay.protocol import Evaluation, evaluate_cutoffs, run_protocol
from peer_economy import (  # noqa: E402
    FAILURE,
    SUCCESS,
    channel_scale,
    economy_aborts,
    make_economy,
    slice_series,
)
from replay_sessions import read_grasps, replay_parser  # noqa: E402

PEERS = ("threshold", "teaser", "teaser-prefix", "economy")
AEON_PEERS = ("threshold", "teaser", "teaser-prefix")
DEFAULT_PEERS = "threshold,teaser,economy"
PEER_NAMES = {
    "threshold": "aeon ProbabilityThreshold",
    "teaser": "aeon TEASER",
    "teaser-prefix": "aeon TEASER, prefix fix",
    "economy": "tslearn ECONOMY-K",
}
ESTIMATORS = ("tsf", "drcif", "summary", "default")
#: library -> (the module of its early classifiers, the peers that need it)
LIBRARIES = {
    "aeon": ("aeon.classification.early_classification", AEON_PEERS),
    "tslearn": ("tslearn.early_classification", ("economy",)),
}


def import_problem(module: str) -> str:
    """'' when ``module`` imports, else why not (one line)."""
    import importlib

    try:
        importlib.import_module(module)
    except Exception as e:  # ImportError, or numba refusing the installed numpy
        return f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
    return ""


def make_estimator(name: str, trees: int, seed: int, n_jobs: int):
    """The base classifier of both peers (``None``: each peer's own default)."""
    if name == "default":
        return None
    if name == "tsf":
        from aeon.classification.interval_based import TimeSeriesForestClassifier

        return TimeSeriesForestClassifier(n_estimators=trees, random_state=seed, n_jobs=n_jobs)
    if name == "drcif":
        from aeon.classification.interval_based import DrCIFClassifier

        return DrCIFClassifier(n_estimators=trees, random_state=seed, n_jobs=n_jobs)
    if name == "summary":
        from aeon.classification.feature_based import SummaryClassifier
        from sklearn.ensemble import RandomForestClassifier

        rf = RandomForestClassifier(n_estimators=trees, random_state=seed, n_jobs=n_jobs)
        return SummaryClassifier(estimator=rf, random_state=seed, n_jobs=n_jobs)
    raise ValueError(f"unknown estimator {name!r}; choose one of {', '.join(ESTIMATORS)}")


def make_peer(name: str, points: list[int], estimator, args):
    from aeon.classification.early_classification import (
        TEASER,
        ProbabilityThresholdEarlyClassifier,
    )

    common = dict(
        estimator=estimator,
        classification_points=points,
        n_jobs=args.workers,
        random_state=args.seed,
    )
    if name == "threshold":
        return ProbabilityThresholdEarlyClassifier(probability_threshold=args.threshold, **common)
    return TEASER(**common)


def stream_aborts(clf, X: np.ndarray, points: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """First abort index per grasp (``n``: not aborted) and the abort point of commitment.

    ``X`` is (H, C, S); grasps are fed ``X[..., :L_i]`` at abort point i through
    ``update_predict`` until the classifier commits (see the module docstring).
    """
    H, n = len(X), len(points)
    first = np.full(H, n, dtype=np.int64)
    committed_at = np.full(H, n - 1, dtype=np.int64)
    active = np.arange(H)
    clf.state_info = None  # a fresh stream
    for i, L in enumerate(points):
        preds, decided = clf.update_predict(X[active, :, :L])
        decided = np.asarray(decided, dtype=bool)
        committed_at[active[decided]] = i
        if i == n - 1:
            break  # at t_n = T the grasp has run to the end: its outcome decides
        fail = decided & (np.asarray(preds) == FAILURE)
        first[active[fail]] = i
        active = active[~decided]
        if active.size == 0:
            break
    return first, committed_at


def evaluate_first(first: np.ndarray, success: np.ndarray, n: int, args) -> Evaluation:
    """Prop. 1 of Eq. 5 (abort paper) for given first-abort indices, via rule (1) on a 0/1 ``p``."""
    p = np.ones((len(first), n))
    aborted = first < n
    p[np.flatnonzero(aborted), first[aborted]] = 0.0
    return evaluate_cutoffs(p, success, np.full(n, 0.5), args.abort_cost, args.bootstrap, args.seed)


def subsample(idx: np.ndarray, success: np.ndarray, size: int, seed: int) -> np.ndarray:
    """A stratified random subset of ``idx`` of about ``size`` grasps (all when 0)."""
    if size <= 0 or size >= len(idx):
        return idx
    rng = np.random.default_rng([seed, 0xAE])
    keep = []
    for cls in (True, False):
        members = idx[success[idx] == cls]
        take = max(2, int(round(size * len(members) / len(idx))))
        keep.append(rng.choice(members, size=min(take, len(members)), replace=False))
    return np.sort(np.concatenate(keep))


def tau_cell(ev: Evaluation) -> str:
    lo, hi = ev.tau_ci
    if np.isnan(lo) or np.isnan(hi):
        return f"{ev.tau:.3f}"
    return f"{ev.tau:.3f} [{lo:.3f}, {hi:.3f}]"  # inf: resamples without a success


def main() -> None:
    ap = replay_parser(
        __doc__,
        "4,16",
        "the n to compare (comma-separated)",
        "split, fold, subsample and aeon seed",
    )
    ap.add_argument("--abort-cost", type=float, default=0.0, help="R, in units of T")
    ap.add_argument("--workers", type=int, default=0, help="processes / threads (0 = cores)")
    ap.add_argument(
        "--peers",
        default=DEFAULT_PEERS,
        help=f"early classifiers, from {','.join(PEERS)}; or none (default {DEFAULT_PEERS})",
    )
    ap.add_argument(
        "--delay-cost",
        default="0.1,0.3,1",
        help="tslearn ECONOMY-K: cost of waiting the whole grasp, in misclassifications "
        "(comma-separated; one row each, default 0.1,0.3,1)",
    )
    ap.add_argument(
        "--economy-clusters",
        type=int,
        default=2,
        help="tslearn ECONOMY-K: K, the clusters of training grasps (tslearn's default 2)",
    )
    ap.add_argument(
        "--estimator",
        default="tsf",
        choices=ESTIMATORS,
        help="base classifier of both peers (default: each peer's own: DrCIF / MUSE)",
    )
    ap.add_argument("--trees", type=int, default=50, help="trees of the base classifier")
    ap.add_argument(
        "--threshold",
        type=float,
        default=0.85,
        help="ProbabilityThreshold: class probability to commit (aeon's default)",
    )
    ap.add_argument(
        "--peer-train",
        type=int,
        default=0,
        help="train the aeon peers on a stratified subsample of this many grasps (0 = all)",
    )
    args = ap.parse_args()
    if args.workers <= 0:
        args.workers = os.cpu_count() or 1
    load0 = os.getloadavg()[0]
    n_list = tuple(int(v) for v in args.abort_points.split(","))
    peers = [] if args.peers.strip() == "none" else [p.strip() for p in args.peers.split(",")]
    for p in peers:
        if p not in PEERS:
            ap.error(f"unknown peer {p!r}; choose from {', '.join(PEERS)} or none")
    delay_costs = [float(c) for c in args.delay_cost.split(",")]
    missing = ""
    for library, (module, which) in LIBRARIES.items():
        if any(p in which for p in peers) and (why := import_problem(module)):
            missing = (
                f"{library}'s early classifiers are unavailable ({why}): "
                "bash scripts/setup.sh peers and .venv-peers/bin/python add them; printing the rest"
            )
            print(missing, file=sys.stderr, flush=True)
            peers = [p for p in peers if p not in which]

    data, K, read_s = read_grasps(args)
    signature, success = data.signature[:K], data.success[:K]
    rate = data.rate
    S = signature.shape[1]
    print(
        f"read {len(data)} grasps from {', '.join(str(s) for s in args.sessions)} in "
        f"{read_s:.1f} s; K = {K}, success rate {success.mean():.3f}, "
        f"signature {signature.shape[1:]} at {rate:g} Hz; seed {args.seed}, R = {args.abort_cost}"
    )

    seconds: dict[str, float] = {}
    rows: dict[tuple[int, str], tuple[Evaluation, str]] = {}
    R = args.abort_cost
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        t0 = time.perf_counter()
        cross = run_protocol(
            signature,
            success,
            ReplayConfig(
                abort_points=n_list,
                abort_cost=R,
                seed=args.seed,
                bootstrap=args.bootstrap,
                workers=args.workers,
            ),
            rate=rate,
        )
        seconds["crossfit"] = time.perf_counter() - t0
        dev, hold = cross.split.train, cross.split.holdout
        for row in cross.rows:
            rows[row.n, "crossfit"] = (row.holdout, row.policy)

        t0 = time.perf_counter()
        paper = run_protocol(
            signature[dev],
            success[dev],
            ReplayConfig(
                abort_points=n_list,
                abort_cost=R,
                protocol="paper",
                split=(2 / 3, 1 / 3, 0.0),
                seed=args.seed,
                bootstrap=args.bootstrap,
            ),
            rate=rate,
        )
        for row in paper.rows:
            p_hold = paper.models.predict(signature[hold], row.n)
            ev = evaluate_cutoffs(
                p_hold, success[hold], np.asarray(row.cutoffs), R, args.bootstrap, args.seed
            )
            rows[row.n, "paper"] = (ev, paper.config.search)
        seconds["paper"] = time.perf_counter() - t0
    print(
        f"held-out: {len(hold)} grasps ({int(success[hold].sum())} successes), the same for "
        f"every method; (a) cross-fitted on {len(dev)}, (b) trained on "
        f"{len(paper.split.train)} + tuned on {len(paper.split.tune)} of those"
    )

    if peers:
        train = subsample(dev, success, args.peer_train, args.seed)
        note = (
            f"a stratified subsample of {len(train)} of the {len(dev)} non-held-out grasps"
            if len(train) < len(dev)
            else f"all {len(dev)} non-held-out grasps"
        )
        print(
            f"(c, d) peers trained on {note}; aeon's base classifier {args.estimator}"
            + (f" ({args.trees} trees)" if args.estimator != "default" else "")
            + f", tslearn's a {args.trees}-tree random forest; {args.workers} jobs"
        )
        X_train = np.ascontiguousarray(signature[train].transpose(0, 2, 1))
        y_train = np.where(success[train], SUCCESS, FAILURE)
        X_hold = np.ascontiguousarray(signature[hold].transpose(0, 2, 1))
        for name in (p for p in peers if p in AEON_PEERS):
            for n in n_list:
                points = [prefix_length(i, n, S) for i in range(1, n + 1)]
                estimator = make_estimator(args.estimator, args.trees, args.seed, args.workers)
                clf = make_peer(name, points, estimator, args)
                t0 = time.perf_counter()
                clf.fit(X_train, y_train)
                fit_s = time.perf_counter() - t0
                if list(clf._classification_points) != points:
                    raise SystemExit(
                        f"{PEER_NAMES[name]} changed the classification points to "
                        f"{clf._classification_points} (wanted {points}); use fewer abort points"
                    )
                first, committed = stream_aborts(clf, X_hold, points)
                seconds[f"{name} n={n}"] = time.perf_counter() - t0
                ev = evaluate_first(first, success[hold], n, args)
                mean_commit = (committed.mean() + 1) / n
                extra = f"commits at {mean_commit:.2f} T on average; fit {fit_s:.0f} s"
                if name != "threshold":
                    extra += f"; {clf._consecutive_predictions} consecutive"
                rows[n, name] = (ev, extra)
                print(f"  {PEER_NAMES[name]} n = {n}: {time.perf_counter() - t0:.0f} s", flush=True)
        if "economy" in peers:
            mean, std = channel_scale(signature[train])
            for n in n_list:
                S_train = slice_series(signature[train], n, mean, std)
                S_hold = slice_series(signature[hold], n, mean, std)
                for c in delay_costs:
                    clf = make_economy(
                        c, n, args.trees, args.seed, args.workers, args.economy_clusters
                    )
                    t0 = time.perf_counter()
                    clf.fit(S_train, y_train)
                    fit_s = time.perf_counter() - t0
                    first, committed = economy_aborts(clf, S_hold, n)
                    key = f"economy c={c:g}"
                    seconds[f"{key} n={n}"] = time.perf_counter() - t0
                    ev = evaluate_first(first, success[hold], n, args)
                    mean_commit = (committed.mean() + 1) / n
                    rows[n, key] = (
                        ev,
                        f"commits at {mean_commit:.2f} T on average; fit {fit_s:.0f} s; "
                        f"{S_train.shape[2]} features per stamp, K = {args.economy_clusters}",
                    )
                    print(
                        f"  tslearn ECONOMY-K c = {c:g}, n = {n}: {seconds[f'{key} n={n}']:.0f} s",
                        flush=True,
                    )

    base = cross.baseline_tau_holdout
    economy = [f"economy c={c:g}" for c in delay_costs] if "economy" in peers else []
    methods = ["crossfit", "paper", *(p for p in peers if p in AEON_PEERS), *economy]
    label = {"crossfit": "(a) crossfit", "paper": "(b) paper", **PEER_NAMES}
    label.update({k: f"tslearn ECONOMY-K {k.split()[1]}" for k in economy})
    print(
        f"\n{'n':>3}  {'method':<26} {'held-out tau [95% CI]':<24} {'impr':>6} "
        f"{'abort':>5} {'wrong':>5}  policy / notes"
    )
    for n in sorted(n_list):
        for m in methods:
            ev, notes = rows[n, m]
            print(
                f"{n:>3}  {label[m]:<26} {tau_cell(ev):<24} "
                f"{improvement(base, ev.tau):>6.3f} {ev.aborted:>5} {ev.wrongly_aborted:>5}  "
                f"{notes}"
            )
    print(
        f"     never abort (1/f)          {base:.3f}   on the {len(hold)} held-out grasps; "
        "abort = aborted before T, wrong = successes aborted"
    )
    print("seconds: " + ", ".join(f"{k} {v:.0f}" for k, v in seconds.items()))
    print(f"load average (1 min): {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    if missing:
        sys.exit(missing)


if __name__ == "__main__":
    main()
