"""Procedural walkers: plausible parameters, walker-frame conventions, planted feet, gait-shaped angles."""

from __future__ import annotations

import numpy as np
import pytest

from motion.errors import GaitwebError
from motion.motion import Motion
from motion.walker import WalkerParams, foot_points, generate_walker, with_changes

SEEDS = range(6)


@pytest.fixture(scope="module")
def walkers() -> dict[int, Motion]:
    return {seed: generate_walker(seed, duration_s=5.0, fps=120.0) for seed in SEEDS}


def params_of(motion: Motion) -> WalkerParams:
    return WalkerParams(**{k: v for k, v in motion.meta["walker"].items() if k != "speed_m_s"})


def test_random_parameters_are_plausible_and_consistent():
    for seed in range(40):
        p = WalkerParams.random(seed)
        assert 1.4 < p.height_m < 2.0
        assert 1.5 < p.cadence_steps_s < 2.2
        assert 0.65 * p.height_m < p.stride_length_m < 1.0 * p.height_m
        assert 0.9 < p.speed_m_s < 1.8
        assert p.speed_m_s == pytest.approx(p.stride_length_m * p.cadence_steps_s / 2)
        assert p.cycle_duration_s == pytest.approx(2 / p.cadence_steps_s)
        assert p.gender in ("female", "male")
    assert WalkerParams.random(7) == WalkerParams.random(7)
    assert WalkerParams.random(7) != WalkerParams.random(8)


def test_gender_presentation_shifts_the_draws():
    female = [WalkerParams.random(s, gender="female") for s in range(30)]
    male = [WalkerParams.random(s, gender="male") for s in range(30)]
    assert np.mean([p.height_m for p in female]) < np.mean([p.height_m for p in male]) - 0.08
    assert np.mean([p.hip_width_ratio for p in female]) > np.mean([p.hip_width_ratio for p in male])
    assert np.mean([p.pelvis_rotation_deg for p in female]) > np.mean([p.pelvis_rotation_deg for p in male])
    assert {p.gender for p in female} == {"female"}


def test_invalid_parameters_raise_gaitweb_errors():
    with pytest.raises(GaitwebError, match="height_m"):
        WalkerParams(height_m=3.5)
    with pytest.raises(GaitwebError, match="gender"):
        WalkerParams.random(1, gender="robot")
    with pytest.raises(GaitwebError, match="unknown walker parameters"):
        with_changes(WalkerParams(), wingspan=2.0)
    with pytest.raises(GaitwebError):
        generate_walker(1, duration_s=0.0)


def test_motion_is_rotational_canonical_and_in_the_walker_frame(walkers):
    m = walkers[0]
    assert m.is_rotational and m.fps == 120.0 and m.n_frames == 601
    needed = ("pelvis", "spine", "chest", "neck", "head", "left_hip", "left_knee", "left_ankle", "left_toe",
              "right_hip", "right_knee", "right_ankle", "right_toe", "left_clavicle", "left_shoulder",
              "left_elbow", "left_hand", "right_clavicle", "right_shoulder", "right_elbow", "right_hand")
    m.skeleton.require(*needed)
    assert np.allclose(np.linalg.norm(m.rotations, axis=2), 1.0)
    pelvis = m.pelvis_trajectory()
    assert np.allclose(pelvis[0, [0, 2]], 0.0, atol=0.03)          # origin under the first-frame pelvis
    assert pelvis[-1, 2] > 4.0                                     # walks along +Z
    assert abs(pelvis[-1, 0]) < 0.1                                # straight
    assert np.allclose(m.walking_direction(), [0, 0, 1], atol=0.02)
    lowest = foot_points(params_of(m), m)[..., 1].min(axis=(1, 2))
    assert lowest.min() > -0.001 and np.abs(lowest).max() < 0.002   # always standing on the floor y = 0


def test_realized_speed_matches_the_parameters(walkers):
    for m in walkers.values():
        p = params_of(m)
        forward = m.root_positions[-1, 2] - m.root_positions[0, 2]
        assert forward / m.duration == pytest.approx(p.speed_m_s, rel=0.02)


def test_stance_feet_do_not_skate(walkers):
    for m in walkers.values():
        points = foot_points(params_of(m), m)                      # (F, feet, heel/ball, 3)
        for foot in range(2):
            for point in range(2):
                track = points[:, foot, point]
                contact = track[:, 1] < 0.002
                edges = np.flatnonzero(np.diff(np.concatenate([[0], contact.astype(int), [0]])))
                for start, stop in zip(edges[0::2], edges[1::2], strict=True):
                    slide = np.linalg.norm(track[start:stop, [0, 2]] - track[start, [0, 2]], axis=1).max()
                    assert slide < 0.015, f"seed foot {foot} point {point} slides {slide * 100:.1f} cm"


