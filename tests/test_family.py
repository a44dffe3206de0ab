"""Gait families: a random walk on the blend weights whose every member the classifier still calls similar."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import sklearn

from analysis.classifier import SIMILAR
from analysis.models import CARD_FORMAT, save_model
from motion.errors import GaitwebError
from motion.io import load, save_bvh
from motion.noise import kinect_capture, write_kinect_csv
from synthesis.database import GaitDatabase, descriptor_distances
from synthesis.evaluate import train_pair_model, walker_walks
from synthesis.family import family, random_step


@pytest.fixture(scope="module")
def population():
    walks, distance_fn = walker_walks(18, seed=5)
    database = GaitDatabase.from_motions([m for _, m in walks[:16]], ids=[s for s, _ in walks[:16]])
    model = train_pair_model(database.descriptors, distance_fn(database)[:16, :16], database.ids)
    # the user walks in front of a sensor and is in the database (the paper's design: participants are the database)
    return database, model, kinect_capture(walks[3][1], seed=2), [m for _, m in walks[:16]]


def test_random_step_keeps_weights_a_distribution():
    rng = np.random.default_rng(0)
    w = np.array([0.5, 0.3, 0.2, 0.0])
    for _ in range(50):
        w = random_step(w, 0.5, rng)
        assert w.min() >= 0 and w.sum() == pytest.approx(1.0)
    assert w[3] == 0.0  # a walk outside the blend stays outside: steps are scaled by the weights


def test_family_members_are_similar_and_distinct(population):
    database, model, query, _ = population
    motions, report = family(query, database, model, count=5, epsilon=0.3, seed=1, n_cycles=2)
    assert len(motions) == 5 == len(report["members"])
    assert len(report["members"][0]["weights"]) == len(report["blended_walks"])
    for member in report["members"]:
        w = np.asarray(member["weights"])
        assert w.min() >= 0 and w.sum() == pytest.approx(1.0, abs=1e-5)
        assert member["probability_similar"] >= 0.5
    pairwise = np.asarray(report["pairwise_distances"])
    np.testing.assert_allclose(pairwise, pairwise.T)
    np.testing.assert_allclose(np.diag(pairwise), 0.0)
    assert report["all_distinct"] and report["min_pairwise_distance"] > 1e-3
    # the classifier agrees on re-checking every member from its own motion
    from synthesis.pipeline import output_descriptor, read_query

    xq = read_query(query).descriptor
    for motion in motions:
        labels, _ = model.predict_similar(xq, output_descriptor(motion)[None])
        assert labels[0] == SIMILAR
        assert descriptor_distances(xq, output_descriptor(motion)[None], database.scale)[0] == pytest.approx(
            report["members"][motions.index(motion)]["distance_to_query"])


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
                           str(walks), "--model", str(model_dir), "--count", "3", "--epsilon", "0.2", "--cycles", "2",
                           "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads((out / "family.json").read_text())
    assert len(report["files"]) == 3
    assert all(load(f).n_frames > 50 for f in report["files"])
