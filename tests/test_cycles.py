"""Gait events and cycles on generated walkers (clean, noisy, curved, turning, standing, gappy)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion.cycles import (
    HEEL_STRIKE,
    TOE_OFF,
    GaitCycle,
    GaitEvent,
    cycles,
    detect_events,
    find_cycles,
    normalize_cycle,
)
from motion.errors import GaitwebError, MissingJointsError, NotEnoughDataError
from motion.motion import NOT_TRACKED, Motion
from motion.noise import kinect_capture
from motion.walker import generate_walker


@pytest.fixture(scope="module")
def walk() -> Motion:
    return generate_walker(4, duration_s=8.0, fps=60.0)


def cycle_time(m: Motion) -> float:
    return 2.0 / m.meta["walker"]["cadence_steps_s"]


@pytest.mark.parametrize("seed", range(5))
def test_cycle_durations_match_the_generator_cadence(seed):
    m = generate_walker(seed, duration_s=7.0, fps=60.0)
    found = cycles(m)
    durations = np.array([c.duration_s for c in found])
    assert len(found) >= 8
    assert np.abs(durations / cycle_time(m) - 1).max() < 0.02
    assert {c.foot for c in found} == {"left", "right"}
    # cycles of the two feet alternate in time, each a toe-off to the next toe-off of the same foot
    assert all(a.foot != b.foot for a, b in zip(found, found[1:], strict=False))
    for c in found:
        ends = [e for e in c.events if e.foot == c.foot and e.kind == TOE_OFF]
        assert [e.frame for e in ends] == [c.start_frame, c.end_frame]
        assert [e.kind for e in c.events if e.foot == c.foot].count(HEEL_STRIKE) == 1


def test_events_are_sub_frame_accurate_at_30_hz():
    fine = generate_walker(2, duration_s=6.0, fps=240.0)
    coarse = fine.resampled(30.0)
    fine_events, coarse_events = detect_events(fine), detect_events(coarse)
    errors = []
    for e in coarse_events:
        same = [f.time for f in fine_events if f.foot == e.foot and f.kind == e.kind]
        errors.append(min(abs(t - e.time) for t in same))
    frame = 1 / 30
    assert len(coarse_events) >= 16
    assert max(errors) < 0.2 * frame                # far below the ±0.5 frame of integer peaks
    assert any(abs(e.frame - round(e.frame)) > 0.1 for e in coarse_events)


def test_events_agree_with_the_generators_foot_contacts(walk):
    truth = walk.meta["true_events"]
    for e in detect_events(walk):
        nearest = min((t for f, k, t in truth if f == e.foot and k == e.kind), key=lambda t: abs(t - e.time))
        # Zeni's kinematic events: toe-off within a few frames, heel strike a little early (known bias)
        limit = 0.04 if e.kind == TOE_OFF else 0.08
        assert abs(e.time - nearest) < limit, (e, nearest)


def test_noisy_kinect_captures_give_the_right_cycles():
    for seed in range(3):
        m = generate_walker(seed, duration_s=8.0, fps=60.0)
        capture = kinect_capture(m, seed=seed)
        assert capture.fps == 30.0 and not capture.is_rotational
        found = cycles(capture)
        durations = np.array([c.duration_s for c in found])
        assert len(found) >= 8
        assert np.median(durations) == pytest.approx(cycle_time(m), rel=0.02)
        assert np.abs(durations / cycle_time(m) - 1).max() < 0.08


def bend(m: Motion, radius: float) -> Motion:
    """The walk bent onto an arc of ``radius`` metres, turning left (positions only)."""
    pos = m.world_positions()
    x, y, z = pos[..., 0], pos[..., 1], pos[..., 2]
    angle, r = z / radius, radius - x
    bent = np.stack([radius - r * np.cos(angle), y, r * np.sin(angle)], axis=-1)
    return Motion(m.skeleton, m.fps, positions=bent, source="bent walk")


def test_curved_walks_keep_their_cycles_and_tight_turns_are_excluded(walk):
    curved = find_cycles(bend(walk, 5.0))
    assert len(curved.cycles) >= 8
    assert np.abs(np.array([c.duration_s for c in curved.cycles]) / cycle_time(walk) - 1).max() < 0.03
    tight = find_cycles(bend(walk, 0.7))
    assert not tight.cycles
    assert any(reason.startswith("turning") for *_, reason in tight.rejected)


def test_standing_is_excluded(walk):
    still = walk[:1].as_positions()
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.005, (240,) + still.positions.shape[1:])
    standing = Motion(walk.skeleton, walk.fps, positions=still.positions + noise)
    assert cycles(standing) == []
    # a walk that stops: cycles only while walking
    stop = walk.as_positions().positions
    halted = np.concatenate([stop, np.repeat(stop[-1:], 240, axis=0)])
    found = cycles(Motion(walk.skeleton, walk.fps, positions=halted))
    assert found and max(c.end_s for c in found) <= walk.duration + 0.05


def test_gaps_exclude_the_cycles_they_touch(walk):
    pos = walk.as_positions().positions.copy()
    ankle = walk.skeleton.index("left_ankle")
    gap = slice(200, 230)                                   # half a second without the left ankle
    pos[gap, ankle] = np.nan
    search = find_cycles(Motion(walk.skeleton, walk.fps, positions=pos))
    assert any(reason.startswith("gap") for *_, reason in search.rejected)
    assert all(not (c.start_frame <= 230 and c.end_frame >= 200) for c in search.cycles if c.foot == "left")
    assert len(search.cycles) >= 8
    # a short dropout (tracking state 0 for 3 frames) is bridged, not a gap
    tracking = np.full(pos.shape[:2], 2, dtype=np.int8)
    tracking[300:303, ankle] = NOT_TRACKED
    short = find_cycles(Motion(walk.skeleton, walk.fps, positions=walk.as_positions().positions, tracking=tracking))
    assert len(short.cycles) == len(cycles(walk))


def test_treadmill_walks_are_found_without_pelvis_progress(walk):
    pos = walk.as_positions().positions.copy()
    pelvis = pos[:, walk.skeleton.index("pelvis")]
    pos[..., [0, 2]] -= pelvis[:, None, [0, 2]]             # the belt carries the walker back
    found = cycles(Motion(walk.skeleton, walk.fps, positions=pos))
    assert len(found) >= 8
    assert np.abs(np.array([c.duration_s for c in found]) / cycle_time(walk) - 1).max() < 0.03


def test_walking_direction_comes_from_the_motion_not_the_axes(walk):
    turned = walk.transformed(Rotation.from_euler("y", 2.0), np.array([3.0, 0.0, -1.0]))
    a, b = cycles(walk), cycles(turned)
    assert [c.foot for c in a] == [c.foot for c in b]
    assert np.allclose([c.start_frame for c in a], [c.start_frame for c in b], atol=0.05)


def test_gait_cycle_properties():
    events = (GaitEvent("left", TOE_OFF, 10.4, 10.4 / 30), GaitEvent("left", TOE_OFF, 43.6, 43.6 / 30))
    c = GaitCycle("left", 10.4, 43.6, 30.0, events)
    assert c.start_s == pytest.approx(10.4 / 30) and c.duration_s == pytest.approx(33.2 / 30)
    assert (c.start_index, c.end_index) == (10, 44)
    assert c.phase_of(events[1]) == pytest.approx(1.0)
    assert c.as_dict()["duration_s"] == pytest.approx(c.duration_s)


def test_normalize_cycle_rotational_and_positions(walk):
    c = cycles(walk)[2]
    norm = normalize_cycle(walk, c, n_samples=100)
    assert norm.n_frames == 100 and norm.is_rotational
    assert norm.fps == pytest.approx(100 / c.duration_s)
    assert norm.meta["cycle_duration_s"] == pytest.approx(c.duration_s)
    assert norm.meta["cycle_foot"] == c.foot
    phases = [e["phase"] for e in norm.meta["cycle_events"]]
    assert phases[0] == pytest.approx(0.0) and phases[-1] == pytest.approx(1.0)
    # sample k sits at start + k/100 of the cycle: compare with the positions interpolated there
    at = c.start_frame + np.arange(100) / 100 * (c.end_frame - c.start_frame)
    pelvis = walk.pelvis_trajectory()
    expected = np.stack([np.interp(at, np.arange(walk.n_frames), pelvis[:, k]) for k in range(3)], axis=1)
    assert np.abs(norm.pelvis_trajectory() - expected).max() < 2e-3
    assert np.allclose(np.linalg.norm(norm.rotations, axis=2), 1.0)
    positions = normalize_cycle(walk.as_positions(), c, n_samples=50)
    assert positions.n_frames == 50 and not positions.is_rotational
    assert np.abs(positions.world_positions() - norm.world_positions()[::2]).max() < 5e-3


def test_normalize_cycle_rejects_bad_requests(walk):
    c = cycles(walk)[0]
    with pytest.raises(GaitwebError, match="outside the motion"):
        normalize_cycle(walk[:20], c)
    with pytest.raises(GaitwebError, match="at least 2"):
        normalize_cycle(walk, c, n_samples=1)


def test_missing_joints_and_short_clips_are_reported(walk):
    keep = [i for i, n in enumerate(walk.skeleton.names) if "Foot" not in n and "Toe" not in n]
    legless = Motion(walk.skeleton.subset(keep), walk.fps, positions=walk.world_positions()[:, keep])
    with pytest.raises(MissingJointsError, match="left_ankle"):
        cycles(legless)
    with pytest.raises(NotEnoughDataError):
        cycles(walk[:3])
    with pytest.raises(GaitwebError, match="foot"):
        cycles(walk, foot="middle")
    assert all(c.foot == "right" for c in cycles(walk, foot="right"))
