"""Capture from an ordinary video: frame timing and rotation, the monocular rebuild's steps on synthetic
data, the walk file, and end to end on a video without a person, the shared real clips and a rendered walk.
"""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from motion.cycles import find_cycles
from motion.formats.video import (
    capture_document,
    iter_frames,
    phase_shifts,
    probe_video,
    read_ahead,
    track_pose,
    write_capture_json,
)
from motion.io import detect_format, load, load_segments
from motion.monocular import (
    _NAMES,
    _fore_aft_separation,
    _skeleton,
    find_turns,
    image_across,
    label_legs,
    leg_crossing_swaps,
    leg_label_flips,
    leg_phase_swaps,
    oblique_angle,
    remove_spikes,
    sagittal_depth,
    stance_travel,
    stride_frequency,
    unmerge_legs,
)
from motion.motion import Motion
from motion.names import MEDIAPIPE_POSE_LANDMARKS
from motion.walker import generate_walker

FFMPEG = shutil.which("ffmpeg")
needs_ffmpeg = pytest.mark.skipif(FFMPEG is None or shutil.which("ffprobe") is None,
                                  reason="Debian's ffmpeg/ffprobe not installed")


def _walker_positions(seed: int = 3, seconds: float = 5.0, fps: float = 30.0) -> np.ndarray:
    """A procedural walker's joints in the video skeleton's order (wrist = the walker's hand)."""
    walker = generate_walker(seed, duration_s=seconds, fps=fps)
    canonical = walker.skeleton.canonical
    columns = [canonical.get(n, canonical.get(n.replace("wrist", "hand"))) for n in _NAMES]
    return walker.world_positions()[:, columns]


def _make_video(path, seconds: float = 1.0, lavfi: str = "testsrc2=size=160x96:rate=30") -> None:
    """A synthetic test video from one of ffmpeg's lavfi sources."""
    subprocess.run([FFMPEG, "-v", "error", "-y", "-f", "lavfi", "-i", lavfi, "-t", str(seconds), "-pix_fmt",
                    "yuv420p", str(path)], check=True)


# ----------------------------------------------------------------------------- the rebuild's steps
def test_stance_foot_rebuilds_the_travel_of_a_hip_centred_walker():
    positions = _walker_positions()
    travelled = np.linalg.norm((positions[-1, 0] - positions[0, 0])[[0, 2]])
    hip_centred = positions - positions[:, :1]
    motion = Motion(_skeleton(hip_centred), 30.0, positions=hip_centred)
    travel = stance_travel(motion, np.array([0.0, 1.0, 0.0]))
    assert np.linalg.norm(travel[-1, [0, 2]]) == pytest.approx(travelled, rel=0.05)
    assert travel[-1, 2] > 0  # forwards, the way the walker faces


def test_feet_that_lag_and_catch_up_leave_the_travel_and_steady_its_speed(monkeypatch):
    """The model's feet glide forwards in double support and catch up after (no net travel): the ground
    speed's averaging keeps the distance walked and brings the pelvis speed nearer the walk's."""
    import motion.monocular as monocular

    positions = _walker_positions()
    step = np.gradient(positions[:, 0, 2])                  # the pelvis's travel per frame (walk along +z)
    hip_centred = positions - positions[:, :1]
    feet = [_NAMES.index(f"{s}_{p}") for s in ("left", "right") for p in ("ankle", "toe")]
    for start in range(8, len(positions) - 12, 16):         # every double support, about
        lag = np.cumsum(step[start:start + 6])
        glide = 0.6 * np.concatenate([lag, np.linspace(lag[-1], 0.0, 4)])
        hip_centred[start:start + 10, feet, 2] += glide[:, None]
    true_speed = np.linalg.norm(np.gradient(positions[:, 0, [0, 2]], axis=0), axis=1) * 30.0
    travelled = np.linalg.norm((positions[-1, 0] - positions[0, 0])[[0, 2]])

    def rebuilt() -> tuple[float, float]:
        travel = stance_travel(Motion(_skeleton(hip_centred), 30.0, positions=hip_centred), np.array([0.0, 1.0, 0.0]))
        speed = np.linalg.norm(np.gradient(travel[:, [0, 2]], axis=0), axis=1) * 30.0
        return float(np.linalg.norm(travel[-1, [0, 2]])), float(np.sqrt(np.mean((speed - true_speed)[15:-15] ** 2)))

    distance, speed_error = rebuilt()
    assert distance == pytest.approx(travelled, rel=0.05)
    assert speed_error < 0.25                               # 0.23 m/s RMS
    monkeypatch.setattr(monocular, "GROUND_SMOOTH_S", 0.0)  # no averaging beyond one frame
    assert rebuilt()[1] > 0.3                               # 0.37 m/s RMS


