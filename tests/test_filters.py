"""Filters: zero-phase low-pass (short clips, rotations), bone-length repair, short-gap filling."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion import GaitwebError, Motion, Skeleton
from motion.filters import fill_gaps, lowpass, repair_bone_lengths
from motion.motion import INFERRED, NOT_TRACKED, TRACKED


def chain(frames: int, fps: float = 30.0, seed: int = 0) -> Motion:
    """A 3-joint position chain swinging sinusoidally at 1 Hz plus 1 cm noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    angle = 0.5 * np.sin(2 * np.pi * t)
    root = np.stack([np.zeros_like(t), np.full_like(t, 1.0), 0.5 * t], axis=1)
    knee = root + 0.45 * np.stack([np.sin(angle), -np.cos(angle), np.zeros_like(t)], axis=1)
    ankle = knee + np.array([0.0, -0.42, 0.0])
    clean = np.stack([root, knee, ankle], axis=1)
    noisy = clean + rng.normal(0, 0.01, clean.shape)
    skeleton = Skeleton(
        ["Hips", "LeftKnee", "LeftAnkle"], [-1, 0, 1], [[0, 1, 0], [0, -0.45, 0], [0, -0.42, 0]]
    )
    m = Motion(skeleton, fps, positions=noisy, tracking=np.full((frames, 3), TRACKED))
    m.meta["clean"] = clean
    return m


def test_lowpass_reduces_noise_on_a_sinusoid():
    m = chain(600, fps=120.0)  # white noise up to 60 Hz; a 6 Hz cutoff keeps a tenth of its power
    clean = m.meta["clean"]
    filtered = lowpass(m, cutoff_hz=6.0)
    before = np.sqrt(np.mean((m.positions - clean) ** 2))
    after = np.sqrt(np.mean((filtered.positions - clean) ** 2))
    assert after < 0.5 * before
    assert filtered.meta["filters"] == ["lowpass 6 Hz order 4"]
    assert not np.shares_memory(filtered.positions, m.positions)


@pytest.mark.parametrize("frames", [3, 10, 28, 181])
@pytest.mark.parametrize("order", [2, 4])
def test_lowpass_is_scipys_sosfiltfilt(frames: int, order: int):
    from scipy.signal import butter, sosfiltfilt

    m = chain(frames, seed=frames)
    sos = butter(order, 6.0, btype="low", fs=30.0, output="sos")
    padlen = min(3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())), frames - 1)
    expected = sosfiltfilt(sos, m.positions.reshape(frames, -1), axis=0, padlen=padlen).reshape(m.positions.shape)
    np.testing.assert_array_equal(lowpass(m, cutoff_hz=6.0, order=order).positions, expected)


def test_lowpass_handles_clips_shorter_than_the_padding():
    short = chain(10)
    out = lowpass(short)
    assert out.positions.shape == short.positions.shape
    assert np.isfinite(out.positions).all()
    tiny = lowpass(chain(2))
    assert any("too few" in w for w in tiny.warnings)


def test_lowpass_keeps_nans_where_they_were():
    m = chain(90)
    pos = m.positions.copy()
    pos[40:45, 2] = np.nan
    out = lowpass(m.copy(positions=pos))
    assert np.isnan(out.positions[40:45, 2]).all()
    assert np.isfinite(out.positions[:40]).all() and np.isfinite(out.positions[45:]).all()


def test_lowpass_rejects_a_cutoff_above_nyquist():
    with pytest.raises(GaitwebError, match="Nyquist"):
        lowpass(chain(30), cutoff_hz=20.0)


