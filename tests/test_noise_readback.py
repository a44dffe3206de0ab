"""Noise-model captures of real CMU walks, written as Kinect CSV (the path a user takes) and read back, keep
their gait cycles: the reader does not cut legs that the sensor saw (jitter follows the skeleton as a real
sensor's does) and honours the table's declared coordinate space."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motion.cycles import recording_cycles
from motion.filters import gap_frames
from motion.formats.kinect import read_kinect
from motion.io import load, load_segments
from motion.noise import camera_preset, kinect_capture, write_capture

CMU = ("mocap/cmu_mb_bvh_01-09/*.bvh", "mocap/cmu_bvh_misc/*.bvh")


def _walks(root: Path) -> list[Path]:
    return sorted(p for pattern in CMU for p in root.glob(pattern))


@pytest.mark.parametrize("camera", [None, "side"])
def test_written_and_read_back_captures_keep_left_foot_cycles(shared_data, tmp_path, camera):
    walks = _walks(shared_data)
    assert len(walks) >= 10
    kept = []
    for path in walks:
        capture = kinect_capture(load(path), seed=0, camera=camera)
        out = tmp_path / f"{path.stem}.csv"
        write_capture(capture, out)
        recording = recording_cycles(load_segments(out))
        kept.append(recording.count("left") >= 1)
        assert "legs_out_of_view" not in {f for s in recording.segments for f in s.motion.meta["flags"]} or \
            camera is not None, f"{path.name}: walker-frame legs judged out of view"
    assert sum(kept) >= len(walks) - 1, f"{len(walks) - sum(kept)} of {len(walks)} captures lost every cycle"


def test_a_walker_frame_table_declares_its_space_and_is_not_cut_by_the_field_of_view(shared_data, tmp_path):
    capture = kinect_capture(load(shared_data / "mocap/cmu_mb_bvh_01-09/05_01.bvh"), seed=0)
    out = tmp_path / "walk.csv"
    write_capture(capture, out)
    assert out.read_text().splitlines()[0] == "# gaitweb Kinect table: space=world sensor=kinect-v2"
    raw = read_kinect(out, clean=False, walker_frame=False)[0]
    assert raw.meta["space"] == "world" and raw.meta["sensor"] == "kinect-v2"
    cleaned = load_segments(out)
    assert len(cleaned) == 1 and cleaned[0].n_frames >= capture.n_frames - 2


def test_capture_bone_lengths_vary_like_a_real_sensors(shared_data):
    """Median absolute deviation of the ankle → foot length: 0.8–2.3 cm in the UCalgary Kinect v2 files; the
    noise model stays within 3 cm (independent per-joint jitter gave 4–7 cm, and the reader cut those legs)."""
    capture = kinect_capture(load(shared_data / "mocap/cmu_mb_bvh_01-09/05_01.bvh"), seed=0, camera="side")
    sk = capture.skeleton
    for side in ("left", "right"):
        foot = sk.canonical[f"{side}_toe"]
        length = np.linalg.norm(capture.positions[:, foot] - capture.positions[:, sk.parents[foot]], axis=1)
        assert 1.4826 * np.median(np.abs(length - np.median(length))) < 0.03


def test_walks_there_and_back_seen_from_the_side_read_back_with_cycles(shared_data, tmp_path):
    """Andersson's Kinect v1 people walk a semicircle there and back, so a walk starts and ends at one place:
    the side camera is placed by the path's principal direction, beside the middle of the passes, not by the
    (meaningless) start → end line that left the legs out of view for most of the walk (8 of 16 captures
    then read back without a single cycle). The cycles read back are the walk's: their median duration is
    within 25 % of the recorded walk's (all but Person005/2, whose capture gives three 0.6–0.8 s strides
    where the recording's are 1.2 s)."""
    walks = sorted((shared_data / "kinect/andersson_kinectgait").glob("Person00*/*.txt"))
    assert len(walks) == 16
    off = []
    for path in walks:
        capture = kinect_capture(load(path), seed=0, camera="side")
        out = tmp_path / f"{path.parent.name}_{path.stem}.csv"
        write_capture(capture, out)
        recording = recording_cycles(load_segments(out))
        assert recording.count("left") >= 1 and recording.count("right") >= 1, \
            f"{path.parent.name}/{path.name}: {recording.count()} cycles read back ({'; '.join(recording.notes)})"
        recorded = recording_cycles(load_segments(path))
        ratio = np.median([c.duration_s for s in recording.segments for c in s.cycles()]) / \
            np.median([c.duration_s for s in recorded.segments for c in s.cycles()])
        if abs(ratio - 1) > 0.25:
            off.append(f"{path.parent.name}/{path.name} ({ratio:.2f} of the recorded cycle)")
    assert len(off) <= 1, off