_LEG = ("hip", "knee", "ankle", "heel", "foot_index")


def _legs(swing: np.ndarray) -> np.ndarray:
    """Landmarks (F, 33, 3) of two legs swinging fore and aft in antiphase (``swing``: the left one's x),
    the right one farther from the camera."""
    world = np.zeros((len(swing), len(MEDIAPIPE_POSE_LANDMARKS), 3))
    for part in _LEG:
        world[:, MEDIAPIPE_POSE_LANDMARKS.index(f"left_{part}"), 0] = swing
        world[:, MEDIAPIPE_POSE_LANDMARKS.index(f"right_{part}"), 0] = -swing
        world[:, MEDIAPIPE_POSE_LANDMARKS.index(f"right_{part}"), 2] = 0.2   # the far leg, by depth
    return world


def _exchanged(world: np.ndarray, wrong: np.ndarray) -> np.ndarray:
    """``world`` with the legs' image-plane x, y exchanged on the ``wrong`` frames (depth kept)."""
    left = [MEDIAPIPE_POSE_LANDMARKS.index(f"left_{p}") for p in _LEG]
    right = [MEDIAPIPE_POSE_LANDMARKS.index(f"right_{p}") for p in _LEG]
    out = world.copy()
    out[np.ix_(wrong, left, [0, 1])] = world[np.ix_(wrong, right, [0, 1])]
    out[np.ix_(wrong, right, [0, 1])] = world[np.ix_(wrong, left, [0, 1])]
    return out


def test_swapped_legs_are_found_from_the_legs_paths():
    t = np.arange(120) / 30.0
    world = _legs(0.3 * np.sin(2 * np.pi * t))  # the legs pass each other twice a second
    wrong = np.zeros(len(t), bool)
    wrong[30:45] = True  # from the crossing at 1 s the model keeps each label on the same side for 0.5 s
    flips = leg_label_flips(_exchanged(world, wrong), MEDIAPIPE_POSE_LANDMARKS)
    assert (flips == wrong).mean() > 0.97
    assert not leg_label_flips(world, MEDIAPIPE_POSE_LANDMARKS).any()


def test_legs_bounced_at_their_crossings_are_found_from_the_strides_rhythm():
    fps = 30.0
    t = np.arange(int(8 * fps)) / fps
    cadence = 0.9 + 0.05 * np.sin(2 * np.pi * t / 8)   # strides per second, drifting slowly
    world = _legs(0.3 * np.sin(2 * np.pi * np.cumsum(cadence) / fps))
    world += np.random.default_rng(1).normal(0.0, 0.02, world.shape)   # the model's jitter
    crossings = np.flatnonzero(np.diff(np.sign(world[:, MEDIAPIPE_POSE_LANDMARKS.index("left_ankle"), 0])))
    wrong = np.zeros(len(t), bool)
    wrong[crossings[2]:crossings[3]] = True                          # bounced for a whole half stride
    wrong[crossings[6]:crossings[6] + 8] = True                      # bounced, then jumps back mid-stride
    wrong[crossings[9]:crossings[9] + 4] = True
    assert stride_frequency(_fore_aft_separation(world, MEDIAPIPE_POSE_LANDMARKS), fps) == pytest.approx(0.9, abs=0.05)
    flips = leg_phase_swaps(_exchanged(world, wrong), MEDIAPIPE_POSE_LANDMARKS, fps)
    apart = np.abs(world[:, MEDIAPIPE_POSE_LANDMARKS.index("left_ankle"), 0]) > 0.1  # near a crossing it hardly matters
    assert (flips == wrong)[apart].mean() > 0.97 and (flips == wrong).mean() > 0.93
    assert leg_phase_swaps(world, MEDIAPIPE_POSE_LANDMARKS, fps).mean() < 0.03


