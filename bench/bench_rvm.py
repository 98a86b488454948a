"""Benchmark of the Relevance Vector Machine (replay/rvm.py) against scikit-learn's SVC.

Two parts, printed as tables that can be pasted into a note:

1. **Ripley's synthetic data** (Tipping 2001, Sec. 4.2 of the JMLR paper): Gaussian kernel
   ``exp(-d^2 / r^2)`` with ``r = 0.5``, trained on 100 of the 250 training points (one
   subset per seed, ``np.random.default_rng(seed).choice(250, 100, replace=False)``) and
   on all 250; test error on the 1000 test points and the number of relevance / support
   vectors, for the fast (Tipping & Faul 2003) and EM (Tipping 2001) solvers and for
   ``SVC(probability=True, kernel="rbf", gamma=1 / r**2)`` (``C = 1``, not tuned).
   Tipping reports 9.3% with 4 relevance vectors, and 10.6% with 38 support vectors
   for an SVM.
2. **Timings** on synthetic data (``n`` samples, ``n_features`` Gaussian features, a
   curved class boundary): seconds to fit and to predict probabilities for 1000 new
   points, RVM (default parameters) beside SVC(probability=True) (default ``gamma``),
   with the RVM / SVC ratios, both measured in the same run (best of ``--repeats``).

Usage::

    .venv/bin/python bench/bench_rvm.py --seeds 0-9 --sizes 250,500,1000

Prints only; no asserts, no files.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
from grasplog.replay.rvm import RelevanceVectorClassifier
from sklearn.svm import SVC

RIPLEY_WIDTH = 0.5


def load_ripley(directory: Path):
    """Ripley's data: ``(X_train (250, 2), y_train, X_test (1000, 2), y_test)``."""
    train = np.loadtxt(directory / "synth.tr", skiprows=1)
    test = np.loadtxt(directory / "synth.te", skiprows=1)
    return train[:, :2], train[:, 2].astype(int), test[:, :2], test[:, 2].astype(int)


def make_svc(**params) -> SVC:
    """``SVC(probability=True)``; its deprecation warning (scikit-learn 1.9) is muted."""
    return SVC(probability=True, random_state=0, **params)


def fit_quietly(model, X, y):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "The `probability` parameter", FutureWarning)
        return model.fit(X, y)


def ripley_row(X, y, X_test, y_test) -> dict:
    """Errors and vector counts of the fast RVM, the EM RVM and the SVC on one set."""
    row = {}
    for solver in ("fast", "em"):
        rvm = RelevanceVectorClassifier(kernel_width=RIPLEY_WIDTH, solver=solver).fit(X, y)
        row[f"{solver}_error"] = np.mean(rvm.predict(X_test) != y_test)
        row[f"{solver}_n"] = rvm.relevance_indices_.size
    svc = fit_quietly(make_svc(kernel="rbf", gamma=1 / RIPLEY_WIDTH**2), X, y)
    row["svc_error"] = np.mean(svc.predict(X_test) != y_test)
    row["svc_n"] = svc.support_.size
    return row


def print_ripley(directory: Path, seeds: list[int]) -> None:
    X, y, X_test, y_test = load_ripley(directory)
    print(f"Ripley synthetic data, r = {RIPLEY_WIDTH}, test error on {len(y_test)} points")
    print("(Tipping 2001: RVM 9.3% with 4 vectors; SVM 10.6% with 38 vectors)")
    header = f"{'training set':>16} | {'RVM fast':>13} | {'RVM em':>13} | {'SVC':>13}"
    print(header)
    print("-" * len(header))
    rows = []
    for seed in seeds:
        idx = np.random.default_rng(seed).choice(len(X), 100, replace=False)
        rows.append(ripley_row(X[idx], y[idx], X_test, y_test))
        print(_format_row(f"100 pts seed {seed}", rows[-1]))
    if len(rows) > 1:
        mean = {key: np.mean([r[key] for r in rows]) for key in rows[0]}
        print(_format_row(f"100 pts mean/{len(rows)}", mean))
    print(_format_row("all 250 pts", ripley_row(X, y, X_test, y_test)))
    print()


