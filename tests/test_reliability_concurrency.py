"""Concurrency: one participant answering the same trial from two devices at once, two researchers generating
the same study's stimuli at once, one job claimed by two runners, and a render job SIGKILLed halfway and
restarted — one row per answer (an audit row per changed value), no 500, no duplicate trial or video, and
every video in the cache a complete MP4."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import func, select
from study_support import build_study, enter, make_config, tiny_video

from study import create_app, db, jobs, operations
from study.models import Job, Participant, Response, ResponseAudit, Study, Trial


@pytest.fixture
def app(tmp_path):
    return create_app(make_config(tmp_path))


def test_same_trial_from_two_devices_at_once(app):
    _, links = build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=0)
    devices = [app.test_client() for _ in range(4)]
    tokens = [enter(device, links["A"]) for device in devices]  # the same invitation opened on four devices
    with app.app_context():
        trial = db.session().scalar(select(Trial).join(Participant, Trial.participant_id == Participant.id)
                                    .where(Participant.code == "A"))
    barrier = threading.Barrier(len(devices))
    replies: list[tuple[int, int]] = []

    def answer(i: int) -> None:
        barrier.wait()
        reply = devices[i].post("/api/answers", json={"trial_id": trial.id, "question": "q1", "value": i + 2,
                                                      "idempotency_key": f"device-{i}-key"},
                                headers={"X-CSRFToken": tokens[i]})
        replies.append((reply.status_code, i + 2))

    threads = [threading.Thread(target=answer, args=(i,)) for i in range(len(devices))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(status for status, _ in replies) == [200] * len(devices)
    with app.app_context():
        s = db.session()
        rows = s.scalars(select(Response).where(Response.trial_id == trial.id)).all()
        audits = s.scalars(select(ResponseAudit).order_by(ResponseAudit.id)).all()
    assert len(rows) == 1
    assert len(audits) == len(devices) - 1  # every later, different value is audited
    assert rows[0].value == audits[-1].new_value
    chain = [audits[0].old_value] + [a.new_value for a in audits]
    assert sorted(chain) == [2, 3, 4, 5]  # each device's value was current once, none lost


def counting_renderer(calls: list):
    def render(spec: dict, out_path: Path, context) -> None:
        calls.append(out_path.name)
        time.sleep(0.02)
        out_path.write_bytes(tiny_video(1.0))
    return render


def prepared_study(app) -> int:
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": "pilot", "n_2afc_pairs": 1})
        operations.import_participants(s, study, "code,gender\nA,female\nB,female\nC,female\n", "p.csv")
        for person in study.participants:
            person.walk_path, person.walk_hash = f"/walks/{person.code}.bvh", f"hash-{person.code}"
        s.commit()
        return study.id


def test_two_researchers_generate_the_same_stimuli_at_once(tmp_path):
    calls: list[str] = []
    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=counting_renderer(calls)))
    study_id = prepared_study(app)
    barrier = threading.Barrier(2)
    errors = []

    def researcher() -> None:
        barrier.wait()
        try:
            with app.app_context():
                s = db.session()
                study = s.get(Study, study_id)
                operations.plan(s, study)
                job = jobs.create_stimuli_job(s, study)
            jobs.run(app, job.id)
        except Exception as err:  # noqa: BLE001 — any failure is the test's finding
            errors.append(repr(err))

    threads = [threading.Thread(target=researcher) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with app.app_context():
        s = db.session()
        trials = s.scalars(select(Trial)).all()
        positions = [(t.participant_id, t.position) for t in trials]
        assert len(positions) == len(set(positions))  # no trial planned twice
        assert all(t.video_key for t in trials)
        assert {j.status for j in s.scalars(select(Job))} == {"done"}
    folder = Path(app.config["VIDEO_FOLDER"])
    videos = sorted(p.name for p in folder.iterdir())
    assert videos == sorted({f"{t.video_key}.mp4" for t in trials})  # one file per video, no .part left
    assert all((folder / v).read_bytes() == tiny_video(1.0) for v in videos)


def test_a_job_claimed_by_two_runners_renders_once(tmp_path):
    calls: list[str] = []
    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=counting_renderer(calls)))
    study_id = prepared_study(app)
    with app.app_context():
        s = db.session()
        operations.plan(s, s.get(Study, study_id))
        job = jobs.create_stimuli_job(s, s.get(Study, study_id))
        keys = {jobs.video_key(t, t.participant.study, {p.code: p for p in t.participant.study.participants})
                for t in s.scalars(select(Trial))}
    runners = [threading.Thread(target=jobs.run, args=(app, job.id)) for _ in range(3)]
    for t in runners:
        t.start()
    for t in runners:
        t.join()
    assert len(calls) == len(keys)  # the compare-and-set claim let one runner through


SLOW_RENDERER_CONFIG = '''
import time
import imageio.v2 as imageio
import numpy as np

FRAMES = {frames}


def STIMULUS_RENDERER(spec, out_path, context):
    """A real MP4 written frame by frame, slowly, so a kill lands in the middle of a file."""
    writer = imageio.get_writer(out_path, fps=10, codec="libx264", macro_block_size=16, format="FFMPEG",
                                pixelformat="yuv420p")
    for i in range(FRAMES):
        frame = np.zeros((32, 64, 3), np.uint8)
        frame[:, (i * 3) % 64] = 255
        writer.append_data(frame)
        time.sleep(0.03)
    writer.close()
'''


def frame_count(path: Path) -> int | None:
    probe = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0", "-show_entries",
                            "stream=nb_read_frames", "-of", "json", str(path)], capture_output=True, text=True)
    if probe.returncode != 0:
        return None
    streams = json.loads(probe.stdout).get("streams") or [{}]
    return int(streams[0].get("nb_read_frames", 0))


@pytest.mark.slow
def test_render_job_killed_halfway_and_restarted_leaves_only_complete_videos(tmp_path):
    frames = 12
    instance = tmp_path / "instance"
    app = create_app(make_config(tmp_path))
    study_id = prepared_study(app)
    (instance / "config.py").write_text(SLOW_RENDERER_CONFIG.format(frames=frames))
    command = [sys.executable, "-c", "from study.cli import main; main()", "study", "--instance", str(instance),
               "generate-stimuli", "pilot"]
    env = {**os.environ, "GAITWEB_SECRET_KEY": "test-secret"}
    folder = Path(app.config["VIDEO_FOLDER"])
    first = subprocess.Popen(command, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(folder.glob("*.mp4"))) < 2:  # one done, one being written
        time.sleep(0.05)
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    assert list(folder.glob("*.part.mp4")), "the kill should have hit a video being written"
    again = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    with app.app_context():
        keys = {t.video_key for t in db.session().scalars(select(Trial).join(Participant, Trial.participant_id
                                                                            == Participant.id)
                                                        .where(Participant.study_id == study_id))}
        assert db.session().scalar(select(func.count()).select_from(Job).where(Job.status == "done")) == 1
    assert None not in keys
    for key in keys:  # every video a trial points at is whole: ffprobe decodes every frame
        assert frame_count(folder / f"{key}.mp4") == frames, key
    done = {p.name for p in folder.glob("*.mp4") if not p.name.endswith(".part.mp4")}
    assert done == {f"{k}.mp4" for k in keys}  # a leftover partial never counts as a finished video
