"""The gaitweb method's weight fit: non-negative weights summing to one, fitted in feature space."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from synthesis.fit import FEATURE_NAMES, MAX_ROTATION_GAP_DEG, feature_mask, feature_scale, fit_weights


def _rotations(n: int, turned: set[int], degrees: float = 170.0) -> np.ndarray:
    """(n, 5, 3, 4) cycles: identity joints, joints of the walks in ``turned`` twisted about X."""
    q = np.zeros((n, 5, 3, 4))
    q[..., 3] = 1.0
    twist = Rotation.from_euler("x", degrees, degrees=True).as_quat()
    for i in turned:
        q[i] = twist
    return q


@pytest.fixture
def table():
    rng = np.random.default_rng(4)
    features = rng.normal(size=(12, len(FEATURE_NAMES)))
    return features, feature_scale(features)


def test_weights_are_non_negative_and_sum_to_one(table):
    features, scale = table
    rng = np.random.default_rng(1)
    for _ in range(10):
        fit = fit_weights(rng.normal(size=features.shape[1]), features, scale, np.ones(features.shape[1], bool),
                          np.arange(len(features)), _rotations(len(features), set()))
        assert fit.weights.min() > 0 and fit.weights.sum() == pytest.approx(1.0)
        assert len(fit.indices) == len(fit.weights) and set(fit.indices) <= set(fit.candidates)


def test_a_convex_combination_of_walks_is_recovered(table):
    features, scale = table
    query = 0.3 * features[2] + 0.7 * features[7]
    fit = fit_weights(query, features, scale, np.ones(features.shape[1], bool), np.arange(len(features)),
                      _rotations(len(features), set()), n_candidates=12)
    weights = dict(zip(fit.indices.tolist(), fit.weights, strict=True))
    assert weights.get(2, 0) == pytest.approx(0.3, abs=0.01) and weights.get(7, 0) == pytest.approx(0.7, abs=0.01)
    assert fit.residual < 0.05 < fit.nearest_residual


def test_walks_of_another_rig_are_not_blended(table):
    """Walks whose joint rotations are far from the anchor's (another rig's conventions) are left out."""
    features, scale = table
    query = 0.5 * features[0] + 0.5 * features[1]
    fit = fit_weights(query, features, scale, np.ones(features.shape[1], bool), np.arange(len(features)),
                      _rotations(len(features), {1}), n_candidates=12)
    assert 1 not in fit.indices.tolist()
    assert MAX_ROTATION_GAP_DEG < 170.0
    # the same twist below the limit is blendable
    near = fit_weights(query, features, scale, np.ones(features.shape[1], bool), np.arange(len(features)),
                       _rotations(len(features), {1}, degrees=10.0), n_candidates=12)
    assert 1 in near.indices.tolist()


def test_unreliable_features_have_no_say(table):
    features, scale = table
    mask = feature_mask({"left_hip_amplitude": "cycles disagree", "stride": "only 1 cycle"})
    assert not mask[FEATURE_NAMES.index("left_hip_cos")] and not mask[FEATURE_NAMES.index("stride_per_leg")]
    assert mask[FEATURE_NAMES.index("left_hip_offset")]
    query = 0.4 * features[3] + 0.6 * features[5]
    garbage = query.copy()
    garbage[~mask] += 100.0
    a = fit_weights(query, features, scale, mask, np.arange(12), _rotations(12, set()), n_candidates=12)
    b = fit_weights(garbage, features, scale, mask, np.arange(12), _rotations(12, set()), n_candidates=12)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_allclose(a.weights, b.weights)


def test_candidates_restrict_the_blend(table):
    features, scale = table
    query = features[4]
    fit = fit_weights(query, features, scale, np.ones(features.shape[1], bool), np.array([0, 1, 2]),
                      _rotations(12, set()))
    assert set(fit.indices.tolist()) <= {0, 1, 2}
