"""Kinect-class readers, camera → walker frame, and detection of bad sensor recordings.

Real files: /work/shared/data/kinect (Andersson long text, UCalgary wide CSV, GaitKinect .skl TSV).
Synthetic walks are built here from a simple stance/swing foot model, so the expected result is known.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from motion import Motion, MotionFormatError
from motion.filters import lowpass
from motion.formats.kinect import parse_kinect, read_kinect, sniff_kinect
from motion.motion import NOT_TRACKED

KINECT = "kinect"


def kinect_files(root: Path) -> list[Path]:
    folder = root / KINECT
    return sorted(
        [
            *folder.glob("andersson_kinectgait/Person*/*.txt"),
            *folder.glob("ucalgary_btlabs/*/*/*.csv"),
            *folder.glob("gaitkinect_ranbernstein/*/*.skl"),
        ]
    )


# ----------------------------------------------------------------------------- synthetic walks
V2_NAMES = [
    "SpineBase",
    "SpineMid",
    "SpineShoulder",
    "Neck",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
]


def two_bone_knee(hip: np.ndarray, ankle: np.ndarray, thigh: float = 0.48, shin: float = 0.46) -> np.ndarray:
    """Knee position bending forward (+Z) between hip and ankle, bones of fixed length."""
    d = np.minimum(np.linalg.norm(ankle - hip, axis=1, keepdims=True), thigh + shin - 1e-6)
    u = (ankle - hip) / np.linalg.norm(ankle - hip, axis=1, keepdims=True)
    along = (thigh**2 - shin**2 + d**2) / (2 * d)
    w = np.array([0.0, 0.0, 1.0]) - u[:, 2:3] * u
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    return hip + along * u + np.sqrt(np.maximum(thigh**2 - along**2, 0)) * w


def synthetic_walk(
    duration: float = 4.0,
    fps: float = 30.0,
    speed: float = 1.2,
    period: float = 1.1,
    curve_radius: float | None = None,
) -> np.ndarray:
    """(F, 19, 3) Kinect v2 joint positions of a walk in the walker frame (Y up, +Z forward, +X left, origin
    on the floor under the first-frame pelvis). Stance feet stay put on y = 0; with ``curve_radius`` the
    path bends to the left on a circle."""
    t = np.arange(int(duration * fps)) / fps
    stride = speed * period
    s = speed * t  # distance walked
    body = {}
    pelvis_h = 0.95 + 0.02 * np.cos(4 * np.pi * t / period)
    local = {
        "SpineBase": (0, 0, 0),
        "SpineMid": (0, 0.25, 0),
        "SpineShoulder": (0, 0.5, 0),
        "Neck": (0, 0.58, 0),
        "Head": (0, 0.72, 0.02),
        "ShoulderLeft": (0.18, 0.48, 0),
        "ShoulderRight": (-0.18, 0.48, 0),
        "HipLeft": (0.09, -0.05, 0),
        "HipRight": (-0.09, -0.05, 0),
    }
    for name, (x, y, z) in local.items():
        body[name] = np.stack([np.full_like(t, x), pelvis_h + y, s + z], axis=1)
    for side, sign, phase in (("Left", 1, 0.0), ("Right", -1, 0.5)):
        u = t / period + phase
        cycle, p = np.floor(u), u - np.floor(u)
        swing = np.clip((p - 0.6) / 0.4, 0, 1)
        ease = swing * swing * (3 - 2 * swing)
        foot_s = stride * (cycle + ease - phase + 0.3)  # ±0.3 strides about the pelvis during stance
        lift = 0.12 * np.sin(np.pi * swing)
        foot = np.stack([np.full_like(t, 0.1 * sign), lift, foot_s], axis=1)
        ankle = foot + np.array([0, 0.08, -0.12])
        hip = body[f"Hip{side}"]
        knee = two_bone_knee(hip, ankle)
        body[f"Foot{side}"], body[f"Ankle{side}"], body[f"Knee{side}"] = foot, ankle, knee
        arm = -0.25 * np.sin(2 * np.pi * (u - 0.25))
        shoulder = body[f"Shoulder{side}"]
        body[f"Elbow{side}"] = shoulder + np.stack([0 * t, -0.28 + 0 * t, 0.1 * arm], axis=1)
        body[f"Wrist{side}"] = body[f"Elbow{side}"] + np.stack([0 * t, -0.25 + 0 * t, 0.2 * arm], axis=1)
    pos = np.stack([body[n] for n in V2_NAMES], axis=1)
    if curve_radius is not None:  # bend the straight walk onto a circle to the left
        along, across = pos[..., 2], pos[..., 0]
        angle = along / curve_radius
        r = curve_radius - across
        pos = np.stack([curve_radius - r * np.cos(angle), pos[..., 1], r * np.sin(angle)], axis=-1)
    return pos


CAMERA = Rotation.from_euler("xyz", [10.0, 75.0, 2.0], degrees=True)  # tilted, walk nearly across the view


def to_camera(walker: np.ndarray, jitter: float = 0.003) -> np.ndarray:
    """Walker frame → the camera space of a sensor 0.8 m above the floor, 7 m from the walk's middle, with
    Kinect-like jitter (a real sensor never repeats a position exactly)."""
    middle = np.array([0.0, 0.0, (walker[:, 0, 2].min() + walker[:, 0, 2].max()) / 2])
    moved = CAMERA.apply((walker - middle).reshape(-1, 3)).reshape(walker.shape)
    return moved + [0.2, -0.8, 7.0] + np.random.default_rng(11).normal(0, jitter, walker.shape)


def write_wide(
    path: Path,
    positions: np.ndarray,
    fps: float = 30.0,
    tracking: np.ndarray | None = None,
    names: list[str] = V2_NAMES,
) -> Path:
    columns = {"Time_ms": np.arange(len(positions)) * 1000.0 / fps}
    for j, name in enumerate(names):
        for a, axis in enumerate("XYZ"):
            columns[f"{name}_{axis}"] = positions[:, j, a]
        if tracking is not None:
            columns[f"{name}_tracked"] = tracking[:, j]
    pd.DataFrame(columns).to_csv(path, index=False)
    return path


def joint(m: Motion, name: str) -> np.ndarray:
    return m.positions[:, m.skeleton.index(name)]


# ----------------------------------------------------------------------------- real files
def test_every_real_kinect_file_parses_with_joints_mapped_by_name(shared_data):
    files = kinect_files(shared_data)
    assert len(files) >= 60
    for path in files:
        segments = read_kinect(path)
        assert segments, path
        for m in segments:
            assert m.format in ("kinect-v1", "kinect-v2"), path
            assert m.skeleton.has("pelvis", "left_hip", "right_knee", "left_ankle", "right_toe", "head"), path
            assert m.skeleton.names[0] == m.skeleton.names[m.skeleton.canonical["pelvis"]]
            assert m.fps > 15 and m.n_frames >= 15
            assert m.meta["space"] in ("walker", "camera")
            legs = [
                m.skeleton.canonical[f"{s}_{p}"] for s in ("left", "right") for p in ("knee", "ankle", "toe")
            ]
            assert np.isfinite(m.positions[:, legs]).mean() > 0.95, path


def test_andersson_has_no_timestamps_and_gets_30hz_with_a_warning(shared_data):
    path = shared_data / KINECT / "andersson_kinectgait/Person003/2.txt"
    segments = read_kinect(path, clean=False, walker_frame=False)
    assert len(segments) == 1
    m = segments[0]
    assert m.fps == 30.0 and m.n_frames == 619 and m.format == "kinect-v1"
    assert any("nominal 30 Hz" in w for w in m.warnings)
    assert m.skeleton.canonical["pelvis"] == m.skeleton.index("Hip-centro")
    first = Path(path).read_text().splitlines()[:20]
    head = next(line for line in first if line.startswith("Head;"))
    assert np.allclose(joint(m, "Head")[0], [float(v) for v in head.split(";")[1:]])


def test_andersson_truncated_last_frame_is_dropped_with_a_warning(shared_data, tmp_path):
    lines = (shared_data / KINECT / "andersson_kinectgait/Person001/1.txt").read_text().splitlines()
    cut = tmp_path / "cut.txt"
    cut.write_text("\n".join(lines[: 20 * 100 + 7]))
    m = read_kinect(cut, clean=False, walker_frame=False)[0]
    assert m.n_frames == 100
    assert any("line 2001" in w and "incomplete" in w for w in m.warnings)


def test_gaitkinect_time_gaps_split_segments(shared_data):
    path = shared_data / KINECT / "gaitkinect_ranbernstein/miky/alon_multi_left.skl"
    table = pd.read_csv(path, sep="\t")
    dt = np.diff(table["timestamp"].to_numpy(float))  # milliseconds
    frame_ms = np.mean(dt[dt <= 2.5 * np.median(dt)])
    gaps = int((dt > 2.5 * frame_ms).sum())
    assert gaps >= 10
    segments = read_kinect(path, clean=False, walker_frame=False)
    assert len(segments) == gaps + 1
    assert sum(m.n_frames for m in segments) >= len(table) - gaps
    starts = [m.meta["start_s"] for m in segments]
    assert starts == sorted(starts) and starts[0] == 0.0
    assert segments[0].fps == pytest.approx(1000.0 / frame_ms, rel=1e-6)


def test_tracking_states_are_kept(shared_data):
    path = shared_data / KINECT / "gaitkinect_ranbernstein/miky/pd_1_a.skl"
    table = pd.read_csv(path, sep="\t")
    segments = read_kinect(path, clean=False, walker_frame=False)
    raw = table["AnkleLeft_tracked"].to_numpy()
    ours = np.concatenate([m.tracking[:, m.skeleton.index("AnkleLeft")] for m in segments])
    m = segments[0]
    assert set(np.unique(ours)) <= {0, 1, 2}
    assert (ours == 1).mean() == pytest.approx((raw[: len(raw)] == 1).mean(), abs=0.05)
    assert (m.tracking == 1).any() and (m.tracking == 2).any()


def test_shuffled_columns_give_the_same_motion(shared_data, tmp_path):
    path = shared_data / KINECT / "gaitkinect_ranbernstein/kinect_v2/first_v2.skl"
    table = pd.read_csv(path, sep="\t")
    rng = np.random.default_rng(7)
    shuffled = table[list(rng.permutation(table.columns))]
    out = tmp_path / "shuffled.tsv"
    shuffled.to_csv(out, sep="\t", index=False)
    a, b = read_kinect(path), read_kinect(out)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.skeleton.names == y.skeleton.names
        assert np.array_equal(x.positions, y.positions, equal_nan=True)
        assert np.array_equal(x.tracking, y.tracking)


def test_ucalgary_grouped_header_shuffled_by_joint(shared_data, tmp_path):
    path = shared_data / KINECT / "ucalgary_btlabs/sub6/Run1/subject6_Seq_1_Gen_M_GeometricPositions_N.csv"
    header, *rows = path.read_text().splitlines()
    cells = [c.strip() for c in header.split(",")]
    groups = [list(range(i, i + 3)) for i in range(0, 54, 3)]  # "<Joint> X", "Y", "Z" come in threes
    order = [c for g in np.random.default_rng(3).permutation(len(groups)) for c in groups[g]] + list(
        range(54, 62)
    )
    lines = [",".join(cells[c] for c in order)]
    lines += [",".join(r.split(",")[c] for c in order) for r in rows]
    out = tmp_path / "shuffled.csv"
    out.write_text("\n".join(lines))
    a, b = (
        read_kinect(path, clean=False, walker_frame=False)[0],
        read_kinect(out, clean=False, walker_frame=False)[0],
    )
    assert a.skeleton.names == b.skeleton.names and len(a.skeleton.names) == 18
    assert np.array_equal(a.positions, b.positions)
    assert "ShoulDX" in a.meta["ignored_columns"]


# ----------------------------------------------------------------------------- walker frame
def test_ucalgary_toward_camera_walks_in_the_walker_frame(shared_data):
    checked = 0
    for path in sorted((shared_data / KINECT / "ucalgary_btlabs").glob("*/Run[12]/*_N.csv")):
        m = read_kinect(path)[0]
        if {"body_switch", "unreliable_floor"} & set(m.meta["flags"]) or m.n_frames < 60:
            continue
        feet = m.positions[:, [m.skeleton.canonical["left_toe"], m.skeleton.canonical["right_toe"]], 1]
        stance = np.nanmin(feet, axis=1)
        assert abs(np.nanmedian(stance)) < 0.02, path
        pelvis = m.pelvis_trajectory()
        assert 0.6 < np.median(pelvis[:, 1]) < 1.2, path  # SpineBase above Kinect's foot joint
        assert pelvis[-1, 2] - pelvis[0, 2] > 1.5, path  # progress along +Z ...
        assert abs(pelvis[-1, 0] - pelvis[0, 0]) < 0.3, path  # ... not sideways
        assert np.linalg.norm(pelvis[0, [0, 2]]) < 1e-9
        hips = joint(m, "Hip Left")[:, 0] - joint(m, "Hip Right")[:, 0]
        assert np.median(hips) > 0.05, path  # +X is the walker's left: no mirroring
        sensor = np.array(m.meta["sensor_position"])
        assert 0.5 < sensor[1] < 1.5 and sensor[2] > 3.5, path  # the camera stands ahead, 0.5-1.5 m high
        checked += 1
    assert checked >= 18


@pytest.mark.parametrize("name", ["micha_walk.skl", "micha_start.skl"])
def test_real_walks_across_the_view_in_the_walker_frame(shared_data, name):
    m = read_kinect(shared_data / KINECT / "gaitkinect_ranbernstein/miky" / name)[0]
    pelvis = m.pelvis_trajectory()
    assert pelvis[-1, 2] - pelvis[0, 2] > 1.8  # the walk runs along +Z ...
    assert abs(pelvis[-1, 0] - pelvis[0, 0]) < 0.3  # ... though the sensor saw it sideways
    sensor = np.array(m.meta["sensor_position"])
    assert abs(sensor[0]) > 1.5  # the camera stands to the side of the walk
    feet = m.positions[:, [m.skeleton.canonical["left_toe"], m.skeleton.canonical["right_toe"]], 1]
    assert abs(np.nanmedian(np.nanmin(feet, axis=1))) < 0.02
    assert 0.8 < np.median(pelvis[:, 1]) < 1.2
    assert stance_foot_speed(m) < 0.35


def test_synthetic_walk_in_a_tilted_rotated_camera_is_recovered(tmp_path):
    truth = synthetic_walk()
    camera = to_camera(truth, jitter=0.004)
    m = read_kinect(write_wide(tmp_path / "walk.csv", camera))[0]
    assert m.format == "kinect-v2" and m.meta["space"] == "walker"
    ours = np.stack([joint(m, n) for n in V2_NAMES], axis=1)
    assert np.abs(ours - truth).max() < 0.05
    assert np.sqrt(np.mean((ours - truth) ** 2)) < 0.012
    assert np.allclose(m.meta["floor_normal_camera"], CAMERA.apply([0, 1, 0]), atol=0.02)
    assert not m.meta["sensor_follows_walker"]


def test_generated_walker_seen_by_a_tilted_camera_is_recovered(tmp_path):
    from motion.walker import generate_walker

    walker = generate_walker(3, duration_s=4.0, fps=30.0)
    truth = walker.world_positions()
    path = write_wide(tmp_path / "walker.csv", to_camera(truth), names=walker.skeleton.names)
    m = read_kinect(path)[0]
    assert m.meta["space"] == "walker" and not m.meta["flags"]
    ours = np.stack([joint(m, n) for n in walker.skeleton.names], axis=1)
    assert np.sqrt(np.mean((ours - truth) ** 2)) < 0.015
    assert np.abs(ours - truth).max() < 0.06


@pytest.mark.parametrize("camera", ["side", "front", "oblique"])
def test_simulated_kinect_captures_of_a_walker_come_back_in_the_walker_frame(tmp_path, camera):
    """Round trip through the noise wing: walker → Kinect-v2-like capture in camera space (jitter, inferred
    joints, dropouts, field of view) → CSV → read_kinect."""
    from motion.noise import kinect_body, kinect_capture, write_kinect_csv
    from motion.walker import generate_walker

    walker = generate_walker(7, duration_s=8.0, fps=60.0)
    names, clean = kinect_body(walker.resampled(30.0))
    write_kinect_csv(kinect_capture(walker, seed=0, camera=camera), tmp_path / "capture.csv")
    m = read_kinect(tmp_path / "capture.csv")[0]
    pelvis = m.pelvis_trajectory()
    assert np.median(pelvis[:, 1]) == pytest.approx(
        np.median(clean[:, names.index("SpineBase"), 1]), abs=0.04
    )
    assert pelvis[-1, 2] - pelvis[0, 2] > 1.5 and abs(pelvis[-1, 0] - pelvis[0, 0]) < 0.2
    assert m.meta["floor_rms_m"] < 0.04
    assert np.median(joint(m, "HipLeft")[:, 0] - joint(m, "HipRight")[:, 0]) > 0.05
    if camera == "front":  # the walker stops 1 m before the sensor: the feet leave the field of view
        assert "legs_out_of_view" in m.meta["flags"]


def test_walker_frame_of_a_rotational_motion_in_a_tilted_frame():
    from motion.frames import to_walker_frame
    from motion.walker import generate_walker

    walker = generate_walker(5, duration_s=4.0, fps=30.0)
    tilted = walker.transformed(CAMERA, np.array([0.3, -0.9, 6.0]))
    back = to_walker_frame(tilted)
    assert back.is_rotational
    assert np.abs(back.world_positions() - walker.world_positions()).max() < 0.03


def test_a_ten_frame_clip_is_read(tmp_path):
    m = read_kinect(write_wide(tmp_path / "short.csv", to_camera(synthetic_walk())[:10]))
    assert len(m) == 1 and m[0].n_frames == 10 and m[0].meta["space"] == "walker"


def test_curved_walk_heading_follows_the_path(tmp_path):
    truth = synthetic_walk(curve_radius=3.0)
    m = read_kinect(write_wide(tmp_path / "curve.csv", to_camera(truth)))[0]
    heading = np.unwrap(m.meta["heading"])
    turned = heading[-15:].mean() - heading[:15].mean()
    walked = 1.2 * 4.0
    assert turned == pytest.approx(walked / 3.0, abs=0.35)  # radians turned = arc length / radius
    assert abs(heading[:45].mean()) < 0.1  # +Z is the mean walking direction over the first 1.5 s
    assert abs(np.nanmedian(np.nanmin(m.positions[:, [14, 18], 1], axis=1))) < 0.02


def test_sensor_that_follows_the_walker_is_detected_and_translation_rebuilt(tmp_path):
    truth = synthetic_walk()
    pelvis = truth[:, 0]
    followed = truth - pelvis[:, None, :] * np.array([0, 0, 1.0])  # the view keeps the pelvis centred
    camera = to_camera(followed)
    m = read_kinect(write_wide(tmp_path / "follow.csv", camera))[0]
    assert m.meta["sensor_follows_walker"]
    assert any("followed the walker" in w for w in m.warnings)
    path = m.pelvis_trajectory()
    assert path[-1, 2] - path[0, 2] == pytest.approx(pelvis[-1, 2] - pelvis[0, 2], rel=0.2)
    assert abs(path[-1, 0] - path[0, 0]) < 0.3


def stance_foot_speed(m: Motion) -> float:
    """Median horizontal speed (m/s) of the lower foot, low-passed at 4 Hz against Kinect jitter."""
    m = lowpass(m, 4.0)
    feet = [m.skeleton.canonical["left_toe"], m.skeleton.canonical["right_toe"]]
    lower = np.argmin(m.positions[:, feet, 1], axis=1)
    foot = m.positions[np.arange(m.n_frames), np.array(feet)[lower]][:, [0, 2]]
    speed = np.linalg.norm(np.diff(foot, axis=0), axis=1) * m.fps
    return float(np.median(speed[lower[1:] == lower[:-1]]))


def test_andersson_turntable_walk_in_the_walker_frame(shared_data):
    path = shared_data / KINECT / "andersson_kinectgait/Person003/2.txt"
    m = read_kinect(path)[0]
    assert m.meta["sensor_follows_walker"]
    assert stance_foot_speed(m) < 0.3  # the rebuilt translation keeps the stance foot (nearly) still ...
    assert 0.7 < m.speed() < 1.5  # ... and the walker moves at a walking speed
    feet = m.positions[:, [m.skeleton.canonical["left_toe"], m.skeleton.canonical["right_toe"]], 1]
    assert abs(np.nanmedian(np.nanmin(feet, axis=1))) < 0.02
    assert 0.8 < np.median(m.pelvis_trajectory()[:, 1]) < 1.2
    assert len(m.meta["heading"]) == m.n_frames


# ----------------------------------------------------------------------------- pathologies
@pytest.mark.parametrize(
    "name, reason",
    [
        ("sub11/Run1/subject11_Seq_1_Gen_F_GeometricPositions_N.csv", "pelvis jumped"),
        ("sub3/Run2/subject3_Seq_2_Gen_F_GeometricPositions_N.csv", "pelvis jumped"),
    ],
)
def test_real_ucalgary_body_switch_is_flagged_and_cut(shared_data, name, reason):
    path = shared_data / KINECT / "ucalgary_btlabs" / name
    raw = read_kinect(path, clean=False, walker_frame=False)[0]
    pelvis = raw.pelvis_trajectory()
    jump = int(np.argmax(np.linalg.norm(np.diff(pelvis, axis=0), axis=1))) + 1
    segments = read_kinect(path)
    assert len(segments) == 1
    m = segments[0]
    assert "body_switch" in m.meta["flags"]
    assert any(reason in w for w in m.warnings)
    start, stop = m.meta["start_s"] * 30, m.meta["start_s"] * 30 + m.n_frames
    assert stop <= jump or start >= jump  # the kept stretch does not cross the switch
    assert np.linalg.norm(np.diff(m.pelvis_trajectory(), axis=0), axis=1).max() < 0.2


def test_real_ucalgary_legs_leaving_the_view_near_the_camera_are_cut(shared_data):
    path = shared_data / KINECT / "ucalgary_btlabs/sub12/Run1/subject12_Seq_1_Gen_F_GeometricPositions_N.csv"
    m = read_kinect(path)[0]
    assert "legs_out_of_view" in m.meta["flags"]
    assert m.n_frames < 100
    assert any("legs out of view" in w and "cut" in w for w in m.warnings)


def test_synthetic_bystander_switch_is_flagged_and_cut(tmp_path):
    truth = synthetic_walk()
    bystander = truth * 1.15 + np.array([1.8, 0, 0.5])
    mixed = truth.copy()
    mixed[100:] = bystander[100:]
    m_list = read_kinect(write_wide(tmp_path / "switch.csv", to_camera(mixed)))
    assert len(m_list) == 1
    m = m_list[0]
    assert "body_switch" in m.meta["flags"] and m.n_frames == 100
    assert any("another body" in w for w in m.warnings)


def test_synthetic_switch_to_a_taller_body_nearby_is_caught_by_its_torso(tmp_path):
    truth = synthetic_walk()
    pelvis = truth[:, :1]
    taller = pelvis + 1.35 * (truth - pelvis) + np.array([0.2, 0.0, 0.0])  # no jump, a bigger skeleton
    mixed = truth.copy()
    mixed[70:] = taller[70:]
    assert np.linalg.norm(mixed[70, 0] - mixed[69, 0]) < 0.3
    m = read_kinect(write_wide(tmp_path / "taller.csv", to_camera(mixed)))[0]
    assert "body_switch" in m.meta["flags"]
    assert any("torso length changed" in w for w in m.warnings)
    assert m.n_frames <= 72


def test_synthetic_leg_dropout_is_flagged_and_trimmed(tmp_path):
    truth = synthetic_walk()
    camera = to_camera(truth)
    legs = [V2_NAMES.index(n) for n in ("AnkleLeft", "FootLeft", "AnkleRight", "FootRight")]
    camera[110:, legs] = camera[110, legs]  # feet frozen as the sensor loses them
    tracking = np.full(camera.shape[:2], 2)
    tracking[110:, legs] = 1
    m = read_kinect(write_wide(tmp_path / "dropout.csv", camera, tracking=tracking))[0]
    assert "legs_out_of_view" in m.meta["flags"]
    assert m.n_frames <= 111
    assert np.isfinite(m.positions).all()


def test_real_walks_away_from_the_sensor_get_left_and_right_swapped_back(shared_data):
    segments = read_kinect(shared_data / KINECT / "gaitkinect_ranbernstein/miky/pd_1_a.skl")
    away = [m for m in segments if m.meta["sensor_position"][2] < 0]  # the sensor is behind the walker
    toward = [m for m in segments if m.meta["sensor_position"][2] > 0]
    assert away and toward
    assert all("back_view_swapped" in m.meta["flags"] for m in away)
    assert not any("back_view_swapped" in m.meta["flags"] for m in toward)
    for m in segments:  # +X is the walker's left once the labels are right
        assert np.median(joint(m, "HipLeft")[:, 0] - joint(m, "HipRight")[:, 0]) > 0.05


def test_synthetic_mirrored_labels_are_swapped_back(tmp_path):
    truth = synthetic_walk()
    swapped = [n.replace("Left", "@").replace("Right", "Left").replace("@", "Right") for n in V2_NAMES]
    m = read_kinect(write_wide(tmp_path / "back.csv", to_camera(truth), names=swapped))[0]
    assert "back_view_swapped" in m.meta["flags"]
    ours = np.stack([joint(m, n) for n in V2_NAMES], axis=1)
    assert np.sqrt(np.mean((ours - truth) ** 2)) < 0.012


def test_a_recording_with_no_good_stretch_is_returned_uncut_with_warnings(tmp_path):
    camera = to_camera(synthetic_walk())
    legs = [V2_NAMES.index(n) for n in ("KneeLeft", "AnkleLeft", "FootLeft")]
    camera[:, legs] = camera[0, legs]  # the left leg never moves: frozen all along
    segments = read_kinect(write_wide(tmp_path / "frozen.csv", camera), walker_frame=False)
    assert len(segments) == 1 and segments[0].n_frames == len(camera)
    assert "legs_out_of_view" in segments[0].meta["flags"]
    assert any("returned uncut" in w for w in segments[0].warnings)


def test_all_zero_joints_are_reported_and_not_tracked(tmp_path):
    camera = to_camera(synthetic_walk(duration=3.0))
    camera[40:43, V2_NAMES.index("WristLeft")] = 0.0
    m = read_kinect(write_wide(tmp_path / "zeros.csv", camera), walker_frame=False)[0]
    assert "zero_joints" in m.meta["flags"]
    assert any("all-zero" in w and "WristLeft (3)" in w for w in m.warnings)
    wrist = m.skeleton.index("WristLeft")
    assert np.isfinite(m.positions[40:43, wrist]).all()  # a 0.1 s gap: interpolated ...
    assert (m.tracking[40:43, wrist] == 1).all()  # ... and marked inferred


# ----------------------------------------------------------------------------- layouts and errors
def test_json_form_round_trip(tmp_path):
    truth = synthetic_walk(duration=3.0) + np.random.default_rng(5).normal(0, 0.002, (90, 19, 3))
    frames = [
        {"t": i / 30.0, "joints": {n: [*truth[i, j].tolist(), 2] for j, n in enumerate(V2_NAMES)}}
        for i in range(len(truth))
    ]
    doc = {"sensor": "kinect-v2", "fps": 30, "space": "world", "frames": frames}
    path = tmp_path / "walk.json"
    path.write_text(json.dumps(doc))
    m = read_kinect(path)[0]
    assert sniff_kinect(path.read_text())
    assert m.format == "kinect-v2" and m.meta["layout"] == "json"
    assert np.allclose(joint(m, "FootLeft"), truth[:, V2_NAMES.index("FootLeft")])


@pytest.mark.parametrize(
    "style, separator",
    [("{j}_{a}", ","), ("{j} {a}", "\t"), ("{j}{a}", ";"), ("{j}.{a}", ","), ("{j}_{a}", " ")],
)
def test_column_spellings_and_delimiters(tmp_path, style, separator):
    camera = to_camera(synthetic_walk(duration=2.0))
    header = ["time"] + [
        style.format(j=n, a=a.lower() if "." in style else a) for n in V2_NAMES for a in "XYZ"
    ]
    rows = [[f"{i / 30:.4f}"] + [f"{v:.6f}" for v in frame.ravel()] for i, frame in enumerate(camera)]
    path = tmp_path / "styles.txt"
    path.write_text("\n".join(separator.join(r) for r in [header, *rows]))
    m = read_kinect(path, clean=False, walker_frame=False)[0]
    ours = np.stack([joint(m, n) for n in V2_NAMES], axis=1)
    assert np.allclose(ours, camera, atol=1e-6)
    assert m.meta["time_unit"] == "s"


@pytest.mark.parametrize("unit, scale", [("s", 1.0), ("ms", 1e3), ("ticks", 1e7)])
def test_time_units_are_told_from_magnitudes(tmp_path, unit, scale):
    camera = to_camera(synthetic_walk(duration=2.0))
    path = write_wide(tmp_path / "t.csv", camera)
    table = pd.read_csv(path)
    table = table.rename(columns={"Time_ms": "timestamp"})
    table["timestamp"] = np.arange(len(table)) / 30.0 * scale + 12345.0 * scale
    table.to_csv(path, index=False)
    m = read_kinect(path, walker_frame=False)[0]
    assert m.fps == pytest.approx(30.0)
    assert m.meta["time_unit"] == unit


def test_tracking_states_written_as_sdk_names(tmp_path):
    camera = to_camera(synthetic_walk(duration=2.0))
    tracking = np.full(camera.shape[:2], 2)
    tracking[10:12, V2_NAMES.index("WristLeft")] = 1
    tracking[30, V2_NAMES.index("Head")] = 0
    path = write_wide(tmp_path / "states.csv", camera, tracking=tracking)
    table = pd.read_csv(path)
    states = [c for c in table.columns if c.endswith("_tracked")]
    table[states] = table[states].replace({0: "NotTracked", 1: "Inferred", 2: "Tracked"})
    table.to_csv(path, index=False)
    m = read_kinect(path, clean=False, walker_frame=False)[0]
    ours = m.tracking[:, [m.skeleton.index(n) for n in V2_NAMES]]
    assert np.array_equal(ours, tracking)


def test_millimetre_tables_are_converted_to_metres(tmp_path):
    camera = to_camera(synthetic_walk(duration=2.0))
    metres = read_kinect(write_wide(tmp_path / "m.csv", camera), walker_frame=False)[0]
    millimetres = read_kinect(write_wide(tmp_path / "mm.csv", camera * 1000.0), walker_frame=False)[0]
    assert np.allclose(millimetres.positions, metres.positions, atol=1e-9)
    assert any("read as mm" in w for w in millimetres.warnings)


def test_irregular_timestamps_are_resampled(tmp_path):
    camera = to_camera(synthetic_walk(duration=3.0))
    path = write_wide(tmp_path / "t.csv", camera)
    table = pd.read_csv(path)
    jitter = np.random.default_rng(0).uniform(-12, 12, len(table))
    jitter[0] = 0
    table["Time_ms"] = table["Time_ms"] + jitter
    table.to_csv(path, index=False)
    m = read_kinect(path, walker_frame=False)[0]
    assert any("resampled" in w for w in m.warnings)
    assert m.fps == pytest.approx(30.0, rel=0.02)


def test_sniffing(shared_data):
    for path in kinect_files(shared_data)[::7]:
        assert sniff_kinect(path.read_text(errors="replace")), path
    assert not sniff_kinect("HIERARCHY\nROOT Hips\n{\n")
    assert not sniff_kinect(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\n")


HEADER = "Time_ms,SpineBase_X,SpineBase_Y,SpineBase_Z,HipLeft_X,HipLeft_Y,HipLeft_Z"


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty"),
        ("Time_ms,Foo,Bar\n0,1,2\n", r"no joint columns.*:1:|:1: no joint columns"),
        (f"{HEADER}\n0,1,2,3,1,2,3\n33,1,2,abc,1,2,3\n", r":3: column 'SpineBase_Z': 'abc'"),
        (f"{HEADER}\n0,1,2,3,1,2,3\n33,1,2,3,1\n", r":3: row has 5 cells"),
        ("0,1,2,3,1,2,3\n33,1,2,3,1,2,3\n", r":1: no header row"),
        (f"{HEADER}\n", r"header but no frames"),
        (
            "Time_ms,SpineBase_X,SpineBase_Y,SpineBase_Z,KneeLeft_X,KneeLeft_Y\n0,1,2,3,1,2\n",
            r":1: header: joint 'KneeLeft' has no Z column",
        ),
        ("Head;1;2;3\nNeck;1;2\n", r":2: expected Joint;x;y;z"),
        ("Head;1;2\nNeck;1;2;3\n", r":1: expected Joint;x;y;z"),
        ("Head;1;2;3\nNeck;1;2;x\n", r":2: joint 'Neck': 'x'"),
        (
            "Head;1;2;3\nNeck;1;2;3\nHead;1;2;3\nSpine;1;2;3\nHead;1;2;3\nNeck;1;2;3\n",
            r":3: frame 2 lists the joints",
        ),
        ('{"frames": [{"joints": {"Head": [1, 2]}}]}', r"frames\[0\]\.joints\.Head"),
        ('{"frames": [', "invalid JSON"),
        (f"{HEADER}\n33,1,2,3,1,2,3\n0,1,2,3,1,2,3\n", r":3: time column 'Time_ms' goes backwards"),
        (
            "Time_ms,SpineBase_X,SpineBase_Y,SpineBase_Z,SpineBase_tracked,HipLeft_X,HipLeft_Y,HipLeft_Z,HipLeft_tracked\n"
            "0,1,2,3,2,1,2,3,2\n33,1,2,3,2,1,2,3,5\n66,1,2,3,7,1,2,3,2\n",
            r":3: column 'HipLeft_tracked': tracking state must be 0, 1 or 2, got 5",
        ),
    ],
)
def test_malformed_tables_name_file_and_line(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(MotionFormatError, match=match) as err:
        read_kinect(path)
    assert str(path) in str(err.value)


def test_binary_junk_is_a_format_error(tmp_path):
    path = tmp_path / "junk.csv"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(MotionFormatError, match="binary"):
        read_kinect(path)


FRAGMENTS = st.sampled_from(
    [
        "SpineBase",
        "HipLeft",
        "KneeLeft",
        "_X",
        "_Y",
        "_Z",
        " X",
        "_tracked",
        "timestamp",
        "Head",
        ";",
        ",",
        "\t",
        "\n",
        "\r\n",
        "0",
        "1",
        "2",
        "-0.5",
        "1e3",
        "nan",
        "inf",
        "abc",
        "{",
        "}",
        '"frames"',
        ":",
        "[",
        "]",
        " ",
        "Foot-Left",
        "2.5",
    ]
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(FRAGMENTS, max_size=60).map("".join))
def test_fuzz_readers_raise_only_format_errors(text):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            segments = parse_kinect(text, "fuzz.csv")
        except MotionFormatError as err:
            assert "fuzz.csv" in str(err)
            return
    assert all(isinstance(m, Motion) for m in segments)


@settings(max_examples=60, deadline=None)
@given(st.integers(3, 40), st.integers(0, 2**32 - 1))
def test_fuzz_numeric_tables_parse_or_fail_cleanly(frames, seed):
    rng = np.random.default_rng(seed)
    values = rng.normal(0, 1, (frames, 6))
    values[rng.random(values.shape) < 0.1] = 0.0
    text = (
        HEADER
        + "\n"
        + "\n".join(",".join([str(i * 33)] + [f"{v:.4f}" for v in row]) for i, row in enumerate(values))
    )
    try:
        segments = parse_kinect(text, "num.csv")
    except MotionFormatError:
        return
    for m in segments:
        finite = np.isfinite(m.positions).all(axis=2)
        if m.tracking is None:
            assert finite.all()
        else:  # every missing position is marked not tracked
            assert m.tracking.shape == (m.n_frames, 2) and ((m.tracking == NOT_TRACKED) | finite).all()


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.integers(2, 120), st.floats(0, 0.5), st.floats(0, 0.3), st.booleans())
@example(seed=1, frames=7, noise=0.0, holes=0.296875, with_states=False)  # the spine base never seen
def test_fuzz_damaged_recordings_run_the_whole_pipeline_cleanly(seed, frames, noise, holes, with_states):
    """Noise, zeroed joints, a body jump and uneven timestamps on a real-looking walk: the reader either
    gives segments without numpy warnings or a MotionFormatError."""
    rng = np.random.default_rng(seed)
    camera = to_camera(synthetic_walk(duration=4.0))[:frames] + rng.normal(0, noise, (frames, 19, 3))
    camera[rng.random(camera.shape[:2]) < holes] = 0.0
    camera[rng.integers(0, frames) :] += rng.normal(0, 1.5, 3)
    times = np.cumsum(rng.choice([33.0, 33.0, 66.0, 20.0, 500.0], frames))
    states = rng.integers(0, 3, camera.shape[:2])
    header = ["Time_ms"] + [f"{n}_{a}" for n in V2_NAMES for a in "XYZ"]
    header += [f"{n}_tracked" for n in V2_NAMES] if with_states else []
    rows = [
        [f"{times[f]:g}"]
        + [f"{v:.5f}" for v in camera[f].ravel()]
        + ([str(s) for s in states[f]] if with_states else [])
        for f in range(frames)
    ]
    text = "\n".join(",".join(r) for r in [header, *rows])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            segments = parse_kinect(text, "damaged.csv")
        except MotionFormatError:
            return
    assert segments and all(m.n_frames >= 1 and m.positions.shape[1:] == (19, 3) for m in segments)


def test_numpys_table_reader_gives_what_pandas_gives(shared_data, tmp_path, monkeypatch):
    """The fast path (numpy's loadtxt) against the pandas path it sits in front of, on every real file and on
    a table with empty cells (which loadtxt refuses, so pandas reads it); the plain-decimal path in front of
    both is off here (tested below)."""
    import motion.formats.kinect as kinect

    monkeypatch.setattr(kinect, "_plain_decimals", lambda *args: None)
    files = [p for p in kinect_files(shared_data) if p.suffix == ".csv"][:6]
    text = open(files[0]).read().splitlines()
    header, *rows = text
    rows[3] = ",".join("" if k == 2 else cell for k, cell in enumerate(rows[3].split(",")))  # one empty cell
    gappy = tmp_path / "gappy.csv"
    gappy.write_text("\n".join([header, *rows]) + "\n")
    loadtxt, read_by_numpy = kinect._loadtxt, []

    def counted(*args):
        table = loadtxt(*args)
        read_by_numpy.append(table is not None)
        return table

    monkeypatch.setattr(kinect, "_loadtxt", counted)
    fast = [kinect.read_kinect(p) for p in [*files, gappy]]
    assert read_by_numpy == [True] * len(files) + [False]
    monkeypatch.setattr(kinect, "_loadtxt", lambda *args: None)
    slow = [kinect.read_kinect(p) for p in [*files, gappy]]
    for segments_fast, segments_slow in zip(fast, slow, strict=True):
        assert len(segments_fast) == len(segments_slow)
        for a, b in zip(segments_fast, segments_slow, strict=True):
            assert np.array_equal(a.positions, b.positions, equal_nan=True)
            assert a.warnings == b.warnings and a.fps == b.fps
    assert kinect._loadtxt([header.replace(",", ";")], ",", [0]) is None  # not a number: left to pandas


def _bits(table: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(table, dtype=np.float64).view(np.int64)


def test_plain_decimal_reader_gives_loadtxts_doubles(shared_data):
    """The integer-then-divide reader returns the very doubles numpy's loadtxt (strtod) returns, signed
    zeros included, on every real CSV table it accepts."""
    import motion.formats.kinect as kinect

    accepted = 0
    for path in [p for p in kinect_files(shared_data) if p.suffix == ".csv"][:6]:
        header, *rows = [line for line in open(path).read().splitlines() if line.strip()]
        n = header.count(",") + 1
        plain = kinect._plain_decimals(rows, ",", n)
        if plain is not None:
            accepted += 1
            assert np.array_equal(_bits(plain), _bits(kinect._loadtxt(rows, ",", list(range(n)))))
    assert accepted


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.booleans(), st.integers(0, 10**15 - 1), st.integers(0, 15)), min_size=6, max_size=60
    ).filter(lambda cells: len(cells) % 3 == 0),
    st.sampled_from([",", ";", "\t"]),
)
def test_plain_decimal_reader_rounds_like_strtod(cells, delimiter):
    """Random plain decimals up to 15 digits, any point position and sign, read bit for bit as loadtxt."""
    import motion.formats.kinect as kinect

    text = []
    for negative, mantissa, decimals in cells:
        digits = str(mantissa).zfill(decimals + 1)[-15:]
        decimals = min(decimals, len(digits))
        whole, fraction = digits[: len(digits) - decimals], digits[len(digits) - decimals :]
        text.append(("-" if negative else "") + whole + ("." + fraction if decimals else ""))
    lines = [delimiter.join(text[i : i + 3]) for i in range(0, len(text), 3)]
    plain = kinect._plain_decimals(lines, delimiter, 3)
    assert plain is not None
    assert np.array_equal(_bits(plain), _bits(kinect._loadtxt(lines, delimiter, [0, 1, 2])))


@pytest.mark.parametrize(
    "row",
    ["1,", "1,-", "1,.", "1,2.3.4", "1,2-3", "1,--3", "1,1234567890123456", "1,nan", "1, 2", "1,+2", "1,1e3",
     "1,\u00e9"],
)
def test_plain_decimal_reader_leaves_other_cells_to_loadtxt(row):
    """Anything but optional minus, digits and one point (empty, NaN, exponent, space, 16 digits) is None."""
    import motion.formats.kinect as kinect

    assert kinect._plain_decimals(["5,6", row], ",", 2) is None


def test_plain_decimal_reader_leaves_ragged_rows_to_loadtxt():
    """Rows of the wrong length are refused even when the cell total matches (3 + 1 cells for 2 × 2)."""
    import motion.formats.kinect as kinect

    assert kinect._plain_decimals(["1,2,3", "4"], ",", 2) is None
    assert kinect._plain_decimals(["1,2", "3,4"], ",", 2) is not None


def test_header_errors_name_each_file_though_headers_are_cached(tmp_path):
    """The header classification is cached per header; its error still names the file and line read."""
    for name in ("a.csv", "b.csv"):
        path = tmp_path / name
        path.write_text("# comment\nSpineBase_X,SpineBase_Y,SpineBase_Z,SpineBase_X\n1,2,3,4\n")
        with pytest.raises(MotionFormatError, match=rf"{name}:2: header: joint 'SpineBase' has two X columns"):
            read_kinect(path)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(0, 9000),
    st.lists(st.sampled_from(["a", " ", "\n", "\r", "\r\n", "\x0b", "\u2028", "Head;1;2;3", "\t\n\n"]), max_size=400),
)
def test_first_line_is_splitlines_first_non_blank(blanks, pieces):
    """The prefix-splitting first line equals the whole text's ``splitlines()`` one, at any length."""
    from motion.formats.kinect import _first_line

    text = " " * blanks + "".join(pieces)
    assert _first_line(text) == next((line for line in text.splitlines() if line.strip()), "")