def test_lowpass_on_rotations_aligns_hemispheres_and_renormalizes():
    frames, fps = 120, 60.0
    t = np.arange(frames) / fps
    truth = Rotation.from_rotvec(np.stack([0.6 * np.sin(2 * np.pi * t), 0 * t, 0 * t], axis=1)).as_quat()
    rng = np.random.default_rng(1)
    noisy = truth + rng.normal(0, 0.01, truth.shape)
    noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
    noisy[::2] *= -1  # same rotations, alternating quaternion signs
    sk = Skeleton(["Hips", "Spine"], [-1, 0], [[0, 1, 0], [0, 0.2, 0]])
    m = Motion(sk, fps, rotations=np.stack([noisy, noisy], axis=1), root_positions=np.zeros((frames, 3)))
    out = lowpass(m, cutoff_hz=4.0)
    assert np.allclose(np.linalg.norm(out.rotations, axis=-1), 1.0)
    err_after = (Rotation.from_quat(out.rotations[:, 0]) * Rotation.from_quat(truth).inv()).magnitude()
    err_before = (Rotation.from_quat(noisy) * Rotation.from_quat(truth).inv()).magnitude()
    assert err_after[10:-10].mean() < 0.6 * err_before[10:-10].mean()


def test_repair_bone_lengths_gives_constant_bones():
    m = chain(200)
    fixed = repair_bone_lengths(m)
    pos = fixed.positions
    for j, p in ((1, 0), (2, 1)):
        lengths = np.linalg.norm(pos[:, j] - pos[:, p], axis=1)
        raw = np.linalg.norm(m.positions[:, j] - m.positions[:, p], axis=1)
        assert raw.std() > 1e-3
        assert lengths.std() < 1e-9
        assert lengths[0] == pytest.approx(np.median(raw))
        assert np.linalg.norm(fixed.skeleton.offsets[j]) == pytest.approx(np.median(raw))
    assert np.allclose(pos[:, 0], m.positions[:, 0])  # root untouched


def test_repair_bone_lengths_handles_missing_and_collapsed_joints():
    m = chain(60)
    pos = m.positions.copy()
    pos[10, 2] = np.nan
    pos[20, 2] = pos[20, 1]  # ankle collapsed onto the knee
    fixed = repair_bone_lengths(m.copy(positions=pos))
    assert np.isnan(fixed.positions[10, 2]).all()
    shin = np.linalg.norm(fixed.positions[20, 2] - fixed.positions[20, 1])
    assert shin == pytest.approx(np.nanmedian(np.linalg.norm(pos[:, 2] - pos[:, 1], axis=1)), rel=0.05)
    assert fixed.positions[20, 2, 1] < fixed.positions[20, 1, 1]  # hangs down like the other frames


def test_fill_gaps_fills_a_short_gap_and_leaves_a_long_one():
    m = chain(150, seed=3)
    clean = m.meta["clean"]
    pos = m.positions.copy()
    tracking = m.tracking.copy()
    pos[30:34, 1] = np.nan  # 4 frames = 0.13 s: filled
    tracking[80:110, 2] = NOT_TRACKED  # 1 s: left
    out = fill_gaps(m.copy(positions=pos, tracking=tracking), max_gap_s=0.2)
    assert np.isfinite(out.positions[30:34, 1]).all()
    assert np.abs(out.positions[30:34, 1] - clean[30:34, 1]).max() < 0.05
    assert (out.tracking[30:34, 1] == INFERRED).all()
    assert (out.tracking[80:110, 2] == NOT_TRACKED).all()
    assert np.array_equal(out.positions[80:110, 2], pos[80:110, 2])
    assert any("filled 1 gap" in w for w in out.warnings)
    assert any("unfilled" in w and "LeftAnkle 2.67-3.67 s" in w for w in out.warnings)