def test_foot_contacts_alternate_with_the_planned_stance(walkers):
    for m in walkers.values():
        p = params_of(m)
        events = m.meta["true_events"]
        for foot in ("left", "right"):
            kinds = [kind for f, kind, _ in events if f == foot]
            assert all(a != b for a, b in zip(kinds, kinds[1:], strict=False))
            times = [(kind, t) for f, kind, t in events if f == foot]
            stances = [b[1] - a[1] for a, b in zip(times, times[1:], strict=False) if a[0] == "heel_strike"]
            assert np.mean(stances) == pytest.approx(p.stance_fraction * p.cycle_duration_s, rel=0.06)
        # double support: the other foot leaves the floor after this one lands
        strikes = [t for f, kind, t in events if f == "left" and kind == "heel_strike"]
        offs = [t for f, kind, t in events if f == "right" and kind == "toe_off"]
        gaps = [min(o - s for o in offs if o > s) for s in strikes if any(o > s for o in offs)]
        assert 0.05 < np.median(gaps) < 0.2


def sagittal_angle(m: Motion, upper: str, lower: str) -> np.ndarray:
    """Forward angle (degrees) of the segment upper→lower from straight down."""
    pos = m.world_positions()
    v = pos[:, m.skeleton.index(lower)] - pos[:, m.skeleton.index(upper)]
    return np.degrees(np.arctan2(v[:, 2], -v[:, 1]))


