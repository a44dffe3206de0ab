"""Leave-one-subject-out: a noisy capture of a held-out subject gives a gait nearer that subject's clean gait
than the median database gait, in a clear majority of cases (walker population and the real walks)."""

from __future__ import annotations

import numpy as np
import pytest

from synthesis.evaluate import (
    format_table,
    leave_one_subject_out,
    real_walks,
    subject_of,
    summary,
    walker_walks,
)


def test_walker_population_majority():
    walks, distance_fn = walker_walks(16, seed=3, duration_s=4.0)
    cases = leave_one_subject_out(walks, distance_fn=distance_fn, limit=10, n_cycles=2)
    s = summary(cases)
    assert s["cases"] == 10
    assert s["share"] >= 0.7, format_table(cases, "walkers")
    assert s["median_output_to_clean"] < s["median_median_to_clean"]
    assert s["max_foot_skate_cm"] < 1.0
    # the noisy query is a real degradation: its descriptor is not the clean one
    assert np.median([c.query_to_clean for c in cases]) > 0.5


def test_subjects_of_the_staged_files(shared_data):
    assert subject_of(shared_data / "mocap/cmu_mb_bvh_01-09/07_04.bvh") == "CMU S07"
    assert subject_of(shared_data / "mocap/cmu_bvh_misc/cmu_12_01_walk.bvh") == "CMU S12"
    assert subject_of(shared_data / "mocap/cmu_asfamc/S16/origin1.amc") == "CMU S16"
    assert subject_of(shared_data / "mocap/bandai_namco/dataset-1_walk_sad_001.bvh") == "Bandai sad_001"


@pytest.mark.slow
def test_real_walks_majority(shared_data):
    walks, skipped = real_walks(shared_data)
    subjects = {s for s, _ in walks}
    assert len(walks) >= 25 and len(subjects) >= 15, skipped
    cases = leave_one_subject_out(walks, n_cycles=2)
    s = summary(cases)
    assert s["cases"] == len(subjects)
    assert s["share"] > 0.6, format_table(cases, "real walks")
    assert s["median_output_to_clean"] < s["median_median_to_clean"]