def test_legs_bounced_at_every_crossing_are_found_from_the_crossings():
    """The rendered walk of test_rendered_walk_is_captured_like_the_walk_that_drew_it, in small: the model
    keeps the leading leg "left" through every crossing, the separation dipping smoothly to near zero and
    back without changing sign, so the legs' paths show no jump and the stride's rhythm has no phase to
    follow (those two passes alone: 83 % of the frames right; the render found 2 of 9 cycles)."""
    fps = 30.0
    t = np.arange(int(6 * fps)) / fps
    true = 0.3 * np.sin(2 * np.pi * 0.93 * t)
    jitter = np.random.default_rng(2).normal(0.0, 0.01, (len(t), len(MEDIAPIPE_POSE_LANDMARKS), 3))
    bounced = _legs(np.sqrt(true ** 2 + 0.03 ** 2)) + jitter   # the left label always on the leading leg
    left = MEDIAPIPE_POSE_LANDMARKS.index("left_ankle")
    apart = np.abs(true) > 0.1

    def right_share(world: np.ndarray) -> float:   # which leg is which the image alone cannot tell
        sign = np.sign(world[apart, left, 0])
        return max((sign == np.sign(true[apart])).mean(), (sign == -np.sign(true[apart])).mean())

    assert right_share(bounced) < 0.6
    assert right_share(label_legs(bounced, MEDIAPIPE_POSE_LANDMARKS, fps)) > 0.97
    walk = _legs(true) + jitter                                 # legs that cross are left as they are
    assert leg_crossing_swaps(walk, MEDIAPIPE_POSE_LANDMARKS, fps)[apart].mean() < 0.03
    assert right_share(label_legs(walk, MEDIAPIPE_POSE_LANDMARKS, fps)) > 0.97
    # feet that never meet in the image (a front view: side by side, swaying): nothing is exchanged
    apart_feet = _legs(0.12 + 0.04 * np.sin(2 * np.pi * 0.93 * t)) + jitter
    assert not leg_crossing_swaps(apart_feet, MEDIAPIPE_POSE_LANDMARKS, fps).any()


def _side_view_legs() -> np.ndarray:
    """Landmarks (F, 33, 3) of a procedural walker's legs as a side view shows them: x along the walk, y
    down, from the pelvis (the heel at the ankle, the foot index at the toe)."""
    positions = _walker_positions()
    relative = positions - positions[:, _NAMES.index("pelvis")][:, None]
    world = np.zeros((len(positions), len(MEDIAPIPE_POSE_LANDMARKS), 3))
    for side in ("left", "right"):
        for landmark, joint in (("hip", "hip"), ("knee", "knee"), ("ankle", "ankle"), ("heel", "ankle"),
                                ("foot_index", "toe")):
            world[:, MEDIAPIPE_POSE_LANDMARKS.index(f"{side}_{landmark}")] = (
                relative[:, _NAMES.index(f"{side}_{joint}")][:, [2, 1, 0]] * [1, -1, 1])
    return world


def _knee_angles(world: np.ndarray) -> np.ndarray:
    """(2 F,) both knees' flexion in the image plane, degrees."""
    angles = []
    for side in ("left", "right"):
        hip, knee, ankle = (world[:, MEDIAPIPE_POSE_LANDMARKS.index(f"{side}_{p}"), :2]
                            for p in ("hip", "knee", "ankle"))
        thigh, shank = knee - hip, ankle - knee
        cross = thigh[:, 0] * shank[:, 1] - thigh[:, 1] * shank[:, 0]
        angles.append(np.degrees(np.arctan2(np.abs(cross), np.einsum("fk,fk->f", thigh, shank))))
    return np.concatenate(angles)


