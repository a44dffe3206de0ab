"""Pair classifier and evaluation protocols: PCA on training gaits only, grouped folds that never leak a
test gait, order invariance, Table 1 output, and grouped-CV F1 growing with the study's size."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import BaseEstimator, ClassifierMixin

from analysis.classifier import (
    DISSIMILAR,
    SIMILAR,
    THRESHOLD_NAME,
    DifferenceLogistic,
    DistanceThresholdClassifier,
    PairClassifier,
    PairEncoder,
    distinct_gaits,
    pair_features,
    stack_pairs,
)
from analysis.evaluation import (
    SELECTED_NAME,
    PairData,
    SelectedPairModel,
    _folds,
    auto_candidates,
    class_report,
    cross_validate_pairs,
    evaluate,
    format_table,
    summary,
)
from analysis.models import FeatureSettings, TrainedModel, selection_record
from analysis.simulate import (
    PERCEPTUAL_PARAMETERS,
    equal_perception,
    make_gaits,
    selective_perception,
    simulate_study,
    study_pairs,
)
from motion.errors import GaitwebError


def latent_study(n_participants: int, seed: int = 0, noise: float = 0.2) -> PairData:
    """Part A's simulated participants on latent gaits, the equal judges the figures below were measured with
    (`equal_perception`: no own-gait salience, one criterion); the classifier sees the embedding plus noise."""
    study = simulate_study(n_participants, seed=seed, source="latent", model=equal_perception())
    web = study.web()
    ids = study.gaits.ids
    index = {g: k for k, g in enumerate(ids)}
    labelled = web.labelled_pairs()
    table = study.gaits.features("embedding", seed=seed, noise=noise)
    return PairData(table, [(index[i], index[j]) for i, j, _ in labelled], [lab for *_, lab in labelled], ids)


def test_pair_features_concat_and_symmetric():
    a, b = np.array([[1.0, -2.0]]), np.array([[3.0, 4.0]])
    np.testing.assert_array_equal(pair_features(a, b, "concat"), [[1, -2, 3, 4]])
    np.testing.assert_array_equal(pair_features(a, b, "symmetric"), [[2, 6, 3, -8]])
    np.testing.assert_array_equal(pair_features(b, a, "symmetric"), pair_features(a, b, "symmetric"))
    with pytest.raises(GaitwebError, match="pair mode"):
        pair_features(a, b, "sum")


def test_encoder_fits_scaler_and_pca_on_the_training_pairs_gaits_only():
    rng = np.random.default_rng(0)
    table = rng.normal(size=(12, 5))
    table[8:] += 100.0                      # gaits 8–11 would dominate the mean if they leaked in
    pairs = np.array([(0, 1), (1, 2), (3, 4), (5, 6), (6, 7), (0, 7)])
    encoder = PairEncoder(n_components=3).fit(stack_pairs(table, pairs))
    np.testing.assert_allclose(encoder.gait_encoder_.named_steps["scale"].mean_, table[:8].mean(axis=0))
    assert distinct_gaits(stack_pairs(table, pairs)).shape == (8, 5)


class _LeakSpy(ClassifierMixin, BaseEstimator):
    """Records the gaits it was trained on and fails if asked to predict a pair touching one of them."""

    def fit(self, X, y):
        self.classes_ = np.unique(y)
        self.seen_ = {tuple(row) for row in distinct_gaits(X)}
        return self

    def predict(self, X):
        d = X.shape[1] // 2
        for row in X:
            assert tuple(row[:d]) not in self.seen_ and tuple(row[d:]) not in self.seen_, "test gait seen in training"
        return np.full(len(X), DISSIMILAR)


def test_grouped_cv_never_shows_a_test_gait_in_training():
    data = latent_study(25)
    result = cross_validate_pairs(_LeakSpy(), data, "grouped", n_splits=4, n_repeats=3)
    evaluated = (result.predictions != 0).sum(axis=1)
    assert np.all(evaluated > 0) and np.all(evaluated < len(data.labels))   # cross-fold pairs left out
    # the paper's protocol does reuse gaits: the same spy must trip there
    with pytest.raises(AssertionError, match="test gait seen"):
        cross_validate_pairs(_LeakSpy(), data, "repeated", n_splits=5, n_repeats=1)


def test_symmetric_mode_is_order_invariant():
    data = latent_study(25)
    X = data.X
    d = X.shape[1] // 2
    swapped = np.hstack([X[:, d:], X[:, :d]])
    model = PairClassifier(pair_mode="symmetric").fit(X, data.labels)
    np.testing.assert_allclose(model.predict_proba(X), model.predict_proba(swapped), atol=1e-12)


def test_classifier_beats_the_majority_class_on_a_learnable_study():
    data = latent_study(40, seed=1)
    reports = evaluate(data, PairClassifier(pair_mode="symmetric"), protocols=("repeated",), n_repeats=2, n_boot=200)
    tables = reports["repeated"]
    assert tables["MLP (paper)"].loc["macro avg", "f1"] > tables["majority class"].loc["macro avg", "f1"] + 0.1
    text = format_table(tables, "repeated")
    for row in ("similar", "dissimilar", "avg / total", "majority class", "logistic |a-b|", "distance threshold"):
        assert row in text


def test_bootstrap_interval_brackets_the_estimate():
    data = latent_study(25)
    report = class_report(cross_validate_pairs(DistanceThresholdClassifier(), data, "repeated", n_repeats=2),
                          n_boot=300)
    for metric in ("precision", "recall", "f1"):
        assert np.all(report[f"{metric}_lo"] <= report[metric] + 1e-12)
        assert np.all(report[metric] <= report[f"{metric}_hi"] + 1e-12)
        assert np.all((report[f"{metric}_lo"] >= 0) & (report[f"{metric}_hi"] <= 1))
    assert report.loc["similar", "support"] + report.loc["dissimilar", "support"] == len(data.labels)


def test_grouped_f1_rises_with_a_larger_study():
    """The paper's model (concat pair feature): 25 participants (the paper's size, ~110 labelled pairs) vs
    60 — more gaits to learn from → better on unseen gaits. Part A's simulated judges on latent gaits, the
    classifier seeing their embedding with noise; averaged over 3 studies each, as one study's grouped F1
    swings by ±0.1 (measured: 0.45, 0.44, 0.51 at 25 and 0.56, 0.58, 0.57 at 60)."""
    def grouped_f1(n: int) -> float:
        scores = []
        for seed in range(3):
            data = latent_study(n, seed=seed, noise=0.3)
            result = cross_validate_pairs(PairClassifier(), data, "grouped", n_repeats=3, seed=seed)
            scores.append(class_report(result, n_boot=1).loc["macro avg", "f1"])
        return float(np.mean(scores))

    small, large = grouped_f1(25), grouped_f1(60)
    print(f"grouped-CV macro F1: 25 participants {small:.3f}, 60 participants {large:.3f}")
    assert large > small + 0.05


def test_bad_training_sets_are_clear_errors():
    table = np.random.default_rng(0).normal(size=(4, 3))
    with pytest.raises(GaitwebError, match="only the label"):
        PairClassifier().fit(stack_pairs(table, [(0, 1), (2, 3)]), np.array([SIMILAR, SIMILAR]))
    with pytest.raises(GaitwebError, match="even number of columns"):
        PairClassifier().fit(np.zeros((2, 5)), np.array([SIMILAR, DISSIMILAR]))
    with pytest.raises(GaitwebError, match="labels must be"):
        PairData(table, [(0, 1)], [3])
    with pytest.raises(GaitwebError, match="grouped 4-fold CV needs at least 8 gaits"):
        cross_validate_pairs(PairClassifier(), PairData(table, [(0, 1), (2, 3)], [1, -1]), "grouped", n_splits=4)


def selective_study(n_participants: int, seed: int = 0) -> PairData:
    """Judges who perceive 7 of the 21 style parameters; the models see all 21 (z-scored, N(0, 0.3) noise):
    a per-feature metric has something to learn that an equal-weight distance threshold cannot."""
    model = selective_perception(PERCEPTUAL_PARAMETERS[:7])
    study = simulate_study(n_participants, seed=seed, model=model, gaits=make_gaits(n_participants, seed, model=model))
    pairs, labels = study_pairs(study)
    return PairData(study.gaits.features("params", seed=seed), pairs, labels, study.gaits.ids)


def default_study(n_participants: int, seed: int = 0) -> PairData:
    """The simulation's default judges (unequal perceptual weights, own-gait salience, their own criteria);
    the models see the 21 style parameters (z-scored, N(0, 0.3) noise), as in bench/pair_models.py."""
    study = simulate_study(n_participants, seed=seed)
    pairs, labels = study_pairs(study)
    return PairData(study.gaits.features("params", seed=seed), pairs, labels, study.gaits.ids)


def grouped_macro_f1(data: PairData, seed: int, nested: bool, models: dict | None = None) -> dict[str, float]:
    """Every candidate's (or ``models``') grouped-CV macro F1 (4 folds over gaits × 3 trials, the same folds)."""
    reports = evaluate(data, models, protocols=("grouped",), n_repeats=3, seed=seed, n_boot=1,
                       nested=nested)["grouped"]
    return {name: float(table.loc["macro avg", "f1"]) for name, table in reports.items()}


def test_learned_metric_beats_the_threshold_in_the_default_simulation():
    """25 gaits, default judges, study seed 0 (the bench's first): the learned pair metric's grouped-CV macro F1
    is above the distance threshold's in the same folds (measured 0.72 vs 0.71; seeds 0–3: above in all four)."""
    f1 = grouped_macro_f1(default_study(25, 0), 0, nested=False)
    assert f1["logistic |a-b|"] > f1[THRESHOLD_NAME] > f1["majority class"]


@pytest.mark.slow
@pytest.mark.parametrize("n_gaits", [25, 100])
def test_default_model_beats_the_threshold_in_the_default_simulation(n_gaits: int):
    """The default model (nested grouped-CV selection among `auto_candidates`) against the distance threshold in
    the same folds, over the bench's five studies (seeds 0–4) of the default simulation at 25 and 100 gaits:
    above it on average and in most studies (one study's F1 swings by ±0.06, so a mean a hair above zero alone
    would say nothing). Measured with the 5-fold inner CV: 25 gaits +0.024, +0.054, +0.017, +0.025, +0.002
    (3 inner folds: −0.009, +0.018, +0.018, −0.014, −0.012); 100 gaits +0.015, +0.001, +0.056, +0.028, −0.014."""
    runs = [grouped_macro_f1(default_study(n_gaits, seed), seed, nested=True, models=auto_candidates())
            for seed in range(5)]
    gains = np.array([run[SELECTED_NAME] - run[THRESHOLD_NAME] for run in runs])
    print("nested − threshold per study:", np.round(gains, 4))
    assert gains.mean() > 0 and (gains > 0).sum() >= 3


def test_difference_logistic_is_symmetric_and_learns_per_feature_weights():
    data = selective_study(25)
    X, d = data.X, data.X.shape[1] // 2
    model = DifferenceLogistic().fit(X, data.labels)
    np.testing.assert_allclose(model.predict_proba(X), model.predict_proba(np.hstack([X[:, d:], X[:, :d]])),
                               atol=1e-12)
    weights = model.logistic_.coef_[0, 1:]                     # per-feature |a−b| coefficients
    assert np.ptp(weights) > 0 and np.any(weights != weights[0])


def test_grouped_folds_hold_no_test_gait_in_training():
    data = latent_study(25)
    for folds in _folds(data, "grouped", 4, 3, 0):
        for train, test in folds:
            assert not set(data.pairs[train].ravel()) & set(data.pairs[test].ravel())


def test_nested_selection_never_shows_a_test_gait_to_any_candidate():
    data = latent_study(25)
    nested = SelectedPairModel({"spy": _LeakSpy(), THRESHOLD_NAME: DistanceThresholdClassifier()})
    result = cross_validate_pairs(nested, data, "grouped", n_splits=4, n_repeats=2)
    assert (result.predictions != 0).any()


def test_chosen_model_beats_the_threshold_on_a_25_gait_simulation():
    """Nested grouped CV of the default selection against the distance threshold in the same folds (judges who
    perceive 7 of 21 parameters). Measured on seeds 0–3: selection 0.69, threshold 0.61 at seed 0."""
    data = selective_study(25)
    reports = evaluate(data, protocols=("grouped",), n_repeats=3, n_boot=300, nested=True)["grouped"]
    print(format_table(reports, "grouped, 25 gaits, selective perception"))
    selected, threshold = (reports[n].loc["macro avg", "f1"] for n in (SELECTED_NAME, THRESHOLD_NAME))
    assert selected > threshold
    cv = summary({"grouped": reports})
    chosen = SelectedPairModel(seed=0).fit(data.X, data.labels).chosen_
    assert chosen != THRESHOLD_NAME
    model = TrainedModel(DistanceThresholdClassifier(), FeatureSettings(), data.gait_ids, data.table,
                         {"selection": selection_record(FeatureSettings(), cv, chosen)})
    usable, reason = model.usable_as_filter
    assert usable and "beats the distance threshold" in reason and model.descriptor_kind == "paper"


def test_a_model_that_does_not_beat_the_threshold_is_not_a_filter():
    """The paper's MLP on the same study scores below the threshold (0.40 vs 0.61): not usable, and why."""
    data = selective_study(25)
    reports = evaluate(data, protocols=("grouped",), n_repeats=3, n_boot=100)["grouped"]
    assert reports["MLP (paper)"].loc["macro avg", "f1"] < reports[THRESHOLD_NAME].loc["macro avg", "f1"]
    settings = FeatureSettings(model="paper-mlp")
    record = selection_record(settings, summary({"grouped": reports}), "MLP (paper)")
    model = TrainedModel(PairClassifier(), settings, data.gait_ids, data.table, {"selection": record})
    usable, reason = model.usable_as_filter
    assert not usable and reason.startswith("MLP (paper) does not beat the distance threshold")
    chose_threshold = selection_record(FeatureSettings(model="threshold"), summary({"grouped": reports}), THRESHOLD_NAME)
    assert chose_threshold["beats_threshold"] is False
    assert TrainedModel(PairClassifier(), settings, [], data.table, {}).usable_as_filter[0] is False
