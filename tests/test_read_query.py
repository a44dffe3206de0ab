"""A query that shows only right-foot cycles (a clip of about one stride) is described from them on the left
foot's clock instead of being refused (issue 11: such clips were neither queries nor targets)."""

from __future__ import annotations

import numpy as np
import pytest

from motion.errors import NotEnoughDataError
from motion.walker import generate_walker
from synthesis.pipeline import read_query


@pytest.mark.parametrize("walk", ["mocap/xia_style/neutral_01_000.bvh", "kinect/gaitkinect_ranbernstein/miky/micha_walk.skl",
                                  "kinect/gaitkinect_ranbernstein/miky/guy_walk_45.skl"])
def test_a_clip_with_right_foot_cycles_only_is_described_on_the_left_clock(shared_data, walk):
    query = read_query(shared_data / walk)
    assert query.reference == "right" and query.n_cycles == 1
    assert np.isfinite(query.descriptor).all()
    (cycle,) = [c for _, found in query.segments for c in found]
    assert cycle.foot == "right" and 0.9 < cycle.duration_s < 1.5
    kinds = [(e.foot, e.kind) for e in cycle.events]
    assert kinds == [("right", "toe_off"), ("right", "heel_strike"), ("left", "toe_off"), ("left", "heel_strike"),
                     ("right", "toe_off")], kinds


def test_a_walk_with_left_foot_cycles_keeps_the_papers_descriptor(shared_data):
    query = read_query(shared_data / "mocap/cmu_mb_bvh_01-09/08_04.bvh")
    assert query.reference == "left" and query.n_cycles == 2


def test_a_clip_without_any_full_stride_is_still_refused():
    walk = generate_walker(3, duration_s=0.9)
    with pytest.raises(NotEnoughDataError, match="no complete gait cycle of either foot"):
        read_query(walk)


def test_a_wrist_unseen_at_the_clips_end_leaves_that_cycle_out_not_a_nan_descriptor():
    """A wrist gap at a clip's end is not interpolated (nothing bounds it); the cycles it overlaps cannot fit the
    forearm, so they are left out of the descriptor rather than making it NaN."""
    from motion.noise import kinect_capture

    capture = kinect_capture(generate_walker(3, duration_s=6.0), seed=0, jitter_m=0.0, dropout_rate=0.0,
                             inferred_rate=0.0)
    whole = read_query(capture)
    positions = capture.positions.copy()
    positions[-int(1.5 * capture.fps):, capture.skeleton.names.index("WristLeft")] = np.nan
    query = read_query(capture.copy(positions=positions))
    assert np.isfinite(query.descriptor).all()
    assert 1 <= query.n_cycles < whole.n_cycles
    positions[:, capture.skeleton.names.index("WristLeft")] = np.nan
    with pytest.raises(NotEnoughDataError, match="left_forearm_amplitude"):
        read_query(capture.copy(positions=positions))