def test_legs_drawn_as_one_where_they_pass_are_drawn_apart_again():
    """Where the legs pass each other in a side view the pose model often puts both knees (or both feet)
    on their mean for a few frames: the swinging knee looks straighter, the standing one bent. The pair's
    separation is interpolated across, its mean kept; legs that really pass are left nearly as they are."""
    names = MEDIAPIPE_POSE_LANDMARKS
    world = _side_view_legs()
    merged = world.copy()
    for part, carried, half in (("knee", ("knee",), 3), ("ankle", ("ankle", "heel", "foot_index"), 2)):
        left, right = names.index(f"left_{part}"), names.index(f"right_{part}")
        for crossing in np.flatnonzero(np.diff(np.sign(world[:, left, 0] - world[:, right, 0]))):
            rows = slice(max(crossing - half, 0), crossing + half + 1)   # 7 frames at the knees, 5 at the feet
            middle = 0.5 * (world[rows, left, :2] + world[rows, right, :2])
            for p in carried:
                for side, joint in (("left", left), ("right", right)):
                    merged[rows, names.index(f"{side}_{p}"), :2] += middle - world[rows, joint, :2]
    true = _knee_angles(world)

    def knee_error(legs: np.ndarray) -> float:
        return float(np.sqrt(np.mean((_knee_angles(legs) - true) ** 2)))

    assert knee_error(merged) > 8.0                        # 10.7° RMS
    assert knee_error(unmerge_legs(merged, names)) < 4.0   # 2.8°
    assert knee_error(unmerge_legs(world, names)) < 1.0    # 0.5°: real crossings barely change


def test_an_oblique_walks_angle_comes_from_the_shoulders_and_gives_the_legs_depth():
    fps, angle = 30.0, np.radians(45.0)
    t = np.arange(int(3 * fps)) / fps
    world = _legs(np.zeros_like(t))
    names = MEDIAPIPE_POSE_LANDMARKS
    fore = 0.3 * np.sin(2 * np.pi * t)   # the left ankle's lead along the walk, metres
    model = world.copy()
    for side, sign in (("left", 1.0), ("right", -1.0)):
        shoulder = names.index(f"{side}_shoulder")
        world[:, shoulder, 0] = sign * 0.2 * np.sin(angle)   # a 0.4 m shoulder line, square to the walk
        model[:, shoulder] = [sign * 0.2, 0.0, 0.0]          # the model's 3-D width, whatever its depth
        world[:, names.index(f"{side}_knee"), 1] = 0.45
        ankle = names.index(f"{side}_ankle")
        world[:, ankle, :] = [0.0, 0.9, 0.0]
        world[:, ankle, 0] = sign * fore * np.cos(angle)     # what the image shows of the lead
    found = oblique_angle(world, model, names, fps)
    assert np.degrees(found) == pytest.approx(45.0, abs=1.0)
    rebuilt = sagittal_depth(world, names, found, np.ones_like(t))
    lead = rebuilt[:, names.index("left_ankle")] - rebuilt[:, names.index("left_knee")]
    assert np.allclose(np.hypot(lead[:, 0], lead[:, 2]), np.abs(fore), atol=0.01)   # the lead, full length
    side_on = world.copy()
    side_on[:, [names.index("left_shoulder"), names.index("right_shoulder")], 0] = 0.0
    assert np.degrees(oblique_angle(side_on, model, names, fps)).max() < 1.0


def test_a_still_cameras_image_gives_the_pelvis_travel_across_the_view():
    """The mid-hip's metric position across the scene comes from its image offset from the frame's centre at
    each frame's scale, so a walker who also comes nearer (growing in the image) is not sped up."""
    from types import SimpleNamespace

    fps, names = 30.0, MEDIAPIPE_POSE_LANDMARKS
    t = np.arange(int(4 * fps)) / fps
    across = 1.3 * t - 2.6                           # metres, the walk across the view at 1.3 m/s
    per_pixel = 0.008 - 0.0008 * t                   # metres per pixel: the walker comes nearer
    pose = _walker_positions()[0]                    # any fixed body, metres, y up
    world = np.zeros((len(t), len(names), 3))
    for landmark, name in enumerate(names):
        canonical = {"left_foot_index": "left_toe", "right_foot_index": "right_toe"}.get(name, name)
        if canonical in _NAMES:
            world[:, landmark] = pose[_NAMES.index(canonical)] * [1, -1, 1]   # the model's y points down
    world -= world[:, [names.index("left_hip"), names.index("right_hip")]].mean(axis=1, keepdims=True)
    image = np.ones((len(t), len(names), 3))
    image[..., 0] = 640 + (across[:, None] + world[..., 0]) / per_pixel[:, None]
    image[..., 1] = 360 + world[..., 1] / per_pixel[:, None]
    track = SimpleNamespace(world=world, image=image, times=t, size=(1280, 720), landmarks=names)
    found = image_across(track, (0, len(t)))
    middle = slice(int(fps), -int(fps))              # the scale's smoothing holds its ends
    assert np.abs(found[middle] - across[middle]).max() < 0.02
    naive = (image[:, names.index("left_hip"), 0] - 640) * per_pixel.mean()
    assert np.abs(naive[middle] - across[middle]).max() > 0.2   # one scale for the clip would not do