def _format_row(label: str, row: dict) -> str:
    cells = [
        f"{100 * row[f'{m}_error']:5.1f}% {row[f'{m}_n']:4.1f} vec"
        if isinstance(row[f"{m}_n"], float)
        else f"{100 * row[f'{m}_error']:5.1f}% {row[f'{m}_n']:4d} vec"
        for m in ("fast", "em", "svc")
    ]
    return f"{label:>16} | " + " | ".join(cells)


def synthetic(n: int, n_features: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian features, label ``x0 + x1^2 / 2 + noise > 1/2`` (a curved boundary)."""
    X = rng.normal(size=(n, n_features))
    y = (X[:, 0] + 0.5 * X[:, 1] ** 2 + 0.5 * rng.normal(size=n) > 0.5).astype(int)
    return X, y


def best_time(fn, repeats: int) -> tuple[float, object]:
    """Smallest wall-clock time of ``repeats`` calls of ``fn`` and its last result."""
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def print_timings(sizes: list[int], n_features: int, repeats: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    X_new, y_new = synthetic(1000, n_features, rng)
    print(
        f"Timings, {n_features} features, predict_proba on {len(X_new)} new points, "
        f"best of {repeats} (seconds)"
    )
    header = (
        f"{'n':>6} | {'RVM fit':>8} {'SVC fit':>8} {'ratio':>6} | "
        f"{'RVM pred':>8} {'SVC pred':>8} {'ratio':>6} | "
        f"{'RVM err':>7} {'#RV':>4} {'SVC err':>7} {'#SV':>5}"
    )
    print(header)
    print("-" * len(header))
    for n in sizes:
        X, y = synthetic(n, n_features, rng)
        rvm_fit, rvm = best_time(lambda X=X, y=y: RelevanceVectorClassifier().fit(X, y), repeats)
        svc_fit, svc = best_time(lambda X=X, y=y: fit_quietly(make_svc(), X, y), repeats)
        rvm_pred, _ = best_time(lambda m=rvm: m.predict_proba(X_new), repeats)
        svc_pred, _ = best_time(lambda m=svc: m.predict_proba(X_new), repeats)
        rvm_err = np.mean(rvm.predict(X_new) != y_new)
        svc_err = np.mean(svc.predict(X_new) != y_new)
        print(
            f"{n:>6} | {rvm_fit:8.3f} {svc_fit:8.3f} {rvm_fit / svc_fit:6.1f} | "
            f"{rvm_pred:8.4f} {svc_pred:8.4f} {rvm_pred / svc_pred:6.2f} | "
            f"{100 * rvm_err:6.1f}% {rvm.relevance_indices_.size:4d} "
            f"{100 * svc_err:6.1f}% {svc.support_.size:5d}"
        )
    print()


def _int_list(text: str) -> list[int]:
    values: list[int] = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = part.split("-")
            values.extend(range(int(lo), int(hi) + 1))
        else:
            values.append(int(part))
    return values


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ripley-dir", type=Path, default=Path("tests/data/ripley"))
    parser.add_argument("--seeds", type=_int_list, default=_int_list("0-9"))
    parser.add_argument("--sizes", type=_int_list, default=_int_list("250,500,1000"))
    parser.add_argument("--n-features", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0, help="seed of the timing data")
    args = parser.parse_args(argv)
    if (args.ripley_dir / "synth.tr").exists():
        print_ripley(args.ripley_dir, args.seeds)
    else:
        print(f"Ripley data not found in {args.ripley_dir}; skipping that part.\n")
    print_timings(args.sizes, args.n_features, args.repeats, args.seed)


if __name__ == "__main__":
    main()
