"""The paper's 24-number descriptor: known sinusoids recovered, canonical fits, invariances, mirror."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from analysis.descriptor import (
    DESCRIPTOR_NAMES,
    PHASE_COLUMNS,
    DescriptorError,
    SimpleCycle,
    circular_mean,
    describe,
    describe_cycles,
    describe_on_left_clock,
    fit_sinusoids,
    mean_descriptor,
    sinusoid,
    wrap_angle,
)
from analysis.robust import ROBUST_NAMES, RepeatabilityWeighting, robust_cycles, robust_features
from motion.cycles import cycles
from motion.filters import lowpass
from motion.io import load, save_bvh
from motion.motion import Motion
from motion.noise import kinect_capture
from motion.skeleton import Skeleton
from motion.walker import generate_walker
from study.cli import gaitweb, main

PERIOD_S = 1.1
FPS = 120.0
TOE_OFF_S = 0.3            # first left toe-off
HIP = {"left": (0.35, 0.4, -0.05), "right": (0.30, 0.4 + np.pi, -0.03)}      # (A, φ, c) of θ about X
ARM = {"left": (0.25, -2.0, 0.05), "right": (0.20, 1.1, 0.08)}

_JOINTS = [
    ("pelvis", -1, (0, 0.95, 0)), ("spine", 0, (0, 0.2, 0)), ("chest", 1, (0, 0.25, 0)),
    ("left_hip", 0, (0.1, -0.05, 0)), ("left_knee", 3, (0, -0.45, 0)), ("left_ankle", 4, (0, -0.45, 0)),
    ("right_hip", 0, (-0.1, -0.05, 0)), ("right_knee", 6, (0, -0.45, 0)), ("right_ankle", 7, (0, -0.45, 0)),
    ("left_shoulder", 2, (0.18, 0.1, 0)), ("left_elbow", 9, (0, -0.3, 0)), ("left_wrist", 10, (0, -0.25, 0)),
    ("left_hand", 11, (0, -0.08, 0)),
    ("right_shoulder", 2, (-0.18, 0.1, 0)), ("right_elbow", 13, (0, -0.3, 0)), ("right_wrist", 14, (0, -0.25, 0)),
    ("right_hand", 15, (0, -0.08, 0)),
]


def _wave(params: tuple[float, float, float], t: np.ndarray) -> np.ndarray:
    amp, phase, offset = params
    return amp * np.sin(2 * np.pi * (t - TOE_OFF_S) / PERIOD_S + phase) + offset


def synthetic_walk(duration_s: float = 6.0, fps: float = FPS, speed: float = 1.3) -> Motion:
    """A rotational walker whose hip and forearm angles are exact sinusoids (θ about X; the measured
    angle against the forward direction is π/2 + θ for the thigh and π/2 + θ_shoulder + θ_elbow)."""
    names, parents, offsets = zip(*_JOINTS, strict=True)
    skeleton = Skeleton(list(names), np.array(parents), np.array(offsets, dtype=float))
    t = np.arange(int(duration_s * fps)) / fps
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (len(t), len(names), 1))
    for side in ("left", "right"):
        rot[:, names.index(f"{side}_hip")] = Rotation.from_euler("x", _wave(HIP[side], t)[:, None]).as_quat()
        rot[:, names.index(f"{side}_shoulder")] = Rotation.from_euler("x", (_wave(ARM[side], t) - 0.3)[:, None]).as_quat()
        rot[:, names.index(f"{side}_elbow")] = Rotation.from_euler("x", np.full((len(t), 1), 0.3)).as_quat()
    bob = 0.02 * np.sin(4 * np.pi * t / PERIOD_S)
    sway = speed * (1 + 0.08 * np.sin(4 * np.pi * (t - TOE_OFF_S) / PERIOD_S))
    z = np.concatenate([[0.0], np.cumsum(sway[1:]) / fps])
    root = np.column_stack([np.zeros_like(t), 0.95 + bob, z])
    return Motion(skeleton, fps, rotations=rot, root_positions=root, source="synthetic walk")


def left_cycles(motion: Motion, start_s: float = TOE_OFF_S, time_shift_s: float = 0.0) -> list[SimpleCycle]:
    """The exact left toe-off to toe-off cycles of ``synthetic_walk`` (shifted by ``time_shift_s``)."""
    first = start_s - time_shift_s
    starts = first + PERIOD_S * np.arange(10)
    return [SimpleCycle("left", s * motion.fps, (s + PERIOD_S) * motion.fps)
            for s in starts if s >= 0 and (s + PERIOD_S) * motion.fps <= motion.n_frames - 1]


def _column(name: str) -> int:
    return DESCRIPTOR_NAMES.index(name)


def test_names_are_the_papers_24_numbers():
    assert len(DESCRIPTOR_NAMES) == 24 and len(set(DESCRIPTOR_NAMES)) == 24
    assert DESCRIPTOR_NAMES[:3] == ("left_hip_amplitude", "left_hip_phase", "left_hip_offset")
    assert DESCRIPTOR_NAMES[-1] == "root_speed_std_q4"


def test_fit_recovers_a_known_sinusoid_and_is_canonical():
    phase = np.arange(50) / 50
    truth = np.array([[0.7, 2.5, -0.2], [0.3, -3.0, 1.0]])
    fitted = fit_sinusoids(sinusoid(truth, phase), phase)
    np.testing.assert_allclose(fitted, truth, atol=1e-12)
    # the same curve written with a negative amplitude gives the canonical A >= 0 form
    negative = sinusoid(np.array([[-0.7, 2.5 - np.pi, -0.2]]), phase)
    np.testing.assert_allclose(fit_sinusoids(negative, phase), truth[:1], atol=1e-12)
    assert wrap_angle(-np.pi) == np.pi and wrap_angle(3 * np.pi) == np.pi


def test_descriptor_recovers_the_walkers_sinusoids():
    walk = synthetic_walk()
    cycles = left_cycles(walk)
    per_cycle = describe_cycles(walk, cycles=cycles)
    assert per_cycle.shape == (len(cycles), 24) and len(cycles) == 5
    d = describe(walk, cycles=cycles)
    for side in ("left", "right"):
        amp, phase, offset = HIP[side]
        assert d[_column(f"{side}_hip_amplitude")] == pytest.approx(amp, abs=1e-3)
        assert wrap_angle(d[_column(f"{side}_hip_phase")] - phase) == pytest.approx(0, abs=1e-3)
        assert d[_column(f"{side}_hip_offset")] == pytest.approx(np.pi / 2 + offset, abs=1e-3)
        amp, phase, offset = ARM[side]
        assert d[_column(f"{side}_forearm_amplitude")] == pytest.approx(amp, abs=1e-3)
        assert wrap_angle(d[_column(f"{side}_forearm_phase")] - phase) == pytest.approx(0, abs=1e-3)
        assert d[_column(f"{side}_forearm_offset")] == pytest.approx(np.pi / 2 + offset, abs=1e-3)
    speed_means = d[[_column(f"root_speed_mean_q{q}") for q in range(1, 5)]]
    np.testing.assert_allclose(speed_means, 1.3, atol=0.1)
    assert np.all(d[[_column(f"root_speed_std_q{q}") for q in range(1, 5)]] > 0.01)
    assert np.all(d[[_column(f"hand_distance_max_q{q}") for q in range(1, 5)]] > 0.36)


def test_equal_gaits_shifted_in_time_or_space_give_equal_numbers():
    walk = synthetic_walk()
    d = describe(walk, cycles=left_cycles(walk))
    shift = 37                                    # frames cut from the start
    later = walk[shift:]
    np.testing.assert_allclose(describe(later, cycles=left_cycles(later, time_shift_s=shift / FPS)), d,
                               atol=1e-9)
    moved = walk.transformed(Rotation.from_euler("y", 2.1), np.array([3.0, 0.0, -7.0]))
    np.testing.assert_allclose(describe(moved, cycles=left_cycles(walk)), d, atol=1e-9)


def test_mirrored_gait_swaps_left_and_right():
    walk = synthetic_walk()
    d = describe(walk, cycles=left_cycles(walk))
    mirrored = walk.mirrored()
    # the mirror's right foot is the original left foot, so its right-foot cycles are the same windows
    right_cycles = [SimpleCycle("right", c.start_frame, c.end_frame) for c in left_cycles(walk)]
    m = describe(mirrored, cycles=right_cycles, foot="right")
    for part in ("amplitude", "phase", "offset"):
        for limb in ("hip", "forearm"):
            assert m[_column(f"left_{limb}_{part}")] == pytest.approx(d[_column(f"right_{limb}_{part}")], abs=1e-9)
            assert m[_column(f"right_{limb}_{part}")] == pytest.approx(d[_column(f"left_{limb}_{part}")], abs=1e-9)
    np.testing.assert_allclose(m[12:], d[12:], atol=1e-9)


def test_position_only_sensor_version_gives_close_values():
    walk = synthetic_walk()
    d = describe(walk, cycles=left_cycles(walk))
    sensor = walk.as_positions().resampled(30.0)
    rng = np.random.default_rng(3)
    noisy = sensor.copy(positions=sensor.positions + rng.normal(0, 0.003, sensor.positions.shape))
    s = describe(noisy, cycles=left_cycles(noisy))
    fits = [i for i, n in enumerate(DESCRIPTOR_NAMES) if n.split("_")[1] in ("hip", "forearm")]
    phases = [i for i in fits if DESCRIPTOR_NAMES[i].endswith("phase")]
    others = [i for i in fits if i not in phases]
    np.testing.assert_allclose(s[others], d[others], atol=0.02)
    assert np.all(np.abs(wrap_angle(s[phases] - d[phases])) < 0.05)
    np.testing.assert_allclose(s[12:20], d[12:20], atol=0.03)        # hand distances and speed means


def test_phase_mean_is_circular():
    per_cycle = np.zeros((2, 24))
    per_cycle[:, 1] = [np.pi - 0.1, -np.pi + 0.1]
    assert abs(mean_descriptor(per_cycle)[1]) == pytest.approx(np.pi, abs=1e-9)


def test_circular_mean_is_scipys_circmean():
    from scipy.stats import circmean

    rng = np.random.default_rng(5)
    angles = rng.uniform(-np.pi, np.pi, (40, 4))
    angles[:, 1] = [np.pi] * 20 + [-np.pi] * 20                    # both ends of the circle
    angles[3, 2] = np.nan                                          # propagates
    for axis in (0, 1, None):
        np.testing.assert_array_equal(circular_mean(angles, axis=axis),
                                      circmean(angles, high=np.pi, low=-np.pi, axis=axis))


def test_no_cycle_is_a_clear_error():
    walk = synthetic_walk(duration_s=0.8)
    with pytest.raises(DescriptorError, match="synthetic walk: no complete left-foot gait cycle"):
        describe(walk, cycles=left_cycles(walk))


def _left_and_right_on_left_clock(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    filtered = lowpass(motion, cutoff_hz=6.0)
    found = cycles(filtered)
    assert {c.foot for c in found} == {"left", "right"}
    left = mean_descriptor(describe_cycles(filtered, cycles=[c for c in found if c.foot == "left"]))
    return left, mean_descriptor(describe_on_left_clock(filtered, found))


@pytest.mark.parametrize("walk", ["walker", "mocap/cmu_bvh_misc/16_15.bvh", "mocap/cmu_mb_bvh_01-09/08_04.bvh"])
def test_right_foot_cycles_on_the_left_clock_give_the_left_foot_descriptor(shared_data, walk):
    """A right-foot cycle holds a full stride: with its phases referenced to the left toe-off inside it and
    its quarters rolled by half a cycle, it gives the numbers of the left-foot cycles of the same walk
    (its own clock is half a cycle off: every phase about π away)."""
    motion = generate_walker(3, duration_s=6.0) if walk == "walker" else load(shared_data / walk)
    left, right = _left_and_right_on_left_clock(motion)
    phase = np.abs(wrap_angle(right[PHASE_COLUMNS] - left[PHASE_COLUMNS]))
    assert phase.max() < 0.1, dict(zip(np.array(DESCRIPTOR_NAMES)[PHASE_COLUMNS], phase.round(3), strict=True))
    others = np.setdiff1d(np.arange(len(DESCRIPTOR_NAMES)), PHASE_COLUMNS)
    np.testing.assert_allclose(right[others], left[others], atol=0.03)


def test_a_real_kinect_walk_gives_its_hip_phases_on_the_left_clock(shared_data):
    """UCalgary sub10 (Kinect v2, both feet's cycles): the hips' phases from the right-foot cycles on the left
    clock agree with the left-foot cycles' within 0.15 rad (a frame at 30 Hz is 0.17 rad of a cycle)."""
    left, right = _left_and_right_on_left_clock(
        load(shared_data / "kinect/ucalgary_btlabs/sub10/Run1/subject10_Seq_1_Gen_M_GeometricPositions_N.csv"))
    for angle in ("left_hip", "right_hip"):
        k = _column(f"{angle}_phase")
        assert abs(wrap_angle(right[k] - left[k])) < 0.15, angle


def test_missing_joints_named():
    walk = synthetic_walk()
    keep = [i for i, n in enumerate(walk.skeleton.names) if "elbow" not in n and "wrist" not in n and "hand" not in n]
    torso = Motion(walk.skeleton.subset(keep), FPS, positions=walk.world_positions()[:, keep], source="legs.bvh")
    with pytest.raises(Exception, match="legs.bvh.*left_elbow"):
        describe(torso, cycles=left_cycles(walk))


def test_walker_and_its_kinect_capture_give_close_values():
    """The same walk, rotational (procedural walker, 60 Hz) and as a noisy position-only Kinect v2 capture
    (30 Hz, 2 cm jitter, other joint set): cycles are detected on each by the motion core."""
    walk = generate_walker(3, duration_s=8.0)
    sensor = kinect_capture(walk, seed=1)
    assert walk.is_rotational and not sensor.is_rotational
    d, s = describe(walk), describe(sensor)
    amplitude_offset = [i for i, n in enumerate(DESCRIPTOR_NAMES) if n.endswith(("_amplitude", "_offset"))]
    np.testing.assert_allclose(s[amplitude_offset], d[amplitude_offset], atol=0.06)
    assert np.all(np.abs(wrap_angle(s[PHASE_COLUMNS] - d[PHASE_COLUMNS])) < 0.3)
    np.testing.assert_allclose(s[16:20], d[16:20], atol=0.15)                    # root speed means, m/s
    # …while 2 cm of jitter swamps the per-quarter root-speed standard deviations (why robust drops them)
    assert np.all(s[20:24] > 1.5 * d[20:24])


def test_features_cli_json_csv_and_figures(shared_data, tmp_path):
    files = [shared_data / "mocap/cmu_mb_bvh_01-09/07_01.bvh",
             shared_data / "kinect/ucalgary_btlabs/sub1/Run1/subject1_Seq_1_Gen_F_GeometricPositions_N.csv"]
    runner = CliRunner()
    result = runner.invoke(gaitweb, ["features", *map(str, files), "--json", "--robust", "--plots", str(tmp_path)])
    assert result.exit_code == 0, result.output
    entries = json.loads(result.output)
    assert [Path(e["file"]).name for e in entries] == [f.name for f in files]
    for e in entries:
        assert len(e["descriptor"]) == 24 and e["cycles"] >= 1 and len(e["robust"]) == len(ROBUST_NAMES)
        assert e["names"] == list(DESCRIPTOR_NAMES)
        for png in e["plots"]:
            assert Path(png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and Path(png).stat().st_size > 10_000
    np.testing.assert_allclose(entries[0]["descriptor"], describe(load(files[0])), rtol=1e-12)
    table = runner.invoke(gaitweb, ["features", str(files[0]), "--csv"]).output.splitlines()
    assert table[0].split(",")[:3] == ["file", "cycles", "left_hip_amplitude"] and len(table) == 2
    assert len(table[1].split(",")) == 26


def test_features_cli_error_is_one_line(tmp_path, capsys):
    short = tmp_path / "short.bvh"
    save_bvh(synthetic_walk(duration_s=0.8), short)
    with pytest.raises(SystemExit) as exit_:
        main(["features", str(short)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "short.bvh" in err and "gait cycle" in err


def test_repeatability_weighting_zeroes_features_without_identity():
    rng = np.random.default_rng(0)
    subjects = np.repeat(np.arange(10), 3)
    identity = rng.normal(size=10)[subjects] + rng.normal(0, 0.1, 30)        # repeatable per person
    noise = rng.normal(size=30)                                                # no identity at all
    weighting = RepeatabilityWeighting().fit(np.column_stack([identity, noise]), subjects)
    assert weighting.f_ratio_[0] > 50 and weighting.weights_[1] < 0.2 * weighting.weights_[0]
    assert weighting.transform(np.zeros((1, 2))).shape == (1, 2)


def test_robust_features_are_size_free_and_count_both_feet():
    walk = synthetic_walk()
    left = left_cycles(walk)
    right = [SimpleCycle("right", c.start_frame + PERIOD_S / 2 * FPS, c.end_frame + PERIOD_S / 2 * FPS)
             for c in left if c.end_frame + PERIOD_S / 2 * FPS <= walk.n_frames - 1]
    per_cycle = robust_cycles(walk, cycles=left + right, cutoff_hz=0)
    assert per_cycle.shape == (len(left) + len(right), len(ROBUST_NAMES))
    # a right-foot cycle, its quarters rolled back by half a cycle, matches the left-foot cycles
    np.testing.assert_allclose(per_cycle[len(left):].mean(axis=0), per_cycle[:len(left)].mean(axis=0), atol=2e-3)
    big = walk.copy(skeleton=walk.skeleton.scaled(1.3), root_positions=walk.root_positions * 1.3)
    np.testing.assert_allclose(robust_features(big, cycles=left, cutoff_hz=0)[-8:-4],
                               robust_features(walk, cycles=left, cutoff_hz=0)[-8:-4], rtol=1e-9)


def test_detected_cycles_keep_the_invariances_on_a_walker():
    """With the motion core's event detection (not given cycles): a walker cut later, turned and moved
    gives the same numbers, and its mirror image (right foot as reference) swaps left and right."""
    walk = generate_walker(11, duration_s=8.0)
    d = describe(walk)
    moved = walk[13:].transformed(Rotation.from_euler("y", -1.2), np.array([2.0, 0.0, 5.0]))
    m = describe(moved)
    linear = [i for i in range(24) if i not in PHASE_COLUMNS]
    np.testing.assert_allclose(m[linear], d[linear], atol=0.02)
    assert np.all(np.abs(wrap_angle(m[PHASE_COLUMNS] - d[PHASE_COLUMNS])) < 0.05)
    mirrored = describe(walk.mirrored(), foot="right")
    swap = np.r_[3:6, 0:3, 9:12, 6:9, 12:24]
    np.testing.assert_allclose(mirrored[linear], d[swap][linear], atol=0.02)
    assert np.all(np.abs(wrap_angle(mirrored[PHASE_COLUMNS] - d[swap][PHASE_COLUMNS])) < 0.05)