def test_one_frame_spikes_are_removed_and_a_smooth_path_kept():
    t = np.arange(90) / 30.0
    path = np.stack([0.3 * np.sin(2 * np.pi * t), 0.1 * np.cos(2 * np.pi * t)], axis=1)
    spiked = path.copy()
    spiked[[20, 51], 0] += 0.4
    cleaned = remove_spikes(spiked, 30.0)
    assert np.abs(cleaned[[20, 51]] - path[[20, 51]]).max() < 0.05   # the running median stands in
    untouched = np.ones(len(t), bool)
    untouched[[20, 51]] = False
    assert np.array_equal(cleaned[untouched], path[untouched])
    assert np.array_equal(remove_spikes(path, 30.0), path)


def test_a_half_turn_is_found_once_with_its_time():
    fps = 30.0
    t = np.arange(int(6 * fps)) / fps
    heading = np.pi * np.clip((t - 2.0) / 1.0, 0, 1)  # walk, turn round within 1 s, walk back
    turns = find_turns(heading, fps)
    assert len(turns) == 1
    assert abs(turns[0]["degrees"]) == pytest.approx(180, abs=10)
    assert 1.8 <= turns[0]["start_s"] <= 2.5 and 2.5 <= turns[0]["end_s"] <= 3.2
    assert find_turns(np.zeros_like(t), fps) == []


def test_phase_correlation_measures_a_camera_pan():
    rng = np.random.default_rng(0)
    scene = rng.random((72, 400)).astype(np.float32)
    thumbs = np.stack([scene[:, 10 + 3 * k: 138 + 3 * k] for k in range(6)])  # the view moves right 3 px a frame
    shifts = phase_shifts(thumbs)
    assert np.allclose(shifts[1:], [[-3, 0]] * 5)
    assert np.allclose(phase_shifts(np.repeat(thumbs[:1], 4, axis=0)), 0)


# ----------------------------------------------------------------------------- reading videos
@needs_ffmpeg
def test_rotation_metadata_turns_the_frames_upright(tmp_path):
    plain, rotated = tmp_path / "plain.mp4", tmp_path / "rotated.mov"
    _make_video(plain)
    subprocess.run([FFMPEG, "-v", "error", "-y", "-i", str(plain), "-c", "copy", "-metadata:s:v:0", "rotate=90",
                    str(rotated)], check=True)
    info = probe_video(rotated)
    assert (info.width, info.height, info.rotation) == (96, 160, 270) or (info.width, info.height) == (96, 160)
    frames = list(iter_frames(info))
    assert frames[0].shape == (160, 96, 3) and len(frames) == 30


@needs_ffmpeg
def test_variable_frame_rate_keeps_each_frame_at_its_own_time(tmp_path):
    video = tmp_path / "vfr.mp4"
    # half a second at 30 frames/s, then 0.6 s at 15 frames/s, in one stream (as phones record in low light)
    subprocess.run([FFMPEG, "-v", "error", "-y", "-f", "lavfi", "-i", "testsrc2=size=160x96:rate=30:duration=0.5",
                    "-f", "lavfi", "-i", "testsrc2=size=160x96:rate=15:duration=0.6", "-filter_complex",
                    "[0][1]concat=n=2:v=1,settb=1/90000", "-fps_mode", "vfr", "-video_track_timescale", "90000",
                    "-pix_fmt", "yuv420p", str(video)], check=True)
    info = probe_video(video)
    steps = np.diff(info.times)
    assert len(info.times) == 24 == sum(1 for _ in iter_frames(info))
    assert np.allclose(steps[:15], 1 / 30, atol=1e-3) and np.allclose(steps[15:], 1 / 15, atol=1e-3)


