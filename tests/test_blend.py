"""Blending maths: inverse-distance weights, weighted quaternion means, phase cycles, seam closing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion.errors import GaitwebError
from motion.walker import generate_walker
from synthesis.blend import average_quaternions, blend_cycles, inverse_distance_weights
from synthesis.cycle import PhaseCycle, extract_cycle
from synthesis.database import walk_cycles


def test_inverse_distance_weights_normalized_and_ordered():
    w = inverse_distance_weights(np.array([1.0, 2.0, 4.0]))
    assert w.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(w, np.array([4, 2, 1]) / 7)


def test_inverse_distance_weights_exact_match_takes_all():
    np.testing.assert_allclose(inverse_distance_weights(np.array([0.5, 0.0, 2.0])), [0, 1, 0])
    np.testing.assert_allclose(inverse_distance_weights(np.array([0.0, 0.0, 2.0])), [0.5, 0.5, 0])


@pytest.mark.parametrize("bad", [[], [1.0, -1.0], [np.nan, 1.0]])
def test_inverse_distance_weights_reject_bad_input(bad):
    with pytest.raises(GaitwebError):
        inverse_distance_weights(np.array(bad))


def test_average_quaternions_matches_scipy_mean_and_ignores_sign():
    rng = np.random.default_rng(3)
    base = Rotation.from_euler("xyz", [0.3, -0.5, 0.2])
    spread = Rotation.from_rotvec(rng.normal(0, 0.25, (6, 3))) * base
    weights = rng.random(6)
    q = spread.as_quat()
    q[::2] *= -1  # the other hemisphere: the same rotations
    ours = Rotation.from_quat(average_quaternions(q, weights))
    reference = spread.mean(weights=weights)
    assert (ours * reference.inv()).magnitude() < np.radians(0.5)


def test_average_quaternions_vectorized_over_samples_and_joints():
    rng = np.random.default_rng(0)
    q = Rotation.from_rotvec(rng.normal(0, 0.4, (3 * 5 * 7, 3))).as_quat().reshape(3, 5, 7, 4)
    out = average_quaternions(q, np.array([0.2, 0.3, 0.5]))
    assert out.shape == (5, 7, 4)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0)
    one = average_quaternions(q[:1], np.ones(1))
    np.testing.assert_allclose(np.abs(np.sum(one * q[0], axis=-1)), 1.0, atol=1e-12)


@pytest.fixture(scope="module")
def walker_cycle() -> PhaseCycle:
    motion = generate_walker(5, duration_s=4.0)
    start, end = walk_cycles(motion)[0]
    return extract_cycle(motion, start, end)


def test_extracted_cycle_is_in_its_heading_frame(walker_cycle):
    root = walker_cycle.root
    assert root[0, 0] == pytest.approx(0.0) and root[0, 2] == pytest.approx(0.0)
    assert root[-1, 0] == pytest.approx(0.0, abs=1e-12)
    params = generate_walker(5, duration_s=0.1).meta["walker"]
    assert walker_cycle.stride == pytest.approx(params["stride_length_m"], rel=0.05)
    assert walker_cycle.duration_s == pytest.approx(2 / params["cadence_steps_s"], rel=0.03)


def test_blending_identical_cycles_returns_the_cycle(walker_cycle):
    blended = blend_cycles([walker_cycle, walker_cycle], np.array([0.3, 0.7]))
    np.testing.assert_allclose(np.abs(np.sum(blended.rotations * walker_cycle.rotations, axis=-1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(blended.root, walker_cycle.root, atol=1e-12)
    assert blended.duration_s == pytest.approx(walker_cycle.duration_s)


def test_blend_duration_is_weighted_mean(walker_cycle):
    other = generate_walker(9, duration_s=4.0)
    cycle2 = extract_cycle(other, *walk_cycles(other)[0])
    blended = blend_cycles([walker_cycle, cycle2], np.array([1.0, 3.0]))
    assert blended.duration_s == pytest.approx(0.25 * walker_cycle.duration_s + 0.75 * cycle2.duration_s)
    assert blended.stride == pytest.approx(0.25 * walker_cycle.stride + 0.75 * cycle2.stride)


def test_closed_cycle_has_no_seam_and_loops(walker_cycle):
    angle, offset = walker_cycle.seam_error()
    assert angle > 0 or offset > 0  # a recorded cycle never closes exactly
    closed = walker_cycle.closed()
    assert closed.seam_error() == pytest.approx((0.0, 0.0), abs=1e-9)
    motion = closed.to_motion(3, 60.0)
    per_cycle = closed.frames_per_cycle(60.0)
    assert motion.n_frames == 3 * per_cycle + 1
    pos = motion.world_positions()
    travel = np.array([0.0, 0.0, 3 * closed.stride])
    np.testing.assert_allclose(pos[-1] - travel, pos[0], atol=1e-9)
    # no pop at the seams: the joint speed at a seam is like the speed elsewhere
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1).max(axis=1)
    assert step[per_cycle - 1:per_cycle + 1].max() < 2.0 * np.median(step)


def test_blend_rejects_mismatched_cycles(walker_cycle):
    short = PhaseCycle(walker_cycle.skeleton, walker_cycle.rotations[:10], walker_cycle.root[:10], 1.0)
    with pytest.raises(GaitwebError, match="differ"):
        blend_cycles([walker_cycle, short], np.array([0.5, 0.5]))
    with pytest.raises(GaitwebError, match="weights"):
        blend_cycles([walker_cycle], np.array([-1.0]))
