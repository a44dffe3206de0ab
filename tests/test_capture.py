"""The capture-cleaning pipeline (motion.capture) on arrays, as a video capture would call it: keypoints with
canonical names and confidences in, clean walker-frame Motions with their cycles out; the steps in their
stated order, every threshold in one place and used, overrides taking effect, warnings reported by step."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from motion.capture import (
    CLEANING_STEPS,
    THRESHOLDS,
    RawCapture,
    Thresholds,
    clean_capture,
    confidence_to_tracking,
    detect_leg_dropout,
)
from motion.cycles import recording_cycles
from motion.errors import GaitwebError, MotionFormatError
from motion.motion import INFERRED, NOT_TRACKED, TRACKED
from motion.walker import generate_walker

STATED_ORDER = ["units", "zero joints", "never tracked", "skeleton", "time segments", "uniform grid",
                "body switches", "leg dropout", "cut", "gap filling", "walker frame", "back view"]


def _keypoints(seed: int = 3, duration_s: float = 5.0, fps: float = 30.0) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Canonical joint names, world positions (F, J, 3) and timestamps of a generated walk (a video pose
    estimator's output after lifting to metres)."""
    walk = generate_walker(seed, duration_s=duration_s, fps=fps)
    return list(walk.skeleton.canonical_of), walk.world_positions().copy(), walk.times


def test_steps_run_in_the_stated_order_and_every_threshold_is_used():
    assert [s.name for s in CLEANING_STEPS] == STATED_ORDER
    used = {name for step in CLEANING_STEPS for name in step.uses}
    fields = {f.name for f in dataclasses.fields(Thresholds)}
    assert used <= fields
    assert fields - used == {"confidence_tracked", "confidence_inferred"}     # used by confidence_to_tracking
    assert all(s.stage in ("recording", "segment") and s.when in ("always", "clean", "walker") for s in CLEANING_STEPS)


def test_keypoints_with_confidences_come_out_as_a_walk_with_its_cycles():
    names, positions, times = _keypoints()
    confidence = np.full(positions.shape[:2], 0.9)
    confidence[40:43, names.index("left_ankle")] = 0.1            # a 0.1 s dropout of one ankle: bridged
    segments, report = clean_capture(RawCapture(names=names, positions=positions, times=times,
                                                confidence=confidence, space="world", sensor="video", source="video"))
    assert len(segments) == 1 and segments[0].n_frames == len(times)
    motion = segments[0]
    assert motion.meta["flags"] == [] and motion.meta["space"] == "world"
    assert np.isfinite(motion.positions).all()                    # the dropout was filled …
    assert motion.tracking[41, motion.skeleton.canonical["left_ankle"]] == INFERRED   # … and says so
    assert [step for step, _, _ in report.warnings] == ["gap filling"] or not report.warnings
    assert recording_cycles(segments).count() >= 4


def test_a_long_leg_dropout_cuts_unless_the_threshold_allows_it():
    names, positions, times = _keypoints()
    positions[60:75, names.index("right_knee")] = np.nan          # 0.5 s without the knee
    raw = RawCapture(names=names, positions=positions, times=times, space="world", sensor="video")
    cut, report = clean_capture(raw)
    assert len(cut) == 2 and all("legs_out_of_view" in m.meta["flags"] for m in cut)
    assert any(step == "leg dropout" and "cut" in w for step, _, w in report.warnings)
    assert all(any("legs out of view" in w for w in m.warnings) for m in cut)
    bridged, _ = clean_capture(raw, thresholds=dataclasses.replace(THRESHOLDS, max_gap_s=0.6))
    assert len(bridged) == 1 and bridged[0].n_frames == len(times)


def test_a_leg_joint_inferred_longer_than_the_threshold_is_blanked_a_shorter_run_kept():
    names, positions, times = _keypoints()
    tracking = np.full(positions.shape[:2], TRACKED, dtype=np.int8)
    ankle, knee = names.index("left_ankle"), names.index("right_knee")
    tracking[20:60, ankle] = INFERRED                              # 1.3 s: over max_inferred_s
    tracking[70:90, ankle] = INFERRED                              # 0.7 s: trusted
    tracking[100:125, knee] = INFERRED
    motion = clean_capture(RawCapture(names=names, positions=positions, times=times, tracking=tracking,
                                      space="world", sensor="video"), clean=False, walker_frame=False)[0][0]
    bad = detect_leg_dropout(motion, "video")
    j_ankle, j_knee = motion.skeleton.canonical["left_ankle"], motion.skeleton.canonical["right_knee"]
    assert bad[20:60, j_ankle].all() and not bad[60:100, j_ankle].any() and not bad[:20, j_ankle].any()
    assert not bad[:, j_knee].any()
    longer = detect_leg_dropout(motion, "video", max_inferred_s=0.5)
    assert longer[70:90, j_ankle].all() and longer[100:125, j_knee].all() and not longer[90:100, j_ankle].any()


def test_a_gap_in_the_timestamps_splits_and_irregular_ones_are_resampled():
    names, positions, times = _keypoints()
    times = times.copy()
    times[90:] += 1.0                                              # the camera paused for a second
    times[10:20] += np.linspace(0, 0.012, 10)                      # and jittered
    segments, report = clean_capture(RawCapture(names=names, positions=positions, times=times, space="world", sensor="video"))
    assert [m.meta["time_segment"] for m in segments] == [0, 1]
    assert segments[1].meta["start_s"] == pytest.approx(times[90])
    assert any("split the recording into 2 segments" in w for w in segments[0].warnings)
    assert any(step == "uniform grid" for step, _, _ in report.warnings)


def test_cleaning_can_be_left_out_and_the_input_is_checked():
    names, positions, times = _keypoints(duration_s=2.0)
    positions[5:30, names.index("right_knee")] = np.nan
    raw = RawCapture(names=names, positions=positions, times=times, space="world", sensor="video")
    uncleaned, report = clean_capture(raw, clean=False)
    assert len(uncleaned) == 1 and np.isnan(uncleaned[0].positions).any() and not report.warnings
    with pytest.raises(GaitwebError, match=r"positions must be \(frames, 21, 3\)"):
        RawCapture(names=names, positions=positions[:, :5], times=times)
    with pytest.raises(GaitwebError, match="space must be"):
        RawCapture(names=names, positions=positions, space="sideways")
    with pytest.raises(MotionFormatError, match="no joint has a valid position"):
        clean_capture(RawCapture(names=names, positions=np.full_like(positions, np.nan), space="world", sensor="video"))


def test_confidences_map_to_tracking_states_by_the_thresholds():
    confidence = np.array([[0.95, 0.5, 0.49, 0.2, 0.19, 0.0]])
    assert confidence_to_tracking(confidence).tolist() == [[TRACKED, TRACKED, INFERRED, INFERRED,
                                                            NOT_TRACKED, NOT_TRACKED]]
    strict = dataclasses.replace(THRESHOLDS, confidence_tracked=0.9)
    assert confidence_to_tracking(confidence, strict).tolist()[0][:2] == [TRACKED, INFERRED]