@needs_ffmpeg
def test_a_60_fps_video_posed_at_30_hz_keeps_each_frame_at_its_own_time(tmp_path):
    video = tmp_path / "count.mkv"
    # frame n has grey level 4 n, so a kept frame tells which one it is
    _make_video(video, lavfi="nullsrc=s=64x48:r=60:d=1,format=gray,geq=lum='4*N'")
    info = probe_video(video)
    assert info.frame_step(25.0) == 2 and info.frame_step(None) == 1 and len(info.times) == 60
    every = np.array([f.mean() for f in iter_frames(info)])
    halved = np.array([f.mean() for f in read_ahead(iter_frames(info, 2))])
    assert np.allclose(halved, every[::2], atol=0.5) and not np.allclose(halved, every[1::2], atol=0.5)
    pytest.importorskip("mediapipe")
    track = track_pose(video, pose_rate_hz=25.0)
    assert track.frame_step == 2 and track.n_frames == 30
    assert np.allclose(track.times, info.times[::2]) and np.allclose(np.diff(track.times), 1 / 30, atol=1e-3)
    assert np.allclose(track.brightness, every[::2], atol=1.0)   # the frame posed at each time is that time's


@needs_ffmpeg
def test_a_30_fps_video_keeps_every_frame_at_25_hz(tmp_path):
    video = tmp_path / "plain.mp4"
    _make_video(video)
    assert probe_video(video).frame_step(25.0) == 1


def test_a_video_extension_is_a_video_and_a_broken_one_a_clear_error(tmp_path):
    broken = tmp_path / "walk.mp4"
    broken.write_bytes(b"not a video at all")
    assert detect_format(broken) == "video"
    from motion.errors import MotionFormatError

    with pytest.raises(MotionFormatError, match="walk.mp4"):
        probe_video(broken)


# ----------------------------------------------------------------------------- the walk file
def test_written_capture_loads_back_with_its_cycles(tmp_path):
    positions = _walker_positions(seed=5, seconds=6.0)
    state = np.full(positions.shape[:2], 2, np.int8)
    motion = Motion(_skeleton(positions), 30.0, positions=positions, tracking=state, source="walk.mp4",
                    format="video", meta={"start_s": 1.5, "capture": {"height_m": 1.7}})
    path = tmp_path / "walk.json"
    write_capture_json([motion], path)
    document = json.loads(path.read_text())
    assert document["space"] == "world" and document["frames"][0]["t"] == 1.5
    assert capture_document([motion])["capture"] == [{"height_m": 1.7}]
    loaded = load(path)
    assert loaded.n_frames == motion.n_frames
    pelvis = loaded.skeleton.canonical["pelvis"]
    assert np.allclose(loaded.positions[:, pelvis], positions[:, 0], atol=1e-4)
    assert len(find_cycles(loaded).cycles) == len(find_cycles(motion).cycles) >= 4


# ----------------------------------------------------------------------------- end to end (pose model)
@needs_ffmpeg
def test_a_video_without_a_person_is_refused_in_one_line(tmp_path):
    pytest.importorskip("mediapipe")
    from study.cli import main

    video = tmp_path / "empty.mp4"
    _make_video(video, seconds=1.0, lavfi="color=c=0x708090:size=320x240:rate=30")
    output = tmp_path / "walk.json"
    with pytest.raises(SystemExit) as exit_info:
        main(["capture", str(video), "-o", str(output), "--quiet"])
    assert exit_info.value.code == 2
    assert not output.exists()
    with pytest.raises(Exception, match="no person found"):
        load_segments(video)


def test_real_side_view_gives_a_walk_every_command_reads(tmp_path, shared_data, capsys):
    pytest.importorskip("mediapipe")
    from study.cli import main

    output = tmp_path / "walk.json"
    main(["capture", str(shared_data / "video" / "sarweshshah_side.mp4"), "-o", str(output), "--quiet",
          "--height", "1.75"])
    report = capsys.readouterr().out
    assert "view side" in report and "gait cycles: " in report
    walk = load(output)
    cycles = find_cycles(walk).cycles
    assert cycles and all(0.7 <= c.duration_s <= 1.5 for c in cycles)
    speed = np.linalg.norm(np.diff(walk.pelvis_trajectory()[[0, -1]][:, [0, 2]], axis=0)) / walk.duration
    assert 0.6 <= speed <= 2.0   # a walk, in metres per second


