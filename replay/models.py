"""Per-abort-point success models M_i: g([0, t_i]) -> p_i (Sections III-C and VI-C).

At each abort point ``t_i = i T / n`` the signature prefix ``g([0, t_i])`` is prepared by
:func:`grasplog.replay.features.abort_point_features`, compressed by PCA -- fitted on the training
grasps only -- and a probabilistic classifier (the Relevance Vector Machine by default,
as in the paper) maps the components to ``P(success)``.

Cross-fitting: with ``folds`` (a fold index per grasp) each abort point gets one model
per fold, trained on the other folds, so every training grasp has an out-of-fold p_i
(:meth:`AbortPointModels.predict_out_of_fold`) from a model that never saw it; a new
grasp gets the mean of the fold models (:meth:`AbortPointModels.predict`, the ensemble
of scikit-learn's ``CalibratedClassifierCV(ensemble=True)``).  With ``calibrate`` each
model is Platt-scaled on out-of-fold scores of its own training grasps
(:class:`PlattCalibrated`): the optimal-stopping rule pi_i = (T - t_i)/(tau + R) is only
optimal for calibrated p, and an RBF model on a prefix that carries no information
otherwise spreads p around the base rate.

Models are keyed by prefix length in samples, so abort points that coincide for
different ``n`` (e.g. ``t_2`` of n = 4 and ``t_4`` of n = 8) share one model.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from grasplog.replay.config import FEATURE_SETS
from grasplog.replay.features import abort_point_features
from grasplog.replay.rvm import RelevanceVectorClassifier
from grasplog.schemas.ground.errors import DataError
from grasplog.schemas.ground.progress import Progress, report
from sklearn.decomposition import PCA
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler

#: ``rvm`` is the paper's; ``logistic`` a linear alternative; ``hgb`` (scikit-learn's
#: HistGradientBoostingClassifier) a strong non-paper reference for the information limit.
CLASSIFIERS = ("rvm", "logistic", "hgb")
RVM_BASIS = 200  # candidate basis functions of one RVM fit (a seeded subset of the grasps)


def prefix_length(i: int, n: int, n_samples: int) -> int:
    """Samples of the signature grid in ``g([0, t_i])`` with ``t_i = i T / n`` (at least 1)."""
    return max(1, int(np.floor(i * n_samples / n + 1e-9)))


def n_components_for(X: np.ndarray, variance: float, max_components: int) -> int:
    """Fewest principal components of ``X`` retaining ``variance`` (capped)."""
    limit = max(1, min(max_components, X.shape[0] - 1, X.shape[1]))
    ratio = np.cumsum(PCA(n_components=limit, svd_solver="full").fit(X).explained_variance_ratio_)
    return int(min(limit, np.searchsorted(ratio, variance - 1e-12) + 1))


def _classifier(classifier: str, seed: int, rvm_basis: int | None):
    if classifier == "rvm":
        return RelevanceVectorClassifier(max_basis=rvm_basis, random_state=seed)
    if classifier == "logistic":
        return LogisticRegression(max_iter=2000)
    if classifier == "hgb":
        return HistGradientBoostingClassifier(max_iter=200, learning_rate=0.05, random_state=seed)
    raise DataError(f"unknown classifier {classifier!r}; choose one of {', '.join(CLASSIFIERS)}")


def make_model(
    X: np.ndarray,
    classifier: str = "rvm",
    variance: float = 0.95,
    max_components: int = 20,
    features: str = "prefix",
    seed: int = 0,
    rvm_basis: int | None = None,
) -> Pipeline:
    """Unfitted model for the features ``X`` of one abort point (``X`` sizes the PCA).

    ``features="prefix"`` (the paper's): PCA on the raw encoder angles (radians, centred,
    not standardised: early prefixes are mostly encoder noise, and standardising would
    blow it up into the leading components), scores whitened for the classifier.

    ``features="state"``: every feature standardised (angles, stretches and recent
    changes have different scales), then PCA keeping ``variance`` *without* whitening:
    the stretches are linear in the angles, PCA removes that redundancy, and unwhitened
    scores keep the RBF kernel's distance dominated by the directions that vary. The
    gradient-boosting reference is used on the features as they are.

    ``rvm_basis`` caps the RVM's candidate basis functions (``None``: one per grasp, as
    the paper protocol keeps it).
    """
    if features not in FEATURE_SETS:
        raise DataError(f"unknown feature set {features!r}; choose one of {FEATURE_SETS}")
    clf = _classifier(classifier, seed, rvm_basis)
    if features == "prefix":
        k = n_components_for(X, variance, max_components)
        return make_pipeline(PCA(n_components=k, whiten=True, svd_solver="full"), clf)
    if classifier == "hgb":
        return make_pipeline(clf)
    return make_pipeline(StandardScaler(), PCA(n_components=variance, svd_solver="full"), clf)


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-9, 1 - 1e-9)
    return np.log(p / (1 - p))


def _raw_proba(model, X: np.ndarray) -> np.ndarray:
    positive = list(model.classes_).index(True)
    return model.predict_proba(X)[:, positive]


@dataclass
class PlattCalibrated:
    """A fitted model whose log-odds are rescaled, ``p = sigmoid(a logit(p_model) + b)``.

    Platt scaling with ``(a, b)`` fitted on out-of-fold scores *of the model's own
    training grasps* (an inner two-fold split), so that a grasp scored later by this
    model played no part in its calibration.  Where the prefix carries no information the
    fit gives ``a ~ 0`` and p shrinks to the base rate instead of echoing noise.
    """

    model: Pipeline
    a: float
    b: float

    @property
    def classes_(self):
        return self.model.classes_

    def positive_proba(self, X: np.ndarray) -> np.ndarray:
        z = self.a * _logit(_raw_proba(self.model, X)) + self.b
        return 1.0 / (1.0 + np.exp(-z))


def _positive_proba(model, X: np.ndarray) -> np.ndarray:
    if isinstance(model, PlattCalibrated):
        return model.positive_proba(X)
    return _raw_proba(model, X)


def _inner_halves(y: np.ndarray, seed: int) -> np.ndarray:
    """Seeded two-fold split of training rows, stratified by outcome: True = first half."""
    rng = np.random.default_rng([seed, 0xCA1])
    first = np.zeros(len(y), dtype=bool)
    for cls in (True, False):
        members = rng.permutation(np.flatnonzero(y == cls))
        first[members[::2]] = True
    return first


def _fit_setup(*args) -> tuple:
    return args  # a backend worker's fit arguments, shared by all its tasks


def _fit_task(args: tuple, task):
    return _fit_one(task, *args)


def _fit_one(task, signature, success, classifier, variance, features, rate, seed, calibrate):
    """One model: abort-point prefix length ``L`` on the grasps ``rows`` (a worker task)."""
    L, fold, rows = task
    X = abort_point_features(signature[rows, :L, :], features, rate)
    y = success[rows]

    # the paper's raw-prefix models keep the full basis; calibration scores need less
    basis = None if features == "prefix" else RVM_BASIS
    inner_basis = None if basis is None else basis // 2

    def fit(X, y, basis=basis):
        model = make_model(X, classifier, variance, features=features, seed=seed, rvm_basis=basis)
        return model.fit(X, y)

    with warnings.catch_warnings():  # counted by AbortPointModels.unconverged() instead
        warnings.simplefilter("ignore", ConvergenceWarning)
        model = fit(X, y)
        if not calibrate:
            return L, fold, model
        half = _inner_halves(y, seed)
        if min(y[half].sum(), (~y[half]).sum(), y[~half].sum(), (~y[~half]).sum()) < 2:
            return L, fold, model  # too few grasps to calibrate: keep the model's own p
        scores = np.empty(len(y))
        for part in (half, ~half):
            scores[part] = _raw_proba(fit(X[~part], y[~part], inner_basis), X[part])
    platt = LogisticRegression(C=1.0).fit(_logit(scores)[:, None], y)
    return L, fold, PlattCalibrated(model, float(platt.coef_[0, 0]), float(platt.intercept_[0]))


@dataclass
class AbortPointModels:
    """The fitted models M_i, keyed by prefix length (samples of the signature grid).

    ``models[L]`` is a list: one model per cross-fitting fold (fold ``f``'s model never saw
    a grasp of fold ``f``), or a single model fitted on every training grasp.
    """

    n_samples: int  # S, samples of the full signature
    classifier: str
    variance: float
    features: str = "prefix"
    rate: float = 100.0  # samples per second of the signature grid
    seed: int = 0
    calibrate: bool = False  # Platt scaling on inner out-of-fold scores (PlattCalibrated)
    models: dict[int, list[Pipeline | PlattCalibrated]] = field(default_factory=dict)

    def lengths(self, n: int) -> list[int]:
        return [prefix_length(i, n, self.n_samples) for i in range(1, n + 1)]

    def fit(
        self,
        signature: np.ndarray,
        success: np.ndarray,
        abort_point_counts: Iterable[int],
        progress: Progress | None = None,
        folds: np.ndarray | None = None,
        workers: int = 1,
        backend=None,
    ) -> AbortPointModels:
        """Fit every model needed by the given numbers of abort points ``n``.

        Parameters
        ----------
        signature : ndarray, shape (K, S, C)
        success : ndarray of bool, shape (K,)
        abort_point_counts : the ``n`` whose abort points need models.
        progress : called with ``(done, total, stage)`` after each fitted model
            (:mod:`grasplog.schemas.ground.progress`).
        folds : ndarray of int, shape (K,), optional
            Cross-fitting fold of each grasp (``0..F-1``): ``F`` models per abort point.
        workers : processes fitting models side by side (0 = one per core).
        backend : schemas.ground.pool.Backend, optional
            Fit on this backend instead (e.g. Ray: the signature goes into the object
            store once); by default joblib's process pool on this machine.
        """
        success = np.asarray(success, dtype=bool)
        if success.all() or not success.any():
            kind = "successes" if success.all() else "failures"
            raise DataError(
                f"the training grasps are all {kind}: the success models need both "
                "successful and failed grasps; record more grasps"
            )
        K = len(success)
        if folds is None:
            parts = [np.arange(K)]
        else:
            folds = np.asarray(folds)
            parts = [np.flatnonzero(folds != f) for f in range(int(folds.max()) + 1)]
            for rows in parts:
                if success[rows].all() or not success[rows].any():
                    raise DataError("a cross-fitting fold has one outcome only; record more grasps")
        needed = sorted({L for n in abort_point_counts for L in self.lengths(n)} - set(self.models))
        tasks = [(L, f, rows) for L in needed for f, rows in enumerate(parts)]
        fitted: dict[int, list] = {L: [None] * len(parts) for L in needed}
        args = (signature, success, self.classifier, self.variance, self.features, self.rate)
        options = (self.seed, self.calibrate)
        if workers == 0:
            workers = os.cpu_count() or 1
        if backend is not None:
            from grasplog.schemas.ground.pool import WorkerJob

            job = WorkerJob(_fit_task, _fit_setup, (*args, *options))
            results = backend.run(job, tasks)
        elif workers > 1 and len(tasks) > 1:
            from joblib import Parallel, delayed

            results = Parallel(n_jobs=min(workers, len(tasks)), return_as="generator_unordered")(
                delayed(_fit_one)(task, *args, *options) for task in tasks
            )
        else:
            results = (_fit_one(task, *args, *options) for task in tasks)
        for k, (L, f, model) in enumerate(results):
            fitted[L][f] = model
            report(progress, k + 1, len(tasks))
        self.models.update(fitted)
        return self

    def check(self, n: int) -> list[int]:
        """The prefix lengths of n abort points; a clear error if a model is missing."""
        lengths = self.lengths(n)
        for i, L in enumerate(lengths):
            if L not in self.models:
                raise DataError(f"no model for abort point {i + 1} of n = {n}; fit it first")
        return lengths

    def predict_abort_point(self, prefix: np.ndarray) -> np.ndarray:
        """p_i of grasps whose signature so far is ``prefix`` (K, L, C): the mean of the
        fold models of prefix length ``L``.  The one place a probability is computed:
        offline for recorded grasps, and live at ``t_i`` for a grasp in progress."""
        L = prefix.shape[1]
        if L not in self.models:
            raise DataError(f"no model for a prefix of {L} samples; fit it first")
        X = abort_point_features(prefix, self.features, self.rate)
        return np.mean([_positive_proba(m, X) for m in self.models[L]], axis=0)

    def predict(self, signature: np.ndarray, n: int) -> np.ndarray:
        """p[k, i] = M_i(g_k([0, t_i])): P(success) of each grasp at each abort point, (K, n)."""
        lengths = self.check(n)
        out = np.empty((signature.shape[0], n))
        for i, L in enumerate(lengths):
            out[:, i] = self.predict_abort_point(signature[:, :L, :])
        return out

    def predict_out_of_fold(self, signature: np.ndarray, n: int, folds: np.ndarray) -> np.ndarray:
        """Cross-fitted p (K, n): grasp k of fold f gets the model that did not train on f."""
        lengths = self.check(n)
        folds = np.asarray(folds)
        out = np.empty((signature.shape[0], n))
        for i, L in enumerate(lengths):
            for f, model in enumerate(self.models[L]):
                rows = np.flatnonzero(folds == f)
                if rows.size:
                    X = abort_point_features(signature[rows, :L, :], self.features, self.rate)
                    out[rows, i] = _positive_proba(model, X)
        return out

    def unconverged(self) -> int:
        """How many fitted RVMs stopped at ``max_iter`` (still usable, less sparse)."""
        count = 0
        for fold_models in self.models.values():
            for m in fold_models:
                clf = (m.model if isinstance(m, PlattCalibrated) else m)[-1]
                if isinstance(clf, RelevanceVectorClassifier) and clf.n_iter_ >= clf.max_iter:
                    count += 1
        return count
