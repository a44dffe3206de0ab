"""Pair classifier: are two gaits similar (−1) or dissimilar (+1)? (paper section 6.1)

Every estimator here takes a pair table ``X`` of shape (pairs, 2·d): the descriptor of gait i beside the
descriptor of gait j (``stack_pairs`` builds it from a gait table and index pairs). The gait encoder —
StandardScaler then PCA — is fitted on the *distinct gaits* of the training pairs only, so inside
cross-validation PCA never sees a test fold's gaits. The pair feature is PCA(x_i) ⊕ PCA(x_j) as in the
paper (``pair_mode="concat"``) or the order-invariant |a − b| ⊕ a∘b (``pair_mode="symmetric"``).
Labels follow the gait-web: +1 dissimilar, −1 similar.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.special import expit
from sklearn.base import BaseEstimator, ClassifierMixin, TransformerMixin, clone
from sklearn.decomposition import PCA
from sklearn.dummy import DummyClassifier
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import LogisticRegression
from sklearn.neural_network import MLPClassifier
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_limits

from motion.errors import GaitwebError

SIMILAR, DISSIMILAR = -1, 1
PAIR_MODES = ("concat", "symmetric")


def stack_pairs(table: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Pair table (pairs, 2·d) from a gait table (gaits, d) and index pairs (pairs, 2)."""
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    return np.hstack([table[pairs[:, 0]], table[pairs[:, 1]]])