def test_without_a_height_the_capture_says_its_scale_is_not_measured(shared_data):
    pytest.importorskip("mediapipe")
    from motion.monocular import track_to_motions

    track = track_pose(shared_data / "video" / "sarweshshah_side.mp4")
    guessed, given = track_to_motions(track)[0], track_to_motions(track, height=1.90)[0]
    assert any("height not given" in w and "--height" in w for w in guessed.warnings)
    assert not any("height not given" in w for w in given.warnings)
    assert not guessed.meta["capture"]["height_given"] and given.meta["capture"]["height_m"] == 1.90

    def leg(motion: Motion) -> float:
        p, at = motion.positions, motion.skeleton.names.index
        return float(np.nanmedian(np.linalg.norm(p[:, at("left_hip")] - p[:, at("left_knee")], axis=1)
                                  + np.linalg.norm(p[:, at("left_knee")] - p[:, at("left_ankle")], axis=1)))

    # the given height scales the whole body (and with it strides and speed), the model's stature to 1.90 m
    assert leg(given) / leg(guessed) == pytest.approx(1.90 / guessed.meta["capture"]["model_stature_m"], rel=0.01)


@pytest.mark.slow
def test_real_walk_with_a_turn_keeps_both_passes(shared_data, tmp_path):
    pytest.importorskip("mediapipe")
    from analysis.descriptor import describe
    from renderer.capture import capture_video

    result = capture_video(shared_data / "video" / "sports2d_side.mp4", tmp_path / "walk.json")
    descriptor = describe(load(tmp_path / "walk.json"))   # the walk file feeds the gait descriptor
    assert descriptor.shape == (24,) and np.isfinite(descriptor).all()
    turns = [t for m in result.motions for t in m.meta["capture"]["turns"]]
    assert len(turns) == 1 and abs(turns[0]["degrees"]) > 120
    starts = [m.meta["start_s"] + c.start_s for m in result.motions for c in find_cycles(m).cycles]
    assert any(s < turns[0]["start_s"] for s in starts) and any(s > turns[0]["end_s"] - 0.5 for s in starts)
    assert all(0.7 <= d <= 1.5 for d in result.cycle_durations)


@pytest.mark.slow
@pytest.mark.render
def test_rendered_walk_is_captured_like_the_walk_that_drew_it(tmp_path):
    """A short case of bench/capture.py: a procedural walk rendered on an avatar (panning side view), captured
    with the avatar's height given, compared with the walk as the avatar walked it."""
    pytest.importorskip("mediapipe")
    import os

    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from motion.io import save_bvh
    from renderer.avatar_from_video import delta_e
    from renderer.capture import capture_video
    from renderer.capture_validation import Case, compare, render_case

    source = tmp_path / "walk.bvh"
    save_bvh(generate_walker(2, duration_s=6.0), source)
    colours = {"skin": "#e0ac69", "hair": "#3b2a20", "top": "#c0392b", "bottom": "#1f3a93", "shoes": "#f0f0f0"}
    rendered = render_case(Case("walk", str(source), {"height": 1.68, **colours}, "side", "pan"), tmp_path,
                           width=640, height=360)
    result = capture_video(rendered.video, height=rendered.height_m, avatar=tmp_path / "avatar.json", preview=None)
    found = compare(result.motions, rendered.truth)
    assert found.n_cycles >= found.n_cycles_truth // 2   # 7 of 9 here; recall over the set: bench/capture.py
    assert found.cycle_error <= 0.05
    # 2.5 % here (the first rebuild: 40 %, its forwards sign flipping for a few frames with the panning
    # camera); the 10 % goal is checked over the full set by bench/capture.py, this bound catches a relapse
    assert found.stride_error <= 0.15
    # knee 11.9°, hip 6.5° here (10.0° and 5.6° before unmerge_legs, which lowers the side views' knee error
    # over bench/capture.py's set and a held-out set, but not on this small render, whose labels are often
    # wrong); the 8° goal is checked over those sets, this bound catches a relapse (a label or depth failure
    # costs 20° and more), with room for another CPU's pose-model arithmetic
    assert found.knee_rms_deg <= 13 and found.hip_rms_deg <= 12
    for name, true in colours.items():
        assert delta_e(getattr(result.avatar.attributes, name), true) <= 12, name
