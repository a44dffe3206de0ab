"""Cross-validation protocols for the pair classifier and the paper's Table 1 layout (section 6.2).

Two protocols, both repeated ``n_repeats`` times (the paper averages 6 trials):

* ``repeated``: the paper's — repeated stratified k-fold over *pairs*. A test pair's gaits usually appear
  in other training pairs, so this measures recall of known gaits, not generalization to a new person.
* ``grouped``: the honest number — the *gaits* are split into k folds; a fold's test pairs are the pairs
  with both ends among its test gaits, its training pairs those with both ends among the other gaits
  (pairs across the split are left out of that fold). No gait of a test pair was seen in training.

Every trial's out-of-fold predictions are pooled; per-class precision, recall, F1 are averaged over
trials, and 95 % intervals come from a bootstrap over pairs (each replicate resamples the pairs and
recomputes every trial's metrics on the same resample): with ~23 test pairs one pair moves F1 ~4 points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.stats import circstd
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.metrics import f1_score
from sklearn.model_selection import KFold, RepeatedStratifiedKFold
from threadpoolctl import threadpool_limits

from motion.errors import GaitwebError

from .classifier import (
    AUTO_CANDIDATES,
    DISSIMILAR,
    SIMILAR,
    THRESHOLD_NAME,
    PairClassifier,
    baseline_models,
    candidate_models,
    split_pairs,
    stack_pairs,
)

PROTOCOLS = ("repeated", "grouped")
CLASS_NAMES = {SIMILAR: "similar", DISSIMILAR: "dissimilar"}
NOT_EVALUATED = 0
DEFAULT_SPLITS = {"repeated": 5, "grouped": 4}


@dataclass
class PairData:
    """Labelled pairs over a gait table: ``table`` (gaits, d), ``pairs`` (n, 2) indices, ``labels`` ±1."""

    table: np.ndarray
    pairs: np.ndarray
    labels: np.ndarray
    gait_ids: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.table = np.asarray(self.table, dtype=np.float64)
        self.pairs = np.asarray(self.pairs, dtype=int).reshape(-1, 2)
        self.labels = np.asarray(self.labels, dtype=int)
        if len(self.pairs) != len(self.labels):
            raise GaitwebError(f"{len(self.pairs)} pairs but {len(self.labels)} labels")
        bad = set(np.unique(self.labels)) - {SIMILAR, DISSIMILAR}
        if bad:
            raise GaitwebError(f"pair labels must be +1 (dissimilar) or -1 (similar), got {sorted(bad)}")

    @property
    def X(self) -> np.ndarray:
        return stack_pairs(self.table, self.pairs)


@dataclass
class CVResult:
    """Out-of-fold predictions of one model: ``predictions`` (trials, pairs), 0 where not evaluated."""

    protocol: str
    predictions: np.ndarray
    labels: np.ndarray
    skipped_folds: int = 0


def cross_validate_pairs(model: BaseEstimator, data: PairData, protocol: str = "repeated", *, n_splits: int = 5,
                         n_repeats: int = 6, seed: int = 0) -> CVResult:
    """Out-of-fold predictions under the ``repeated`` (stratified over pairs) or ``grouped`` (by gait)
    protocol; folds whose training pairs lack a class are skipped and counted."""
    X, y = data.X, data.labels
    predictions = np.full((n_repeats, len(y)), NOT_EVALUATED, dtype=int)
    skipped = 0
    with threadpool_limits(limits=1):              # many small fits: BLAS threads only contend
        for trial, folds in enumerate(_folds(data, protocol, n_splits, n_repeats, seed)):
            for train, test in folds:
                if len(test) == 0:
                    continue
                if len(np.unique(y[train])) < 2:
                    skipped += 1
                    continue
                predictions[trial, test] = clone(model).fit(X[train], y[train]).predict(X[test])
    return CVResult(protocol, predictions, y, skipped)


class TooFewPairsError(GaitwebError):
    """A study too small for a cross-validation protocol (a pilot): the message says what is missing."""


def _folds(data: PairData, protocol: str, n_splits: int, n_repeats: int, seed: int):
    """Per trial, the list of (train pair indices, test pair indices)."""
    y = data.labels
    if protocol == "repeated":
        counts = np.bincount((y == DISSIMILAR).astype(int), minlength=2)
        if counts.min() < n_splits:
            raise TooFewPairsError(f"repeated {n_splits}-fold CV needs {n_splits} pairs of each class, "
                               f"got {counts[0]} similar and {counts[1]} dissimilar")
        splitter = RepeatedStratifiedKFold(n_splits=n_splits, n_repeats=n_repeats, random_state=seed)
        splits = list(splitter.split(np.zeros(len(y)), y))
        for trial in range(n_repeats):
            yield splits[trial * n_splits:(trial + 1) * n_splits]
    elif protocol == "grouped":
        gaits = np.unique(data.pairs)
        if len(gaits) < 2 * n_splits:
            raise TooFewPairsError(f"grouped {n_splits}-fold CV needs at least {2 * n_splits} gaits, got {len(gaits)}")
        for trial in range(n_repeats):
            folds = []
            for train_g, test_g in KFold(n_splits, shuffle=True, random_state=seed + trial).split(gaits):
                in_train = np.isin(data.pairs, gaits[train_g]).all(axis=1)
                in_test = np.isin(data.pairs, gaits[test_g]).all(axis=1)
                folds.append((np.flatnonzero(in_train), np.flatnonzero(in_test)))
            yield folds
    else:
        raise GaitwebError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")


def class_report(result: CVResult, *, n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Table 1 rows (similar, dissimilar, macro avg, avg / total) × precision, recall, f1 (trial means),
    their 95 % bootstrap bounds (``*_lo``, ``*_hi``) and support (evaluated pairs per trial)."""
    y, pred = result.labels, result.predictions
    n = len(y)
    rng = np.random.default_rng(seed)
    weights = np.vstack([np.ones(n), rng.multinomial(n, np.full(n, 1 / n), size=n_boot)])   # row 0 = data
    evaluated = pred != NOT_EVALUATED
    rows, supports = {}, {}
    for cls, name in CLASS_NAMES.items():
        tp = weights @ ((pred == cls) & (y == cls)).T                                   # (1 + B, trials)
        fp = weights @ ((pred == cls) & (y != cls) & evaluated).T
        fn = weights @ ((pred != cls) & (y == cls) & evaluated).T
        support = tp + fn
        rows[name] = {"precision": _ratio(tp, tp + fp), "recall": _ratio(tp, support),
                      "f1": _ratio(2 * tp, 2 * tp + fp + fn)}
        supports[name] = support
    total = sum(supports.values())
    rows["macro avg"] = {m: (rows["similar"][m] + rows["dissimilar"][m]) / 2 for m in ("precision", "recall", "f1")}
    rows["avg / total"] = {m: sum(rows[c][m] * supports[c] for c in CLASS_NAMES.values()) / np.maximum(total, 1)
                           for m in ("precision", "recall", "f1")}
    supports["macro avg"] = supports["avg / total"] = total
    table = {}
    for name, metrics in rows.items():
        entry = {}
        for metric, values in metrics.items():
            per_replicate = values.mean(axis=1)                                      # mean over trials
            entry[metric] = per_replicate[0]
            entry[f"{metric}_lo"], entry[f"{metric}_hi"] = np.percentile(per_replicate[1:], [2.5, 97.5])
        entry["support"] = supports[name][0].mean()
        table[name] = entry
    return pd.DataFrame.from_dict(table, orient="index")


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den with 0 where den is 0 (scikit-learn's zero_division=0)."""
    return np.divide(num, den, out=np.zeros_like(num, dtype=np.float64), where=den > 0)


SELECTED_NAME = "selected (nested)"


def macro_f1(predictions: np.ndarray, labels: np.ndarray) -> float:
    """Macro F1 of out-of-fold predictions (trials, pairs), averaged over trials, evaluated pairs only."""
    scores = [f1_score(labels[row != NOT_EVALUATED], row[row != NOT_EVALUATED], average="macro",
                       labels=[SIMILAR, DISSIMILAR], zero_division=0)
              for row in np.atleast_2d(predictions) if (row != NOT_EVALUATED).any()]
    return float(np.mean(scores)) if scores else 0.0


def gait_pairs(X: np.ndarray) -> PairData:
    """A pair table back to its distinct gaits and index pairs (labels to be filled in)."""
    a, b = split_pairs(X)
    table, inverse = np.unique(np.vstack([a, b]), axis=0, return_inverse=True)
    inverse = np.asarray(inverse).ravel()
    return PairData(table, np.column_stack([inverse[:len(a)], inverse[len(a):]]), np.full(len(a), SIMILAR))


def auto_candidates(models: dict[str, BaseEstimator] | None = None) -> dict[str, BaseEstimator]:
    """The `AUTO_CANDIDATES` (from ``models`` where given there), simplest first."""
    models = models or candidate_models()
    return {name: models[name] for name in AUTO_CANDIDATES}


class SelectedPairModel(ClassifierMixin, BaseEstimator):
    """Model selection as an estimator: ``fit`` runs a grouped (by gait) ``inner_splits``-fold CV of every
    candidate on the training pairs, ``inner_repeats`` times, keeps the one with the best macro F1
    (``chosen_``; ties go to the earlier candidate) and refits it on all of them. Cross-validating this
    estimator is nested CV: the honest figure for "pick the best candidate" (the candidates' own CV tables
    are optimistic for the winner, because the choice saw them).

    Ten repeats: one inner split of ~19 gaits chooses too noisily. Five folds, not three: a grouped fold
    trains only on the pairs with both gaits outside it, so 3 folds fit each inner model on (2/3)² ≈ 44 %
    of the training pairs (~28 of a 25-gait study's ~64) and judge the learned metric far below the size it
    is chosen for; 5 folds keep 64 %. Nested minus threshold, 25 simulated gaits, default judges: +0.015
    with 3 folds, +0.030 with 5, +0.008 with 8 (seeds 0–9; 8 folds leave ~1 test pair per fold) (docs/models.md)."""

    def __init__(self, candidates: dict[str, BaseEstimator] | None = None, inner_splits: int = 5,
                 inner_repeats: int = 10, seed: int = 0):
        self.candidates = candidates
        self.inner_splits = inner_splits
        self.inner_repeats = inner_repeats
        self.seed = seed

    def fit(self, X: np.ndarray, y: np.ndarray) -> SelectedPairModel:
        y = np.asarray(y)
        candidates = self.candidates if self.candidates is not None else auto_candidates()
        data = gait_pairs(X)
        data.labels = y
        try:
            self.inner_f1_ = {name: macro_f1(cross_validate_pairs(model, data, "grouped", n_splits=self.inner_splits,
                                                                   n_repeats=self.inner_repeats,
                                                                   seed=self.seed).predictions, y)
                              for name, model in candidates.items()}
            self.chosen_ = max(self.inner_f1_, key=self.inner_f1_.get)
        except TooFewPairsError:      # too few gaits to choose by CV: the distance threshold, which learns least
            self.inner_f1_, self.chosen_ = {}, THRESHOLD_NAME
        self.model_ = clone(candidates[self.chosen_]).fit(X, y)
        self.classes_ = self.model_.classes_
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self.model_.predict(X)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self.model_.predict_proba(X)


def evaluate(data: PairData, models: dict[str, BaseEstimator] | PairClassifier | None = None, *,
             protocols: tuple[str, ...] = PROTOCOLS, n_splits: dict[str, int] | None = None, n_repeats: int = 6,
             seed: int = 0, n_boot: int = 1000, nested: bool = False) -> dict[str, dict[str, pd.DataFrame]]:
    """Reports per protocol per model: {protocol: {model: table}}. ``models`` is a name → estimator map, or
    the paper's MLP to put beside the other candidates and the majority-class baseline (the default).
    With ``nested`` the grouped protocol adds ``SELECTED_NAME``: the nested CV of choosing among the
    `AUTO_CANDIDATES` on each training split."""
    splits = DEFAULT_SPLITS | (n_splits or {})
    if not isinstance(models, dict):
        models = baseline_models(models or PairClassifier())
    reports: dict[str, dict[str, pd.DataFrame]] = {}
    for protocol in protocols:
        per_protocol = dict(models)
        if nested and protocol == "grouped":
            per_protocol[SELECTED_NAME] = SelectedPairModel(auto_candidates(models), seed=seed)
        reports[protocol] = {name: class_report(cross_validate_pairs(m, data, protocol, n_splits=splits[protocol],
                                                                     n_repeats=n_repeats, seed=seed),
                                                n_boot=n_boot, seed=seed)
                             for name, m in per_protocol.items()}
    return reports


def format_table(reports: dict[str, pd.DataFrame], title: str) -> str:
    """Text table in the layout of the paper's Table 1 (one block per model, baselines after the model)."""
    lines = [title, f"{'':22}{'':14}{'precision':>20}{'recall':>20}{'f1-score':>20}{'support':>9}"]
    for model_name, table in reports.items():
        for i, (row, values) in enumerate(table.iterrows()):
            cells = "".join(f"{values[m]:>8.2f} [{values[m + '_lo']:.2f},{values[m + '_hi']:.2f}]"
                            for m in ("precision", "recall", "f1"))
            lines.append(f"{model_name if i == 0 else '':22}{row:14}{cells}{values['support']:>9.1f}")
    return "\n".join(lines)


def summary(reports: dict[str, dict[str, pd.DataFrame]]) -> dict:
    """JSON-ready headline figures: per protocol and model, F1 (macro and weighted) with bounds."""
    out: dict = {}
    for protocol, per_model in reports.items():
        out[protocol] = {}
        for name, table in per_model.items():
            out[protocol][name] = {
                row: {k: round(float(v), 4) for k, v in table.loc[row].items()}
                for row in table.index
            }
    return out


def feature_distances(X: np.ndarray, circular: np.ndarray | None = None, weights: np.ndarray | None = None
                      ) -> np.ndarray:
    """Pairwise distances (n, n) between feature rows, each feature z-scored over the rows; ``circular``
    columns (phases, radians) use the wrapped difference scaled by their circular standard deviation;
    ``weights`` (per feature) multiply the z-scored differences."""
    X = np.asarray(X, dtype=np.float64)
    diff = X[:, None, :] - X[None, :, :]
    linear = np.ones(X.shape[1], dtype=bool)
    if circular is not None and len(circular):
        linear[circular] = False
        diff[..., circular] = np.angle(np.exp(1j * diff[..., circular]))
        spread = circstd(X[:, circular], high=np.pi, low=-np.pi, axis=0)
        diff[..., circular] /= np.where(spread > 0, spread, 1.0)
    spread = X[:, linear].std(axis=0)
    diff[..., linear] /= np.where(spread > 0, spread, 1.0)
    if weights is not None:
        diff *= np.asarray(weights, dtype=np.float64)
    return np.linalg.norm(diff, axis=-1)


def rank1_identification(distances: np.ndarray, subjects: np.ndarray) -> np.ndarray:
    """For every walk whose subject has another walk: is its nearest other walk the same subject's?"""
    subjects = np.asarray(subjects)
    d = np.array(distances, dtype=np.float64)
    np.fill_diagonal(d, np.inf)
    has_mate = (subjects[:, None] == subjects[None, :]).sum(axis=1) > 1
    nearest = np.argmin(d, axis=1)
    return (subjects[nearest] == subjects)[has_mate]


def rank1_chance(subjects: np.ndarray) -> float:
    """Expected rank-1 rate of a random nearest walk: mean over queries of (own other walks) / (other walks)."""
    subjects = np.asarray(subjects)
    same = (subjects[:, None] == subjects[None, :]).sum(axis=1) - 1
    return float(np.mean(same[same > 0] / (len(subjects) - 1)))
