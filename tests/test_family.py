"""Gait families: members near the query that differ from each other by a stated share of the database's spread."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import sklearn

from analysis.models import CARD_FORMAT, save_model
from motion.errors import GaitwebError
from motion.io import load, save_bvh
from motion.noise import kinect_capture, write_kinect_csv
from synthesis.database import GaitDatabase
from synthesis.evaluate import train_pair_model, walker_walks
from synthesis.family import directions, family


@pytest.fixture(scope="module")
def population():
    walks, distance_fn = walker_walks(18, seed=5)
    database = GaitDatabase.from_motions([m for _, m in walks[:16]], ids=[s for s, _ in walks[:16]])
    model = train_pair_model(database.descriptors, distance_fn(database)[:16, :16], database.ids)
    # the user walks in front of a sensor and is not in the database
    return database, model, kinect_capture(walks[17][1], seed=2), [m for _, m in walks[:16]]


def test_directions_are_orthonormal_as_far_as_they_can_be():
    d = directions(12, np.random.default_rng(0))
    assert d.shape[0] == 12
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    first = d[: d.shape[1]]
    np.testing.assert_allclose(first @ first.T, np.eye(len(first)), atol=1e-9)


def test_family_spread_follows_epsilon_and_members_stay_near_the_query(population):
    database, model, query, _ = population
    shares = {}
    for epsilon in (0.3, 0.6):
        motions, report = family(query, database, model, count=6, epsilon=epsilon, seed=1, n_cycles=2)
        assert len(motions) == 6 == len(report["members"])
        spread = report["spread"]
        shares[epsilon] = spread["share_of_database"]
        assert 0.5 * epsilon <= spread["share_of_database"] <= 2.0 * epsilon, spread
        assert report["all_distinct"] and spread["family_min_pairwise"] > 0.05 * spread["database_median_pairwise"]
        assert report["all_nearer_query_than_median_walk"]
        for member in report["members"]:
            w = np.asarray(member["weights"])
            assert w.min() >= 0 and w.sum() == pytest.approx(1.0, abs=1e-5)
            assert 0.0 <= member["probability_similar"] <= 1.0
        kinematic = report["kinematic_spread"]
        assert 0 < kinematic["median_pairwise"] < kinematic["database_median_pairwise"]
    assert shares[0.6] > shares[0.3]


def test_family_is_reproducible_by_seed(population):
    database, model, query, _ = population
    _, a = family(query, database, model, count=2, epsilon=0.3, seed=7, n_cycles=1)
    _, b = family(query, database, model, count=2, epsilon=0.3, seed=7, n_cycles=1)
    _, c = family(query, database, model, count=2, epsilon=0.3, seed=8, n_cycles=1)
    assert a["members"][1]["weights"] == b["members"][1]["weights"]
    assert a["members"][1]["weights"] != c["members"][1]["weights"]


@pytest.mark.parametrize("options", [{"count": 0, "epsilon": 0.1}, {"count": 2, "epsilon": 0.0}])
def test_family_rejects_bad_options(population, options):
    database, model, query, _ = population
    with pytest.raises(GaitwebError):
        family(query, database, model, **options)


def test_cli_family_writes_members_and_report(population, tmp_path):
    database, model, query, motions = population
    walks = tmp_path / "db"
    walks.mkdir()
    for k, motion in enumerate(motions):
        save_bvh(motion, walks / f"w{k:02d}.bvh")
    model_dir = save_model(tmp_path / "model", model.classifier, model.settings, model.gait_ids, model.table,
                           {"card_format": CARD_FORMAT, "versions": {"scikit-learn": sklearn.__version__}})
    q = tmp_path / "q.csv"
    write_kinect_csv(query, q)
    out = tmp_path / "family"
    done = subprocess.run([sys.executable, "-c", "from study.cli import main; main()", "family", str(q), "--database",
                           str(walks), "--model", str(model_dir), "--count", "3", "--cycles", "2",
                           "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads((out / "family.json").read_text())
    assert len(report["files"]) == 3 and report["epsilon"] == 0.3
    assert all(load(f).n_frames > 50 for f in report["files"])
    assert "of the database's" in done.stdout


def test_family_of_eight_from_the_shared_real_walks_with_a_trained_model(shared_data, tmp_path):
    """A Kinect v2 person against the shared mocap walks, with an identity-trained model, default epsilon."""
    from synthesis.evaluate import identity_pair_model

    database = GaitDatabase.open(shared_data / "mocap", cache=tmp_path / "cache")
    people = [i.split("/")[-1].split("_")[0] if "cmu" in i else i for i in database.ids]
    model = identity_pair_model(database.descriptors, people)
    query = shared_data / "kinect/ucalgary_btlabs/sub3/Run1/subject3_Seq_1_Gen_F_GeometricPositions_N.csv"
    motions, report = family(query, database, model, count=8, n_cycles=2)
    assert len(motions) == 8
    spread = report["spread"]
    assert 0.15 <= spread["share_of_database"] <= 0.6, spread
    assert report["all_nearer_query_than_median_walk"]
    kinematic = report["kinematic_spread"]
    assert kinematic["median_pairwise"] > 0.15 * kinematic["database_median_pairwise"], kinematic
