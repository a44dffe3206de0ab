"""motion.signal and quat_from_euler reproduce the scipy calls they stand in for (issue 14: the BVH reading
and cycle-finding path runs without importing scipy), on random signals and on a real recording's."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d
from scipy.signal import butter, sosfiltfilt
from scipy.signal import find_peaks as scipy_find_peaks
from scipy.spatial.transform import Rotation

from motion import signal
from motion.io import load
from motion.quaternions import quat_from_euler

ROOT = Path(__file__).resolve().parents[1]

RNG = np.random.default_rng(20261217)


@pytest.mark.parametrize("cutoff", [0.004, 0.05, 0.2, 0.5, 0.93])
@pytest.mark.parametrize("frames", [4, 11, 360, 4000])
def test_zero_phase_lowpass_equals_sosfiltfilt(cutoff: float, frames: int) -> None:
    values = np.cumsum(RNG.normal(size=(frames, 3)), axis=0)
    sos = butter(2, cutoff, output="sos")
    for padlen in sorted({0, 1, min(9, frames - 1)}):
        expected = sosfiltfilt(sos, values, axis=0, padlen=padlen)
        got = signal.butter2_lowpass_filtfilt(values, cutoff, padlen)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9 * max(1.0, np.abs(expected).max()))
    np.testing.assert_allclose(signal.butter2_coefficients(cutoff)[0], sos[0, :3], atol=1e-14)
    np.testing.assert_allclose(signal.butter2_coefficients(cutoff)[1], sos[0, 3:], atol=1e-14)


def test_lowpass_refuses_what_scipy_refuses() -> None:
    with pytest.raises(ValueError, match="padlen"):
        signal.butter2_lowpass_filtfilt(np.zeros(5), 0.2, padlen=5)
    with pytest.raises(ValueError, match="cutoff"):
        signal.butter2_coefficients(1.0)


def test_find_peaks_equals_scipy_on_noise_plateaus_and_gaps() -> None:
    for trial in range(600):
        frames = int(RNG.integers(3, 400))
        x = RNG.normal(size=frames).cumsum()
        if trial % 3 == 1:
            x = np.round(x * 2) / 2  # plateaus
        if trial % 5 == 2:
            x[RNG.integers(0, frames, 3)] = np.nan
        prominence, distance = RNG.uniform(0, 3), RNG.uniform(1, 40)
        expected = scipy_find_peaks(x, prominence=prominence, distance=distance)[0]
        np.testing.assert_array_equal(signal.find_peaks(x, prominence=prominence, distance=distance), expected)


@pytest.mark.parametrize("size", [1, 2, 3, 8, 121])
def test_moving_average_equals_uniform_filter1d(size: int) -> None:
    values = RNG.normal(size=(50, 2))
    np.testing.assert_allclose(signal.moving_average(values, size),
                               uniform_filter1d(values, size, axis=0, mode="nearest"), atol=1e-12)


@pytest.mark.parametrize("shape", [(181, 25, 3), (40, 15), (1, 4), (9,), (0, 3)])
def test_nanmedian_equals_numpy_with_gaps_ties_and_all_nan_lanes(shape: tuple[int, ...]) -> None:
    values = np.round(RNG.normal(size=shape), 1)          # rounded: ties in the middle
    values[RNG.random(shape) < 0.3] = np.nan
    if len(shape) > 1 and shape[0]:
        values[:, 0] = np.nan                             # an all-NaN lane along axis 0
    for axis in range(len(shape)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            expected = np.nanmedian(values, axis=axis)
        np.testing.assert_array_equal(signal.nanmedian(values, axis=axis), expected)


@pytest.mark.parametrize("width", [1, 3, 4])
def test_last_axis_reductions_equal_numpys(width: int) -> None:
    values = RNG.normal(size=(181, 25, width)) * 10.0 ** RNG.integers(-6, 6, (181, 25, width))
    values[RNG.random(values.shape) < 0.05] = np.nan
    np.testing.assert_array_equal(signal.norm_last(values), np.linalg.norm(values, axis=-1))
    np.testing.assert_array_equal(signal.norm_last(values[:, ::3]), np.linalg.norm(values[:, ::3], axis=-1))
    finite = np.isfinite(values)
    np.testing.assert_array_equal(signal.all_last(finite), finite.all(axis=-1))
    np.testing.assert_array_equal(signal.any_last(~finite), (~finite).any(axis=-1))


@pytest.mark.parametrize("order", ["ZYX", "ZXY", "YXZ", "XYZ", "zyx", "ZXZ", "Z", "XY"])
def test_quat_from_euler_equals_rotation_from_euler(order: str) -> None:
    angles = RNG.uniform(-400, 400, size=(200, len(order)))
    np.testing.assert_allclose(quat_from_euler(order, angles, degrees=True),
                               Rotation.from_euler(order, angles, degrees=True).as_quat(), atol=1e-12)


@pytest.mark.parametrize("order", ["XXY", "Xy", "ABC", ""])
def test_quat_from_euler_refuses_orders_scipy_refuses(order: str) -> None:
    with pytest.raises(ValueError):
        Rotation.from_euler(order, np.zeros((1, max(1, len(order)))))
    with pytest.raises(ValueError):
        quat_from_euler(order, np.zeros((1, max(1, len(order)))))


def test_real_recording_signals_filter_and_peak_like_scipy(shared_data: Path) -> None:
    motion = load(shared_data / "mocap" / "cmu_mb_bvh_01-09" / "07_01.bvh")
    ankle = motion.world_positions()[:, motion.skeleton.index("left_ankle")]
    cutoff = 6.0 / (motion.fps / 2)
    smooth = signal.butter2_lowpass_filtfilt(ankle, cutoff, 9)
    np.testing.assert_allclose(smooth, sosfiltfilt(butter(2, cutoff, output="sos"), ankle, axis=0, padlen=9),
                               atol=1e-9)
    height = smooth[:, 1]
    spread = np.percentile(height, 95) - np.percentile(height, 5)
    np.testing.assert_array_equal(signal.find_peaks(height, prominence=0.2 * spread, distance=30),
                                  scipy_find_peaks(height, prominence=0.2 * spread, distance=30)[0])


def test_reading_a_bvh_and_finding_its_cycles_imports_no_scipy(tmp_path) -> None:
    walk = tmp_path / "walk.bvh"
    code = ("from motion.walker import generate_walker; from motion.io import save_bvh; "
            f"save_bvh(generate_walker(3, duration_s=4), {str(walk)!r})")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
    probe = ("import sys; from study.cli import main; sys.argv = ['gaitweb', 'motion', 'info', "
             f"{str(walk)!r}]\ntry:\n    main()\nexcept SystemExit:\n    pass\n"
             "print('LOADED', sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'pandas')))")
    out = subprocess.run([sys.executable, "-c", probe], check=True, cwd=ROOT, capture_output=True, text=True).stdout
    assert "gait cycles: " in out and "gait cycles: 0" not in out
    assert out.strip().splitlines()[-1] == "LOADED []"


@pytest.mark.parametrize("frames", [1, 2, 3, 20, 181, 1000])
def test_percentiles_equal_numpys_bit_for_bit(frames: int) -> None:
    """Lanes of reals, of tied integers (signed zeros included) and with a NaN, at the cycle search's
    [95, 5] and at random percentiles: the very doubles ``np.percentile(x, q, axis=-1)`` returns, but for
    the sign of a zero where 0.0 and -0.0 tie (numpy partitions, this sorts)."""
    for trial in range(60):
        lanes = int(RNG.integers(1, 4))
        if trial % 2:
            values = RNG.normal(size=(lanes, frames))
        else:
            values = RNG.integers(-3, 4, size=(lanes, frames)) * np.where(RNG.random((lanes, frames)) < 0.5, -1.0, 1.0)
        if trial % 5 == 0:
            values[RNG.integers(lanes), RNG.integers(frames)] = np.nan
        q = [95, 5] if trial % 3 else list(RNG.uniform(0, 100, size=3))
        expected, got = np.percentile(values, q, axis=-1), signal.percentiles(values, q)
        assert got.shape == expected.shape
        assert np.array_equal(got, expected, equal_nan=True)
        if trial % 2:  # no zeros among the reals: bit for bit
            assert np.array_equal(got.view(np.int64), expected.view(np.int64))