@pytest.mark.parametrize("seed", range(6))
def test_fill_gaps_equals_scipy_pchip_per_joint(seed: int) -> None:
    """Every gap of every joint at once gives what one PchipInterpolator per joint gives: gaps next to
    each other, at the ends, with only two or three valid frames, flat and monotone stretches."""
    from scipy.interpolate import PchipInterpolator

    rng = np.random.default_rng(seed)
    frames, joints = 40, 8
    pos = np.cumsum(rng.normal(size=(frames, joints, 3)), axis=0)
    pos[10:20, 0] = 1.5                                   # flat: zero slopes either side of a gap
    pos[:, 1] = np.arange(frames)[:, None] ** 2.0         # monotone
    missing = rng.random((frames, joints)) < 0.35
    missing[:, 2] = True
    missing[[5, 9], 2] = False                            # two valid frames: linear
    missing[:, 3] = ~np.isin(np.arange(frames), [3, 6, 9])  # three valid frames
    pos[missing] = np.nan
    m = Motion(Skeleton([f"J{j}" for j in range(joints)], [-1] + [0] * (joints - 1), np.zeros((joints, 3))),
               30.0, positions=pos)
    out = fill_gaps(m, max_gap_s=0.2)
    expected = pos.copy()
    t = np.arange(frames)
    for j in range(joints):
        good = ~missing[:, j]
        pchip = PchipInterpolator(t[good], pos[good, j], axis=0)
        edges = np.flatnonzero(np.diff(np.r_[0, missing[:, j].astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            if a > 0 and b < frames and b - a <= 6:
                expected[a:b, j] = pchip(t[a:b])
    np.testing.assert_allclose(out.positions, expected, rtol=1e-13, atol=1e-12)
    assert np.isnan(out.positions).any() and not np.array_equal(np.isnan(out.positions), np.isnan(pos))


def test_fill_gaps_does_not_extrapolate_at_the_ends():
    m = chain(60)
    pos = m.positions.copy()
    pos[:3, 2] = np.nan
    out = fill_gaps(m.copy(positions=pos))
    assert np.isnan(out.positions[:3, 2]).all()


def test_fill_gaps_on_a_rotational_motion_interpolates_nan_quaternions():
    frames, fps = 60, 30.0
    t = np.arange(frames) / fps
    truth = Rotation.from_rotvec(np.stack([0.4 * np.sin(2 * np.pi * t), 0 * t, 0 * t], axis=1)).as_quat()
    quats = np.stack([truth, truth], axis=1)
    quats[20:23, 1] = np.nan
    root = np.stack([0 * t, 0 * t + 1.0, t], axis=1)
    root[40:42] = np.nan
    sk = Skeleton(["Hips", "Spine"], [-1, 0], [[0, 1, 0], [0, 0.2, 0]])
    out = fill_gaps(Motion(sk, fps, rotations=quats, root_positions=root))
    assert np.isfinite(out.rotations).all() and np.isfinite(out.root_positions).all()
    err = (Rotation.from_quat(out.rotations[20:23, 1]) * Rotation.from_quat(truth[20:23]).inv()).magnitude()
    assert err.max() < 0.03  # component PCHIP + renormalization: within 2 degrees over a 0.1 s gap
    assert np.allclose(out.root_positions[40:42, 2], t[40:42], atol=1e-6)


def test_the_cached_butterworth_design_is_scipys_and_cannot_be_corrupted():
    from scipy.signal import butter, sosfiltfilt

    from motion.filters import butter_lowpass_sos

    assert np.array_equal(butter_lowpass_sos(4, 2 * 6.0 / 30.0), butter(4, 6.0, btype="low", fs=30.0, output="sos"))
    first = butter_lowpass_sos(2, 0.2)
    first[:] = 0.0  # a caller writing into its copy does not change the next design
    again = butter_lowpass_sos(2, 0.2)
    assert np.array_equal(again, butter(2, 0.2, output="sos"))
    motion = chain(90)
    filtered = lowpass(motion, cutoff_hz=6.0)
    flat = motion.positions.reshape(90, -1)
    expected = sosfiltfilt(butter(4, 6.0, btype="low", fs=30.0, output="sos"), flat, axis=0,
                           padlen=min(3 * 5, 89)).reshape(motion.positions.shape)
    assert np.abs(filtered.positions - expected).max() < 1e-12