def split_pairs(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two halves (gait i, gait j) of a pair table."""
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] % 2:
        raise GaitwebError(f"a pair table needs an even number of columns (2 × descriptor), got shape {X.shape}")
    d = X.shape[1] // 2
    return X[:, :d], X[:, d:]


def encoded_halves(encoder: TransformerMixin, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two halves of a pair table, each through a fitted per-gait ``encoder``, in one ``transform``
    call: on a query's few dozen pairs the estimator's input checks cost far more than its arithmetic."""
    a, b = split_pairs(X)
    encoded = encoder.transform(np.vstack([a, b]))
    return encoded[:len(a)], encoded[len(a):]


def distinct_gaits(X: np.ndarray) -> np.ndarray:
    """The distinct gait descriptors appearing in a pair table."""
    a, b = split_pairs(X)
    return np.unique(np.vstack([a, b]), axis=0)


def pair_features(xi: np.ndarray, xj: np.ndarray, mode: str = "concat") -> np.ndarray:
    """Pair feature of encoded gaits: xi ⊕ xj (the paper's), or |xi − xj| ⊕ xi∘xj (order-invariant)."""
    if mode == "concat":
        return np.hstack([xi, xj])
    if mode == "symmetric":
        return np.hstack([np.abs(xi - xj), xi * xj])
    raise GaitwebError(f"pair mode must be one of {', '.join(PAIR_MODES)}, got {mode!r}")


class PairEncoder(TransformerMixin, BaseEstimator):
    """Pair table → pair features, with StandardScaler + PCA fitted on the training pairs' distinct gaits."""

    def __init__(self, n_components: int = 6, pair_mode: str = "concat"):
        self.n_components = n_components
        self.pair_mode = pair_mode

    def fit(self, X: np.ndarray, y: np.ndarray | None = None) -> PairEncoder:
        gaits = distinct_gaits(X)
        n_components = min(self.n_components, gaits.shape[0] - 1, gaits.shape[1])
        if n_components < 1:
            raise GaitwebError(f"the training pairs hold only {gaits.shape[0]} distinct gait(s); need at least 2")
        self.gait_encoder_ = Pipeline([("scale", StandardScaler()), ("pca", PCA(n_components=n_components))])
        self.gait_encoder_.fit(gaits)
        return self

    def transform(self, X: np.ndarray) -> np.ndarray:
        return pair_features(*encoded_halves(self.gait_encoder_, X), self.pair_mode)


class PairClassifier(ClassifierMixin, BaseEstimator):
    """The paper's model: Pipeline(PairEncoder (scaler, PCA), StandardScaler, MLP with one ReLU hidden layer).

    ``head="logistic"`` swaps the MLP for a logistic regression (a baseline on the same features).
    L-BFGS fits the small tables of a study (~100 pairs) in milliseconds and converges where Adam does
    not; ``alpha`` is the L2 penalty. ``augment_swapped`` also trains on every pair in the other order, so the concat feature learns that
    the judgement is (nearly) symmetric.
    """

    def __init__(self, n_components: int = 6, pair_mode: str = "concat", hidden: int = 16, alpha: float = 1.0,
                 head: str = "mlp", augment_swapped: bool = True, max_iter: int = 500, random_state: int = 0):
        self.n_components = n_components
        self.pair_mode = pair_mode
        self.hidden = hidden
        self.alpha = alpha
        self.head = head
        self.augment_swapped = augment_swapped
        self.max_iter = max_iter
        self.random_state = random_state

    def _head(self) -> BaseEstimator:
        if self.head == "mlp":
            return MLPClassifier(hidden_layer_sizes=(self.hidden,), activation="relu", solver="lbfgs",
                                 alpha=self.alpha, max_iter=self.max_iter, random_state=self.random_state)
        if self.head == "logistic":
            return LogisticRegression(C=1.0, max_iter=1000)
        raise GaitwebError(f"classifier head must be 'mlp' or 'logistic', got {self.head!r}")

    def fit(self, X: np.ndarray, y: np.ndarray) -> PairClassifier:
        y = np.asarray(y)
        self.classes_ = np.unique(y)
        if len(self.classes_) < 2:
            raise GaitwebError(f"training pairs carry only the label {self.classes_.tolist()}; need both classes")
        if self.augment_swapped:
            a, b = split_pairs(X)
            X, y = np.vstack([X, np.hstack([b, a])]), np.concatenate([y, y])
        self.pipeline_ = Pipeline([
            ("pairs", PairEncoder(self.n_components, self.pair_mode)),
            ("scale", StandardScaler()),
            ("head", self._head()),
        ])
        with threadpool_limits(limits=1), warnings.catch_warnings():
            # tiny matrices: BLAS threads only contend (15× slower); the iteration cap is part of the model
            # (it regularizes like early stopping), so L-BFGS stopping there is expected, not a fault
            warnings.simplefilter("ignore", ConvergenceWarning)
            self.pipeline_.fit(X, y)
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self.pipeline_.predict(X)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self.pipeline_.predict_proba(X)


class DistanceThresholdClassifier(ClassifierMixin, BaseEstimator):
    """Baseline: dissimilar when the standardized descriptor distance exceeds a threshold learned on the
    training pairs (the one maximizing balanced accuracy). No learning of which features matter."""

    def fit(self, X: np.ndarray, y: np.ndarray) -> DistanceThresholdClassifier:
        y = np.asarray(y)
        self.classes_ = np.array([SIMILAR, DISSIMILAR])
        self.scaler_ = StandardScaler().fit(distinct_gaits(X))
        dist = self.distance(X)
        candidates = np.concatenate([[-np.inf], np.sort(dist)])
        predicted = dist[None, :] > candidates[:, None]                       # (thresholds, pairs)
        dissimilar = y == DISSIMILAR
        tpr = (predicted & dissimilar).sum(axis=1) / max(dissimilar.sum(), 1)
        tnr = (~predicted & ~dissimilar).sum(axis=1) / max((~dissimilar).sum(), 1)
        self.threshold_ = float(candidates[np.argmax(tpr + tnr)])
        if not np.isfinite(self.threshold_):           # every pair dissimilar: cut below the nearest pair
            self.threshold_ = float(dist.min()) - 1.0
        self.spread_ = float(np.std(dist)) or 1.0
        return self

    def distance(self, X: np.ndarray) -> np.ndarray:
        a, b = encoded_halves(self.scaler_, X)
        return np.linalg.norm(a - b, axis=1)

    def predict(self, X: np.ndarray) -> np.ndarray:
        return np.where(self.distance(X) > self.threshold_, DISSIMILAR, SIMILAR)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Columns (similar, dissimilar): a logistic ramp of the distance around the threshold, 0.5 at it."""
        dissimilar = expit((self.distance(X) - self.threshold_) / self.spread_ * 4.0)
        return np.column_stack([1.0 - dissimilar, dissimilar])


class DifferenceLogistic(ClassifierMixin, BaseEstimator):
    """A learned pair metric: logistic regression on the standardized gaits' |a − b| per feature, beside
    their Euclidean distance.

    Symmetric by construction (p(a, b) = p(b, a)), and it learns a weight per feature. The distance
    column is scaled up by ``distance_scale`` so the L2 penalty barely touches its coefficient: with a
    small ``C`` the model shrinks towards the distance threshold (equal weights) and only moves away
    where the training pairs insist. Classes are weighted to balance (similar pairs are the minority).
    """

    def __init__(self, C: float = 0.01, distance_scale: float = 10.0):
        self.C = C
        self.distance_scale = distance_scale

    def _features(self, X: np.ndarray) -> np.ndarray:
        a, b = encoded_halves(self.gait_scaler_, X)
        diff = a - b
        return np.column_stack([np.linalg.norm(diff, axis=1), np.abs(diff)])

    def _design(self, X: np.ndarray) -> np.ndarray:
        design = self.feature_scaler_.transform(self._features(X))
        design[:, 0] *= self.distance_scale
        return design

    def fit(self, X: np.ndarray, y: np.ndarray) -> DifferenceLogistic:
        self.gait_scaler_ = StandardScaler().fit(distinct_gaits(X))
        self.feature_scaler_ = StandardScaler().fit(self._features(X))
        self.logistic_ = LogisticRegression(C=self.C, class_weight="balanced", max_iter=5000)
        self.logistic_.fit(self._design(X), np.asarray(y))
        self.classes_ = self.logistic_.classes_
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self.logistic_.predict(self._design(X))

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self.logistic_.predict_proba(self._design(X))


THRESHOLD_NAME, PAPER_NAME, LEARNED_METRIC_NAME = "distance threshold", "MLP (paper)", "logistic |a-b|"
MODEL_CHOICES = {"auto": None, "paper-mlp": PAPER_NAME, "threshold": THRESHOLD_NAME, "logistic-abs": LEARNED_METRIC_NAME}
"""``gaitweb train --model`` values → candidate names (``auto`` = nested grouped-CV selection)."""
AUTO_CANDIDATES = (THRESHOLD_NAME, LEARNED_METRIC_NAME)
"""What ``auto`` chooses among, simplest first (ties go to it). The paper's MLP is cross-validated and
reported beside them but not chosen automatically: with a study's ~100 pairs its grouped-CV F1 swings so
much that letting an inner CV pick it costs more than it gains (docs/models.md)."""


def candidate_models(paper: PairClassifier | None = None) -> dict[str, BaseEstimator]:
    """The pair models training cross-validates, keyed by the name printed in the tables and the card."""
    return {
        PAPER_NAME: clone(paper) if paper is not None else PairClassifier(),
        THRESHOLD_NAME: DistanceThresholdClassifier(),
        LEARNED_METRIC_NAME: DifferenceLogistic(),
    }


def baseline_models(model: PairClassifier) -> dict[str, BaseEstimator]:
    """The candidates and the majority-class baseline, keyed by the name printed in the tables."""
    return {**candidate_models(model), "majority class": DummyClassifier(strategy="most_frequent")}