def test_the_side_camera_stands_beside_the_middle_of_a_walk_there_and_back():
    """A walk 6 m along +X and back: the sensor stands 4 m off the X axis at x = 3, looking across it."""
    there = np.linspace(0.0, 6.0, 60)
    path = np.column_stack([np.concatenate([there, there[::-1]]), np.full(120, 0.9), np.zeros(120)])
    camera = camera_preset("side", path)
    assert camera.position[0] == pytest.approx(3.0) and abs(camera.position[2]) == pytest.approx(4.0)
    assert camera.target[0] == pytest.approx(3.0) and camera.target[2] == pytest.approx(0.0)


def test_a_guessed_limb_moves_as_one_piece(shared_data):
    """An inferred ankle carries its foot with it (a sensor guessing an occluded ankle guesses the foot too) and
    the guessed piece is shifted as a whole, so the ankle → foot bone keeps its length: biased alone, the
    ankle stretched that 9–14 cm bone by up to 14 cm and the reader cut the leg (UCalgary sub6 below)."""
    walk = load(shared_data / "mocap/cmu_mb_bvh_01-09/05_01.bvh")
    capture = kinect_capture(walk, seed=3, jitter_m=0.0, dropout_rate=0.0, inferred_rate=2.0)
    clean = kinect_capture(walk, seed=3, jitter_m=0.0, dropout_rate=0.0, inferred_rate=0.0)
    names = capture.skeleton.names
    for side in ("Left", "Right"):
        ankle, foot = names.index(f"Ankle{side}"), names.index(f"Foot{side}")
        guessed = capture.tracking[:, ankle] == 1
        assert guessed.sum() > 10 and (capture.tracking[guessed, foot] == 1).all()
        bone = np.linalg.norm(capture.positions[:, foot] - capture.positions[:, ankle], axis=1)
        true = np.linalg.norm(clean.positions[:, foot] - clean.positions[:, ankle], axis=1)
        assert np.abs(bone - true)[guessed].max() < 1e-9
        assert np.abs(capture.positions[guessed, ankle] - clean.positions[guessed, ankle]).max() > 0.01


@pytest.mark.parametrize("walk, seed", [
    ("kinect/ucalgary_btlabs/sub6/Run1/subject6_Seq_1_Gen_M_GeometricPositions_N.csv", 17000),
    ("kinect/ucalgary_btlabs/sub5/Run2/subject5_Seq_2_Gen_F_GeometricPositions_N.csv", 16001),
    ("kinect/gaitkinect_ranbernstein/miky/micha_walk_45.skl", 28002),
])
def test_short_kinect_walks_seen_from_the_side_read_back_in_one_piece(shared_data, tmp_path, walk, seed):
    """Short real walks (1.4–3.7 s) captured with the seeds of ``gaitweb evaluate synthesis``: sub6's capture
    was cut in two (0.6 s and 1.7 s, no full stride) at an inferred ankle stretching the foot bone; sub5's and
    micha's at 6-frame foot dropouts, which are 0.2 s (``max_gap_s``, interpolated) at 30 Hz but 0.2001 s at the
    rate measured from the table's timestamps."""
    out = tmp_path / "walk.csv"
    write_capture(kinect_capture(load(shared_data / walk), seed=seed, camera="side"), out)
    recording = recording_cycles(load_segments(out))
    assert len(recording.segments) == 1 and recording.count() >= 1, recording.notes


def test_a_gap_limit_counts_whole_frames_at_a_measured_rate():
    assert gap_frames(0.2, 30.0) == gap_frames(0.2, 29.997) == gap_frames(0.2, 30.004) == 6
    assert gap_frames(0.2, 120.0) == 24 and gap_frames(0.0, 30.0) == 0