def test_joint_angles_are_shaped_like_real_gait(walkers):
    for m in walkers.values():
        p = params_of(m)
        thigh = sagittal_angle(m, "LeftUpLeg", "LeftLeg")
        shank = sagittal_angle(m, "LeftLeg", "LeftFoot")
        knee = thigh - shank
        assert knee.max() == pytest.approx(p.knee_swing_flexion_deg, abs=10)   # swing peak near 60°
        # thigh flexion/extension range (normative 40-55°; foot locking adds some extension at toe-off)
        assert 30 < np.ptp(thigh) < 75 and 20 < thigh.max() < 45
        # arms swing opposite to the legs: the left arm is back when the left thigh is forward
        arm = sagittal_angle(m, "LeftArm", "LeftForeArm")
        assert np.corrcoef(arm, thigh)[0, 1] < -0.6
        # a stance-phase knee flexion bump (loading response) exists: two local maxima per cycle
        cycle_frames = int(round(p.cycle_duration_s * m.fps))
        peaks = np.flatnonzero((knee[1:-1] > knee[:-2]) & (knee[1:-1] >= knee[2:]) & (knee[1:-1] > 8))
        assert len(peaks) >= 2 * (m.n_frames // cycle_frames) - 1


def test_seeds_give_visibly_different_gaits(walkers):
    heights = [m.skeleton.height() for m in walkers.values()]
    durations = [params_of(m).cycle_duration_s for m in walkers.values()]
    assert np.ptp(heights) > 0.1 and np.ptp(durations) > 0.05
    a, b = walkers[0].world_positions(), walkers[1].world_positions()
    assert np.abs(a - b).mean() > 0.05


def test_params_object_and_seed_give_the_same_walk():
    p = WalkerParams.random(11)
    assert generate_walker(p, duration_s=2.0).content_hash() == generate_walker(11, duration_s=2.0).content_hash()
    asym = generate_walker(with_changes(p, asymmetry=0.15), duration_s=2.0)
    assert asym.content_hash() != generate_walker(p, duration_s=2.0).content_hash()


# ----------------------------------------------------------------------------- Kinect-like noise model
def test_kinect_capture_has_the_v2_body_at_30_hz(walkers):
    from motion.noise import KINECT_V2_JOINTS, kinect_capture

    walk = walkers[1]
    capture = kinect_capture(walk, seed=3)
    assert capture.format == "kinect-v2" and capture.fps == 30.0 and not capture.is_rotational
    assert capture.skeleton.names == [n for n, _ in KINECT_V2_JOINTS] and len(capture.skeleton.names) == 25
    assert capture.n_frames == int(walk.duration * 30) + 1
    assert set(np.unique(capture.tracking)) == {0, 1, 2}
    assert 0.002 < (capture.tracking == 0).mean() < 0.05 and 0.005 < (capture.tracking == 1).mean() < 0.1
    sk = capture.skeleton
    hips_kinect = np.linalg.norm(capture.joint("HipLeft") - capture.joint("HipRight"), axis=1).mean()
    hips_mocap = np.linalg.norm(walk.joint("LeftUpLeg") - walk.joint("RightUpLeg"), axis=1).mean()
    assert hips_kinect > 1.2 * hips_mocap                                   # Kinect hips sit wider
    assert sk.has("pelvis", "left_ankle", "left_toe", "right_wrist", "head")


def test_kinect_jitter_is_correlated_and_sized_as_asked(walkers):
    from motion.noise import kinect_body, kinect_capture

    walk = walkers[2]
    capture = kinect_capture(walk, seed=1, jitter_m=0.02, dropout_rate=0.0, inferred_rate=0.0)
    _, clean = kinect_body(walk.resampled(30.0))
    error = capture.positions - clean
    torso = [capture.skeleton.index(n) for n in ("SpineBase", "SpineMid", "SpineShoulder", "Neck", "Head")]
    assert np.std(error[:, torso]) == pytest.approx(0.02, rel=0.2)
    e = error[:, torso].reshape(len(error), -1)
    lag1 = np.mean([np.corrcoef(e[1:, k], e[:-1, k])[0, 1] for k in range(e.shape[1])])
    assert lag1 == pytest.approx(np.exp(-1 / (30 * 0.1)), abs=0.1)       # AR(1), 0.1 s correlation time
    assert (capture.tracking == 2).all()
    again = kinect_capture(walk, seed=1, jitter_m=0.02, dropout_rate=0.0, inferred_rate=0.0)
    assert np.array_equal(again.positions, capture.positions)               # seeded


def test_kinect_dropouts_freeze_or_vanish(walkers):
    from motion.noise import kinect_capture

    walk = walkers[0]
    frozen = kinect_capture(walk, seed=2, dropout_rate=0.5)
    lost = frozen.tracking == 0
    f, j = np.argwhere(lost[1:] & lost[:-1])[0] + [1, 0]
    assert np.array_equal(frozen.positions[f, j], frozen.positions[f - 1, j])
    vanished = kinect_capture(walk, seed=2, dropout_rate=0.5, dropout="nan")
    assert np.isnan(vanished.positions[vanished.tracking == 0]).all()
    assert not np.isnan(vanished.positions[vanished.tracking > 0]).any()
    with pytest.raises(GaitwebError, match="dropout"):
        kinect_capture(walk, dropout="blur")


def test_camera_space_captures_read_back_into_the_walker_frame(walkers, tmp_path):
    from motion.formats.kinect import read_kinect
    from motion.noise import Camera, kinect_capture, write_kinect_csv

    walk = walkers[3]
    side = kinect_capture(walk, seed=4, camera="side")
    assert side.meta["space"] == "camera"
    depth = side.joint("SpineBase")[:, 2]
    assert np.all((depth > 3.5) & (depth < 4.5))                  # 4 m to the side, walking across the view
    assert np.ptp(side.joint("SpineBase")[:, 0]) > 3.0
    # the sensor stands at the walker's left: the right (far) shoulder hides behind the torso and is inferred
    inferred = (side.tracking == 1).mean(axis=0)
    names = side.skeleton.names
    assert inferred[names.index("ShoulderRight")] > 0.8 > 0.2 > inferred[names.index("ShoulderLeft")]
    write_kinect_csv(side, tmp_path / "side.csv")
    (back,) = read_kinect(tmp_path / "side.csv")[:1]
    pelvis = back.pelvis_trajectory()
    assert np.ptp(pelvis[:, 2]) > 2.5 and np.ptp(pelvis[:, 0]) < 0.3     # +Z along the walk again
    assert np.nanmedian(pelvis[:, 1]) == pytest.approx(walk.pelvis_trajectory()[:, 1].mean(), abs=0.1)
    # a camera straight ahead that the walker comes too close to: the legs leave the view
    close = Camera(position=(0.0, 0.8, 5.0), target=(0.0, 0.7, 0.0))
    near = kinect_capture(walk, seed=4, camera=close)
    ankle = near.skeleton.index("AnkleLeft")
    distance = near.joint("SpineBase")[:, 2]
    assert (near.tracking[distance < 1.0, ankle] == 0).all() and (near.tracking[distance > 2.5, ankle] > 0).mean() > 0.9
    with pytest.raises(GaitwebError, match="preset"):
        kinect_capture(walk, camera="ceiling")
