"""Editing a blended cycle to the query's robust figures, within joint limits."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from analysis.descriptor import DESCRIPTOR_NAMES, wrap_angle
from motion.motion import forward_kinematics
from motion.walker import WalkerParams, generate_walker, with_changes
from synthesis.database import GaitDatabase
from synthesis.edit import (
    FORWARD,
    HIP_EXTENSION_MAX,
    HIP_FLEXION_MAX,
    MAX_KNEE_LAG_CHANGE,
    _angles,
    _foot_pitches,
    _lowest_foot_points,
    cycle_fits,
    edit_cycle,
    rotate_about,
    standing_weights,
    step_width,
    trunk_lean,
)
from synthesis.pipeline import FitTables, read_query
from synthesis.targets import estimate_targets

SINUSOIDS = ("left_hip", "right_hip", "left_forearm", "right_forearm", "left_knee", "right_knee")


@pytest.fixture(scope="module")
def setting():
    database = GaitDatabase.from_motions([generate_walker(s, duration_s=4.0) for s in range(30, 36)])
    tables = FitTables.of(database)
    walker = with_changes(WalkerParams.random(71), height_m=1.62)
    query = read_query(generate_walker(walker, duration_s=6.0))
    targets = estimate_targets(query.segments, tables.figure_scale)
    return database, tables, targets


def test_edited_cycle_takes_the_query_figures(setting):
    database, tables, targets = setting
    cycle = database.cycle(0)
    edited, report = edit_cycle(cycle, targets, tables.envelope)
    before, after = cycle_fits(cycle), cycle_fits(edited)
    moved = 0.0
    for angle in SINUSOIDS:  # the goal: the blend moved toward the query's figure by the confidence in it
        goal = np.array([targets.toward(f"{angle}_{part}", before[angle][k])
                         for k, part in enumerate(("amplitude", "phase", "offset"))])
        assert after[angle][0] == pytest.approx(goal[0], abs=0.02), angle
        assert abs(np.angle(np.exp(1j * (after[angle][1] - goal[1])))) < 0.1, angle
        assert after[angle][2] == pytest.approx(goal[2], abs=0.02), angle
        moved = max(moved, abs(before[angle][0] - goal[0]), abs(before[angle][2] - goal[2]))
    assert moved > 0.03  # the blend did differ: the edit had something to do
    assert 0.5 < targets.confidence.min() and targets.confidence.max() < 1.0
    assert edited.duration_s == pytest.approx(targets.duration_s)
    legs = edited.skeleton.leg_length()
    width = targets.toward("step_width_per_leg", step_width(cycle) / legs) * legs
    assert step_width(edited) == pytest.approx(width, abs=0.01)
    assert trunk_lean(edited) == pytest.approx(targets.toward("trunk_lean", trunk_lean(cycle)), abs=0.02)
    assert report["clipped"] == []
    angle, rot = edited.seam_error()
    assert angle < 1e-6  # still loops


def test_a_turn_updates_the_kinematics_as_forward_kinematics_would(setting):
    """``rotate_about`` turns the subtrees rigidly instead of recomputing the kinematics: both must agree
    (the recomputation is the oracle), and only the turned joints' subtrees may move."""
    database, _, _ = setting
    cycle = database.cycle(0)
    sk = cycle.skeleton
    left_hip, right_shoulder, spine = sk.require("left_hip", "right_shoulder", "spine")
    swing = np.linspace(0.0, 0.4, cycle.n_samples + 1)
    turned = rotate_about(cycle, {left_hip: swing, right_shoulder: -0.3})
    turned = rotate_about(turned, {spine: 0.1}, FORWARD)
    glob, pos = forward_kinematics(sk, turned.rotations, turned.root)
    assert np.allclose(turned.kinematics[1], pos, atol=1e-12)
    assert np.allclose(np.abs(np.einsum("sjk,sjk->sj", turned.kinematics[0], glob)), 1.0, atol=1e-12)
    once = rotate_about(cycle, {left_hip: swing})
    still = np.setdiff1d(np.arange(sk.n_joints), sk.subtree(left_hip))
    below = set(sk.subtree(left_hip).tolist())
    assert set(sk.require("left_hip", "left_knee", "left_ankle", "left_toe")) <= below
    assert not set(sk.require("right_knee", "pelvis")) & below
    assert np.array_equal(once.kinematics[1][:, still], cycle.kinematics[1][:, still])
    ankle = sk.require("left_ankle")[0]
    assert not np.allclose(once.kinematics[1][:, ankle], cycle.kinematics[1][:, ankle])
    with pytest.raises(ValueError, match="ancestor"):
        rotate_about(cycle, {left_hip: 0.1, sk.require("left_knee")[0]: 0.1})


def test_an_unreliable_figure_is_left_as_blended(setting):
    database, tables, targets = setting
    cycle = database.cycle(1)
    doubtful = replace(targets, unreliable={**targets.unreliable, "left_hip_amplitude": "cycles disagree"})
    edited, _ = edit_cycle(cycle, doubtful, tables.envelope)
    assert cycle_fits(edited)["left_hip"][0] == pytest.approx(cycle_fits(cycle)["left_hip"][0], abs=0.01)
    goal = targets.toward("left_hip_offset", cycle_fits(cycle)["left_hip"][2])
    assert cycle_fits(edited)["left_hip"][2] == pytest.approx(goal, abs=0.02)


