"""`gaitweb demo --simulate --no-serve`, reduced to 4 participants: the pipeline end to end, and a rerun
that reuses what exists. Seed 5: its four simulated answers hold both labels, so a model is trained (at seed 0
all four are "dissimilar"; the installed-wheel test runs that case, where the demo goes on without a model)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from motion.io import load

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("render")]


def run_demo(folder, *extra):
    return subprocess.run([sys.executable, "-c", "from study.cli import main; main()", "demo", "--dir", str(folder),
                           "--participants", "4", "--seed", "5", "--simulate", "--no-serve", *extra],
                          capture_output=True, text=True, timeout=900)


def reported_paths(stdout: str) -> dict[str, str]:
    return dict(line.split(": ", 1) for line in stdout.splitlines() if ": /" in line and not line.startswith(" "))


def ffprobe(path) -> dict:
    out = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
                          "stream=codec_name,pix_fmt,width,height,nb_read_frames", "-of", "json", str(path)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)["streams"][0]


def test_demo_runs_the_pipeline_and_reuses_it(tmp_path):
    first = run_demo(tmp_path)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "password" in first.stdout and "(shown once)" in first.stdout
    assert "avatars: MakeHuman bodies" in first.stdout   # make setup installs MakeHuman's data
    paths = reported_paths(first.stdout)
    for name in ("report", "pair video", "model card", "synthesized BVH", "synthesized video", "gaitweb"):
        assert name in paths, f"demo did not report {name}: {first.stdout}"

    report = open(paths["report"]).read()
    assert "<html" in report.lower() and "Q2" in report
    card = json.loads(open(paths["model card"]).read())
    assert card["counts"]["gaits"] == 4 and card["counts"]["pairs"] >= 1
    for video in ("pair video", "synthesized video", "comparison video"):
        stream = ffprobe(paths[video])
        assert stream["codec_name"] == "h264" and stream["pix_fmt"] == "yuv420p"
        assert int(stream["nb_read_frames"]) > 20
    synthesized = load(paths["synthesized BVH"])
    assert synthesized.is_rotational and synthesized.n_frames > 30
    responses = open(paths["responses"]).read().splitlines()
    # 4 participants × (1 same-gender pair × 2 questions + 2 forced choices) answered through the API
    assert len(responses) - 1 == 4 * (1 * 2 + 2)

    videos = sorted((tmp_path / "instance" / "data" / "stimuli").glob("*.mp4"))
    second = run_demo(tmp_path)
    assert second.returncode == 0, second.stderr[-2000:]
    assert "(shown once)" not in second.stdout          # the password is never shown again
    assert sorted((tmp_path / "instance" / "data" / "stimuli").glob("*.mp4")) == videos
    assert reported_paths(second.stdout)["model card"] == paths["model card"]  # same gait-web → same model
