"""Crowds: distinct walkers from a small database, laid out on one floor, optionally rendered."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from motion.io import load, save_bvh
from motion.walker import generate_walker
from synthesis.crowd import crowd, render_crowd_scene, spread_seeds
from synthesis.database import GaitDatabase
from synthesis.pipeline import DescriptorDistanceModel


@pytest.fixture(scope="module")
def small_database() -> GaitDatabase:
    return GaitDatabase.from_motions([generate_walker(s, duration_s=4.0) for s in range(200, 208)])


def test_seeds_are_spread_and_distinct(small_database):
    seeds = spread_seeds(small_database, 3)
    assert len(set(seeds)) == 3
    d = small_database.distances(small_database.descriptors[seeds[0]])
    assert d[seeds[1]] == pytest.approx(d.max())


def test_crowd_members_are_distinct_and_apart(small_database):
    model = DescriptorDistanceModel(small_database)
    motions, report = crowd(small_database, model, count=7, n_cycles=2, seed=3)
    assert len(motions) == 7 == report["count"]
    assert sum(g["members"] for g in report["seeds"]) == 7
    assert report["all_distinct"] and report["min_pairwise_distance"] > 1e-3
    start = np.array([m.pelvis_trajectory()[0] for m in motions])
    gaps = np.linalg.norm(start[:, None, [0, 2]] - start[None, :, [0, 2]], axis=-1)
    assert gaps[~np.eye(7, dtype=bool)].min() > 0.5  # nobody starts inside somebody else
    heights = {round(m.skeleton.leg_length(), 4) for m in motions}
    assert len(heights) > 1  # bodies vary too


def test_cli_crowd_without_model(tmp_path):
    walks = tmp_path / "db"
    walks.mkdir()
    for seed in range(300, 306):
        save_bvh(generate_walker(seed, duration_s=4.0), walks / f"w{seed}.bvh")
    out = tmp_path / "crowd"
    done = subprocess.run([sys.executable, "-c", "from study.cli import main; main()", "crowd", "--database",
                           str(walks), "--count", "5", "--cycles", "1", "-o", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads((out / "crowd.json").read_text())
    assert len(report["files"]) == 5 and report["classifier"].startswith("descriptor distance")
    assert load(report["files"][0]).n_frames > 30


@pytest.mark.render
def test_crowd_scene_renders(small_database, tmp_path):
    from renderer.gl import check_gl

    try:
        check_gl()
    except Exception as err:  # no headless OpenGL on this machine
        pytest.skip(f"headless OpenGL unavailable: {err}")
    motions, _ = crowd(small_database, DescriptorDistanceModel(small_database), count=2, n_cycles=1)
    info = render_crowd_scene(motions, tmp_path / "crowd.mp4")
    assert (tmp_path / "crowd.mp4").stat().st_size > 1000 and info["video"].endswith("crowd.mp4")