def test_impossible_figures_are_clipped_to_the_envelope_and_joint_limits(setting):
    database, tables, targets = setting
    wild = targets.descriptor.copy()
    wild[DESCRIPTOR_NAMES.index("left_hip_amplitude")] = 2.0
    wild[DESCRIPTOR_NAMES.index("right_hip_offset")] = 0.2
    edited, report = edit_cycle(database.cycle(2), replace(targets, descriptor=wild), tables.envelope)
    assert {"left_hip_amplitude", "right_hip_offset"} <= set(report["clipped"])
    thighs = _angles(edited.kinematics[1], edited.skeleton)
    for side in ("left_hip", "right_hip"):
        assert thighs[side].min() >= np.pi / 2 - HIP_FLEXION_MAX - 1e-3
        assert thighs[side].max() <= np.pi / 2 + HIP_EXTENSION_MAX + 1e-3
    assert cycle_fits(edited)["left_hip"][0] <= tables.envelope.high[DESCRIPTOR_NAMES.index("left_hip_amplitude")] + 0.02


def test_standing_feet_keep_the_blends_pitch_and_height(setting):
    """The thigh and knee edits turn the shank; a standing foot must not turn with it (tiptoe or heel) nor
    be lifted off the floor by the changed leg."""
    database, tables, targets = setting
    cycle = database.cycle(0)
    edited, report = edit_cycle(cycle, targets, tables.envelope)
    before, after = cycle.kinematics[1], edited.kinematics[1]
    sk = cycle.skeleton
    assert report["ankle_turn_max_rad"] > 0.01  # the legs above did change: the feet had to be turned back
    down = standing_weights(cycle, before)
    for ankle, weight in standing_weights(cycle, before, flat=True).items():
        flat = weight == 1.0
        assert 0.2 * len(weight) < flat.sum() < 0.8 * len(weight)
        turned = wrap_angle(_foot_pitches(after, sk)[ankle] - _foot_pitches(before, sk)[ankle])
        assert np.abs(turned[flat]).max() < 0.01
        lifted = _lowest_foot_points(after, sk)[ankle] - _lowest_foot_points(before, sk)[ankle]
        assert np.abs(lifted[down[ankle] == 1.0]).mean() < 0.01


def test_a_knee_keeps_its_timing_against_its_hip(setting):
    database, tables, targets = setting
    cycle = database.cycle(3)
    figures = targets.figures.copy()
    figures[1] = wrap_angle(figures[1] + 1.0)  # the left knee's flexion a sixth of a cycle later than the query's
    edited, report = edit_cycle(cycle, replace(targets, figures=figures), tables.envelope)
    assert "left_knee_phase" in report["clipped"]
    before, after = cycle_fits(cycle), cycle_fits(edited)
    lag = wrap_angle((after["left_knee"][1] - before["left_knee"][1]) - (after["left_hip"][1] - before["left_hip"][1]))
    assert abs(lag) <= MAX_KNEE_LAG_CHANGE + 0.05


def test_figures_of_joints_the_sensor_mostly_guessed_are_not_matched(setting):
    """A sensor's inferred joints (a Kinect guessing the far hip in a side view) are off by centimetres: a
    thigh figure measured from a hip guessed in most frames is not matched, one tracked throughout is, and a
    capture without tracking states (mocap) is unaffected."""
    from motion.motion import INFERRED, TRACKED

    database, tables, targets = setting
    query = generate_walker(with_changes(WalkerParams.random(71), height_m=1.62), duration_s=6.0)
    tracking = np.full((query.n_frames, len(query.skeleton.names)), TRACKED, dtype=np.int8)
    tracking[: int(0.8 * query.n_frames), query.skeleton.canonical["right_hip"]] = INFERRED
    guessed = estimate_targets(read_query(query.copy(tracking=tracking)).segments, tables.figure_scale)
    assert {"right_hip_amplitude", "right_hip_offset"} <= set(guessed.unreliable)
    assert "tracked its joints in only" in guessed.unreliable["right_hip_offset"]
    assert not any(name.startswith("left_") for name in guessed.unreliable)
    seen = estimate_targets(read_query(query.copy(tracking=np.full_like(tracking, TRACKED))).segments,
                            tables.figure_scale)
    assert seen.unreliable == targets.unreliable == {}
    assert np.allclose(seen.confidence, targets.confidence)


def test_tracked_shares_count_the_frames_in_which_every_joint_of_a_figure_was_tracked():
    """The share per figure is that of the cycles' frames with all its joints tracked: a knee figure needs
    hip, knee and ankle, so losing the ankle in a third of the frames lowers the knee's share, not the hip's."""
    from motion.motion import INFERRED, NOT_TRACKED, TRACKED
    from synthesis.targets import ALL_NAMES, tracked_shares

    query = generate_walker(with_changes(WalkerParams.random(72), height_m=1.70), duration_s=4.0)
    sk = query.skeleton
    tracking = np.full((query.n_frames, len(sk.names)), TRACKED, dtype=np.int8)
    tracking[::3, sk.canonical["left_ankle"]] = INFERRED
    tracking[1::4, sk.canonical["right_elbow"]] = NOT_TRACKED
    segments = read_query(query.copy(tracking=tracking)).segments
    shares = dict(zip(ALL_NAMES, tracked_shares(segments), strict=True))
    span = np.unique(np.concatenate([np.arange(int(c.start_frame), int(np.ceil(c.end_frame)) + 1)
                                     for _, found in segments for c in found]))
    ankle_seen = np.mean(tracking[span, sk.canonical["left_ankle"]] == TRACKED)
    elbow_seen = np.mean(tracking[span, sk.canonical["right_elbow"]] == TRACKED)
    assert shares["left_knee_amplitude"] == pytest.approx(ankle_seen) and ankle_seen < 0.7
    assert shares["right_forearm_phase"] == pytest.approx(elbow_seen) and elbow_seen < 0.8
    assert shares["left_hip_offset"] == shares["right_knee_phase"] == shares["trunk_lean"] == 1.0
    assert shares["step_width_per_leg"] == pytest.approx(ankle_seen)
