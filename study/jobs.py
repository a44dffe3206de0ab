"""Background jobs: rendering a study's pair videos, with progress in the database.

Every video is content-addressed (sha256 of what it shows), written to a temporary file and renamed,
so a job can stop anywhere (crash, restart, deploy) and a rerun only renders what is missing. A worker
claims a job with a compare-and-set on its heartbeat, so several gunicorn workers never run one twice.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
from datetime import UTC, datetime, timedelta
from pathlib import Path

from flask import Flask
from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session

from . import db, pipeline
from .models import Job, Participant, Study, Trial

STALE_AFTER = timedelta(seconds=60)
STIMULI = "stimuli"


def clip_cache(app: Flask) -> Path:
    """The renderer's cache of single-view clips (a cache: deleting it only costs re-rendering)."""
    return Path(app.config["VIDEO_FOLDER"]) / "clips"


def video_path(app: Flask, key: str) -> Path:
    """Where the video with content key ``key`` lives."""
    return Path(app.config["VIDEO_FOLDER"]) / f"{key}.mp4"


def _resolved(side: dict, people: dict[str, Participant]) -> dict:
    """A side of a trial with participant codes replaced by what identifies the pixels (hashes)."""
    gait, avatar = people.get(side["gait"]), people.get(side["avatar"])
    return {"gait": gait.walk_hash if gait else side["gait"], "avatar": avatar.avatar if avatar else side["avatar"],
            "clip": side.get("clip", 0)}


def video_key(trial: Trial, study: Study, people: dict[str, Participant]) -> str:
    """Content key of a trial's video: the same pair on the same avatar is rendered once."""
    content = {"left": _resolved(trial.left, people), "right": _resolved(trial.right, people),
               "cycles": study.cycles_per_clip}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def create_stimuli_job(db_session: Session, study: Study) -> Job:
    """A queued job that will render every missing pair video of ``study`` (run it with `start` or `run`)."""
    job = Job(study_id=study.id, kind=STIMULI, status="queued")
    db_session.add(job)
    db_session.commit()
    return job


def start(app: Flask, job_id: int) -> threading.Thread:
    """Run ``job_id`` in a daemon thread of this process."""
    thread = threading.Thread(target=run, args=(app, job_id), name=f"gaitweb-job-{job_id}", daemon=True)
    thread.start()
    return thread


def _claim(db_session: Session, job_id: int) -> bool:
    """Take the job if it is queued or its runner stopped beating (atomic across processes)."""
    now = datetime.now(UTC)
    claimed = db_session.execute(
        update(Job).where(Job.id == job_id, or_(Job.status == "queued",
                                                 (Job.status == "running") & (Job.heartbeat_at < now - STALE_AFTER)))
        .values(status="running", heartbeat_at=now, message=""))
    db_session.commit()
    return claimed.rowcount == 1


def run(app: Flask, job_id: int) -> None:
    """Render every missing video of the job's study; progress and errors go to the job row."""
    renderer = app.config["STIMULUS_RENDERER"] or pipeline.render_trial
    with db.new_session(app) as s:
        if not _claim(s, job_id):
            return
        job = s.get(Job, job_id)
        study = s.get(Study, job.study_id)
        people = {p.code: p for p in study.participants}
        trials = s.scalars(select(Trial).join(Participant, Trial.participant_id == Participant.id).where(Participant.study_id == study.id)
                           .order_by(Trial.id)).all()
        context = pipeline.RenderContext(
            walks={p.code: (p.walk_path, (p.walk_report or {}).get("asf")) for p in people.values() if p.walk_path},
            avatars={p.code: p.avatar for p in people.values()}, cycles_per_clip=study.cycles_per_clip,
            clip_cache=str(clip_cache(app)))
        job.total, job.done = len(trials), 0
        s.commit()
        try:
            for trial in trials:
                key = video_key(trial, study, people)
                target = video_path(app, key)
                if not target.exists():
                    partial = target.with_suffix(f".{os.getpid()}.part.mp4")
                    renderer({"left": trial.left, "right": trial.right, "kind": trial.kind}, partial, context)
                    partial.replace(target)
                trial.video_key = key
                job.done += 1
                job.heartbeat_at = datetime.now(UTC)
                s.commit()
            job.status = "done"
        except Exception as err:  # noqa: BLE001 — any failure must reach the researcher's page
            s.rollback()
            job = s.get(Job, job_id)
            job.status, job.message = "failed", f"{type(err).__name__}: {err}"
        s.commit()


def resume_stale(app: Flask) -> list[threading.Thread]:
    """After a restart: start the jobs that were queued or whose runner died."""
    with db.new_session(app) as s:
        cutoff = datetime.now(UTC) - STALE_AFTER
        ids = s.scalars(select(Job.id).where(or_(Job.status == "queued",
                                                 (Job.status == "running") & (Job.heartbeat_at < cutoff)))).all()
    return [start(app, job_id) for job_id in ids]
