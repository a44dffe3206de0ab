"""Stimuli jobs and walk previews run in a `gaitweb worker` process, not in the web process: the app keeps
answering while a study renders, a worker killed mid-job loses nothing (the next worker takes the job over),
and a preview queued by a walk upload on the dashboard is rendered by the worker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import imageio_ffmpeg
import pytest
from sqlalchemy import select
from study_support import csrf_of, make_config

from motion.io import save_bvh
from motion.walker import WalkerParams, generate_walker
from study import create_app, db, jobs, operations
from study.models import Job, Participant, Trial

pytestmark = [pytest.mark.render, pytest.mark.slow, pytest.mark.xdist_group("worker")]
POLL_S = 0.2
WAIT_S = 600  # a bound on waiting for the worker, not a speed requirement


def _planned_study(app, tmp_path: Path) -> int:
    """Two female walkers, section 2 only, one cycle per clip; returns the study's queued stimuli job."""
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": "worker", "n_2afc_pairs": 0, "cycles_per_clip": 1})
        operations.import_participants(s, study, "code,gender,avatar_height\nA,female,1.60\nB,female,1.70\n", "p.csv")
        for seed, person in enumerate(s.scalars(select(Participant)), start=1):
            walk = tmp_path / f"walk-{seed}.bvh"
            save_bvh(generate_walker(WalkerParams.random(seed, "female"), duration_s=3.0), walk)
            operations.attach_walk(s, person, walk, Path(app.config["DATA_DIR"]))
        operations.plan(s, study)
        return jobs.create_stimuli_job(s, study).id


def _worker(instance: Path) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GAITWEB_")}
    return subprocess.Popen([sys.executable, "-c", "from study.cli import main; main()", "worker", "--instance",
                             str(instance), "--poll", str(POLL_S)], env=env, start_new_session=True)


def _status(app, job_id: int) -> str:
    with db.new_session(app) as s:
        return s.get(Job, job_id).status


def _wait_for(predicate, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not predicate():
        assert time.monotonic() < deadline, f"gave up waiting for {what}"
        time.sleep(POLL_S)


def test_web_process_only_queues_and_keeps_answering_while_the_worker_renders(tmp_path):
    instance = tmp_path / "instance"
    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=None, JOB_RUNNER="worker"))
    job_id = _planned_study(app, tmp_path)
    assert jobs.start(app, job_id) is None and _status(app, job_id) == "queued"  # nothing ran here
    (instance / "config.py").write_text("RENDER_WORKERS = 1\n")
    worker = _worker(instance)
    answered = []
    try:
        client = app.test_client()
        _wait_for(lambda: _status(app, job_id) != "queued", "the worker to claim the job")
        while _status(app, job_id) == "running":
            answered.append(client.get("/researcher/login").status_code)
            time.sleep(POLL_S)
        assert _status(app, job_id) == "done"
    finally:
        worker.terminate()
        worker.wait(timeout=60)
    assert answered and set(answered) == {200}  # the app answered while the worker was rendering
    with app.app_context():
        trials = db.session().scalars(select(Trial)).all()
        assert trials and all(t.video_key and jobs.video_path(app, t.video_key).is_file() for t in trials)


def test_a_killed_worker_loses_no_job(tmp_path):
    instance = tmp_path / "instance"
    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=None, JOB_RUNNER="worker"))
    job_id = _planned_study(app, tmp_path)
    (instance / "config.py").write_text("RENDER_WORKERS = 1\nJOB_STALE_AFTER_S = 2\n")
    first = _worker(instance)
    try:
        _wait_for(lambda: _status(app, job_id) == "running", "the first worker to start the job")
    finally:
        os.killpg(first.pid, signal.SIGKILL)  # the worker and its render processes, mid-job
        first.wait(timeout=60)
    assert _status(app, job_id) == "running"  # orphaned: nobody beats its heartbeat any more
    second = _worker(instance)
    try:
        _wait_for(lambda: _status(app, job_id) == "done", "the second worker to finish the orphaned job")
    finally:
        second.terminate()
        second.wait(timeout=60)
    with app.app_context():
        trials = db.session().scalars(select(Trial)).all()
        assert all(jobs.video_path(app, t.video_key).is_file() for t in trials)


def test_a_walk_preview_queued_by_the_dashboard_is_rendered_by_the_worker_process(tmp_path):
    instance = tmp_path / "instance"
    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=None, JOB_RUNNER="worker"))
    client = app.test_client()
    with app.app_context():
        s = db.session()
        operations.create_admin(s, "alice", "correct horse battery")
        study = operations.create_study(s, {"name": "preview", "cycles_per_clip": 1})
        operations.import_participants(s, study, "code,gender,avatar_height\nA,female,1.60\n", "p.csv")
        study_id, person_id = study.id, study.participants[0].id
    login = csrf_of(client.get("/researcher/login").text)
    client.post("/researcher/login", data={"username": "alice", "password": "correct horse battery", "csrf_token": login})
    walk = tmp_path / "walk.bvh"
    save_bvh(generate_walker(WalkerParams.random(3, "female"), duration_s=3.0), walk)
    page = f"/researcher/studies/{study_id}"
    uploaded = client.post(f"{page}/participants/{person_id}/walk", content_type="multipart/form-data",
                           data={"csrf_token": csrf_of(client.get(page).text), "walk": (walk.open("rb"), "walk.bvh")})
    assert uploaded.status_code == 200
    with app.app_context():
        job_id = db.session().scalar(select(Job.id).where(Job.kind == jobs.PREVIEW))
    assert _status(app, job_id) == "queued"  # the upload rendered nothing
    (instance / "config.py").write_text("RENDER_WORKERS = 1\n")
    worker = _worker(instance)
    try:
        _wait_for(lambda: _status(app, job_id) not in ("queued", "running"), "the worker to render the preview")
    finally:
        worker.terminate()
        worker.wait(timeout=60)
    assert _status(app, job_id) == "done"
    video = client.get(f"{page}/participants/{person_id}/preview.mp4")
    assert video.status_code == 200 and video.data[4:8] == b"ftyp"
    with app.app_context():
        preview = jobs.preview_path(app, db.session().get(Participant, person_id))
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(preview))
    assert frames > 10 and seconds > 0.5  # a whole, decodable walk video
