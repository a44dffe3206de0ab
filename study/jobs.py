"""Background jobs: rendering a study's pair videos, and a participant's walk preview, with progress in the
database (job kinds ``stimuli`` and ``preview``; the ``gaitweb worker`` process runs both).

Every video is content-addressed (sha256 of what it shows), written to a temporary file and renamed,
so a job can stop anywhere (crash, restart, deploy) and a rerun only renders what is missing. A worker
claims a job with a compare-and-set on its heartbeat, so several gunicorn workers never run one twice.
A job hands all its missing videos to the renderer's executor at once: its process pool
(``RENDER_WORKERS`` processes) or the Dask cluster at ``RENDER_SCHEDULER``; single clips stay in the
renderer's cache, finished pairs are linked into the video folder. A cluster's batch array renders one
shard per node (:func:`render_shard`) into a shared instance folder, then one job publishes the rest.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

from flask import Flask
from sqlalchemy import case, or_, select, update
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from . import db, pipeline
from .models import Job, Participant, Study, Trial, walk_files

STALE_AFTER = timedelta(seconds=60)
HEARTBEATS_PER_STALE = 4  # a runner beats this often within the stale interval
MAX_DEFAULT_WORKERS = 8
STIMULI = "stimuli"
PREVIEW = "preview"


def clip_cache(app: Flask) -> Path:
    """The renderer's cache of single-view clips and composed pairs (a cache: deleting it only costs
    re-rendering; the served pair videos are links or copies in the video folder)."""
    return Path(app.config["DATA_DIR"]) / "clip-cache"


def video_path(app: Flask, key: str) -> Path:
    """Where the video with content key ``key`` lives."""
    return Path(app.config["VIDEO_FOLDER"]) / f"{key}.mp4"


@functools.lru_cache(maxsize=4096)
def video_seconds(path: str) -> float:
    """Length in seconds of the video at ``path`` (videos are content-addressed, so a path's length never
    changes and is measured once per process)."""
    import imageio_ffmpeg

    return float(imageio_ffmpeg.count_frames_and_secs(path)[1])


def _resolved(side: dict, people: dict[str, Participant], owner: Participant) -> dict:
    """A side of a trial with participant codes replaced by what identifies the pixels (hashes; the generic
    avatar's looks depend on whose trial it is)."""
    gait, avatar = people.get(side["gait"]), people.get(side["avatar"])
    looks = avatar.avatar if avatar else (pipeline.generic_avatar_for(owner.avatar) if side["avatar"] == "generic"
                                          else side["avatar"])
    return {"gait": gait.walk_hash if gait else side["gait"], "avatar": looks, "clip": side.get("clip", 0)}


def stimulus_size(app: Flask) -> tuple[int, int]:
    """Width and height of each side of a pair video (``STIMULUS_SIZE``, default the pipeline's)."""
    width, height = app.config.get("STIMULUS_SIZE") or pipeline.STIMULUS_SIZE
    return int(width), int(height)


def video_key(trial: Trial, study: Study, people: dict[str, Participant],
              size: tuple[int, int] = pipeline.STIMULUS_SIZE) -> str:
    """Content key of a trial's video: the same pair on the same avatar at the same size is rendered once."""
    owner = trial.participant
    content = {"left": _resolved(trial.left, people, owner), "right": _resolved(trial.right, people, owner),
               "cycles": study.cycles_per_clip, "size": list(size)}
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def create_stimuli_job(db_session: Session, study: Study) -> Job:
    """A queued job that will render every missing pair video of ``study`` (run it with `start` or `run`)."""
    job = Job(study_id=study.id, kind=STIMULI, status="queued")
    db_session.add(job)
    db_session.commit()
    return job


def create_preview_job(db_session: Session, person: Participant) -> Job:
    """A queued job that will render ``person``'s walk on their avatar beside the generic avatar (the
    section-1 pair), so the researcher sees what the stimuli will show (run it with `start` or `run`); the
    one already waiting when there is one."""
    waiting = db_session.scalar(select(Job).where(Job.participant_id == person.id, Job.kind == PREVIEW,
                                                  Job.status == "queued"))
    if waiting is not None:
        return waiting
    job = Job(study_id=person.study_id, participant_id=person.id, kind=PREVIEW, status="queued")
    db_session.add(job)
    db_session.commit()
    return job


def start(app: Flask, job_id: int) -> threading.Thread | None:
    """Have ``job_id`` run: with ``JOB_RUNNER = "worker"`` (production, ``serve``, ``demo``) it stays queued for
    the ``gaitweb worker`` process, so web workers only serve requests; with ``"thread"`` it runs in a daemon
    thread of this process."""
    if app.config.get("JOB_RUNNER") == "worker":
        return None
    thread = threading.Thread(target=run, args=(app, job_id), name=f"gaitweb-job-{job_id}", daemon=True)
    thread.start()
    return thread


def stale_after(app: Flask) -> timedelta:
    """How long a running job's heartbeat may be silent before another runner takes the job over."""
    return timedelta(seconds=float(app.config.get("JOB_STALE_AFTER_S") or STALE_AFTER.total_seconds()))


def _claimable(now: datetime, stale: timedelta):
    return or_(Job.status == "queued", (Job.status == "running") & (Job.heartbeat_at < now - stale))


def _claim(app: Flask, db_session: Session, job_id: int) -> bool:
    """Take the job if it is queued or its runner stopped beating (atomic across processes)."""
    now = datetime.now(UTC)
    claimed = db_session.execute(update(Job).where(Job.id == job_id, _claimable(now, stale_after(app)))
                                 .values(status="running", heartbeat_at=now, message=""))
    db_session.commit()
    return claimed.rowcount == 1


def pending(app: Flask) -> list[int]:
    """Ids of the jobs a runner should take: queued ones, and running ones whose runner died; previews (one
    short render each) before stimuli, then oldest first."""
    with db.new_session(app) as s:
        return list(s.scalars(select(Job.id).where(_claimable(datetime.now(UTC), stale_after(app)))
                              .order_by(case((Job.kind == PREVIEW, 0), else_=1), Job.id)))


def work(app: Flask, *, poll_s: float = 1.0, once: bool = False, stop: threading.Event | None = None) -> int:
    """The worker process's loop: run the first pending job, look again (a preview queued meanwhile goes
    next), and wait ``poll_s`` when nothing is pending, until ``stop`` is set (``once``: until nothing is
    pending). Returns how many jobs it ran."""
    stop = stop or threading.Event()
    ran = 0
    while not stop.is_set():
        ids = pending(app)
        if ids:
            run(app, ids[0])
            ran += 1
        elif once:
            break
        else:
            stop.wait(poll_s)
    return ran


def spawn_worker(instance: str | os.PathLike) -> subprocess.Popen:
    """Start ``gaitweb worker`` for ``instance`` as a child process (``serve`` and ``demo`` do)."""
    return subprocess.Popen([sys.executable, "-c", "from study.cli import main; main()", "worker", "--instance",
                             str(instance)])


class _JobRow(pipeline.RenderProgress):
    """The job's row while it renders: ``done`` of ``total`` videos (each trial's video and each single clip
    rendered on the way), a fresh heartbeat, and each trial's video key once its video exists."""

    def __init__(self, app: Flask, session: Session, job: Job, trials: list[Trial], keys: dict[int, str]):
        self.app, self.session, self.job, self.trials = app, session, job, trials
        self.by_key: dict[str, list[Trial]] = {}
        for trial in trials:
            self.by_key.setdefault(keys[trial.id], []).append(trial)

    def start(self, clips: int) -> None:
        self.job.total = len(self.trials) + clips
        self._commit()

    def clip_done(self) -> None:
        self.job.done += 1
        self._commit()

    def video_done(self, key: str, video: Path | None = None) -> None:
        """The video of ``key`` exists: publish ``video`` (a rendered file elsewhere; None when the video is
        already in place) under its final name, atomically, then point its trials at it."""
        if video is not None:
            _install(video_path(self.app, key), lambda partial: pipeline.link_or_copy(video, partial))
        for trial in self.by_key[key]:
            trial.video_key = key
        self.job.done += len(self.by_key[key])
        self._commit()

    def _commit(self) -> None:
        self.job.heartbeat_at = datetime.now(UTC)
        self.session.commit()


def _install(target: Path, write: Callable[[Path], None]) -> None:
    """Write ``target`` through ``write(partial)`` into a partial file renamed into place: a crash leaves no
    file under a video's final name."""
    partial = target.with_suffix(f".{os.getpid()}.{threading.get_ident()}.part.mp4")
    try:
        write(partial)
        partial.replace(target)
    finally:
        partial.unlink(missing_ok=True)


@contextmanager
def _heartbeat(app: Flask, job_id: int) -> Iterator[None]:
    """Beat the job's heartbeat from a side thread while the block runs (one clip can outlast STALE_AFTER
    on a loaded machine), so only a dead runner's job looks stale to `resume_stale`."""
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(stale_after(app).total_seconds() / HEARTBEATS_PER_STALE):
            try:
                with db.new_session(app) as s:
                    s.execute(update(Job).where(Job.id == job_id, Job.status == "running")
                              .values(heartbeat_at=datetime.now(UTC)))
                    s.commit()
            except SQLAlchemyError:  # a busy database costs one beat, not the heartbeat
                continue

    beater = threading.Thread(target=beat, name=f"gaitweb-job-{job_id}-heartbeat", daemon=True)
    beater.start()
    try:
        yield
    finally:
        stop.set()
        beater.join()


def render_workers(app: Flask) -> int:
    """Render processes for a job: ``RENDER_WORKERS``, else one per CPU this process may use, at most 8
    (each holds its own GL context and a few hundred MB)."""
    configured = app.config.get("RENDER_WORKERS")
    if configured:
        return max(1, int(configured))
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(usable, MAX_DEFAULT_WORKERS))


def render_context(app: Flask, study: Study) -> pipeline.RenderContext:
    """What rendering the trials of ``study`` needs (walks, avatars, cycles, size, the clip cache)."""
    people = study.participants
    return pipeline.RenderContext(walks=walk_files(people), avatars={p.code: p.avatar for p in people},
                                  cycles_per_clip=study.cycles_per_clip, clip_cache=str(clip_cache(app)),
                                  size=stimulus_size(app))


def trial_spec(trial: Trial) -> dict:
    """The spec a renderer gets for a trial: both sides, its kind and whose trial it is."""
    return {"left": trial.left, "right": trial.right, "kind": trial.kind, "owner": trial.participant.code}


def forget_video(app: Flask, db_session: Session, trial: Trial) -> None:
    """Delete a trial's video (and its cached clips) and unset it on every trial showing it, so the next
    stimuli job renders it anew."""
    study = trial.participant.study
    if app.config["STIMULUS_RENDERER"] is None:
        pipeline.forget_rendered(trial_spec(trial), render_context(app, study))
    if trial.video_key:
        video_path(app, trial.video_key).unlink(missing_ok=True)
        db_session.execute(update(Trial).where(Trial.video_key == trial.video_key).values(video_key=None))
    db_session.commit()


def preview_folder(app: Flask, participant_id: int) -> Path:
    """The folder of a participant's walk previews (withdrawal deletes it: they show the person's gait)."""
    return Path(app.config["DATA_DIR"]) / "previews" / str(participant_id)


def preview_path(app: Flask, person: Participant) -> Path:
    """Where the preview of a participant's current walk on their avatar lives (by walk hash: a new walk
    gets a new preview)."""
    return preview_folder(app, person.id) / f"{person.walk_hash}.mp4"


@dataclass(frozen=True)
class PreviewState:
    """What the study page shows of a participant's walk preview: ``state`` is "ready", "rendering" (its job
    is queued or running), "failed" (``message`` says why) or "none"; ``job_id`` is the job to poll."""

    state: str
    message: str = ""
    job_id: int | None = None


def preview_states(app: Flask, db_session: Session, study: Study) -> dict[int, PreviewState]:
    """The walk preview of every participant of ``study`` who has a walk, from the preview files and each
    one's latest preview job (one query)."""
    latest = {job.participant_id: job for job in db_session.scalars(
        select(Job).where(Job.study_id == study.id, Job.kind == PREVIEW).order_by(Job.id))}
    states = {}
    for person in study.participants:
        if not person.walk_hash:
            continue
        job = latest.get(person.id)
        if preview_path(app, person).is_file():
            states[person.id] = PreviewState("ready")
        elif job is not None and job.status in ("queued", "running"):
            states[person.id] = PreviewState("rendering", job_id=job.id)
        elif job is not None and job.status == "failed":
            states[person.id] = PreviewState("failed", job.message, job.id)
        else:
            states[person.id] = PreviewState("none")
    return states


def _render_preview(app: Flask, s: Session, job: Job) -> None:
    """Render the walk preview of the job's participant (their current walk; nothing when they have none
    any more, e.g. withdrawn, or its preview exists: previews are named by walk hash) into its place,
    through a partial file."""
    person = s.get(Participant, job.participant_id)
    if person is None or not person.walk_hash or preview_path(app, person).is_file():
        return
    target = preview_path(app, person)
    target.parent.mkdir(parents=True, exist_ok=True)
    own = {"gait": person.code, "avatar": person.code, "clip": 0}
    spec = {"left": own, "right": {**own, "avatar": "generic"}, "kind": PREVIEW, "owner": person.code}
    context = render_context(app, person.study)
    hook = app.config["STIMULUS_RENDERER"] or pipeline.render_trial
    job.total, job.done = 1, 0
    s.commit()
    _install(target, lambda partial: hook(spec, partial, context))
    s.refresh(person)
    if not person.walk_hash:  # withdrawn while it rendered: their gait is not kept
        shutil.rmtree(target.parent, ignore_errors=True)
    job.done = 1


def _render_inputs(app: Flask, s: Session, study: Study) -> tuple[pipeline.RenderContext, list[Trial], dict[int, str]]:
    """What rendering ``study``'s videos needs: the render context, its trials and each trial's video key."""
    people = {p.code: p for p in study.participants}
    trials = [t for t in s.scalars(select(Trial).join(Participant, Trial.participant_id == Participant.id)
                                   .where(Participant.study_id == study.id).order_by(Trial.id))
              if not t.about_withdrawn]  # a withdrawn gait is never rendered again
    context = render_context(app, study)
    return context, trials, {trial.id: video_key(trial, study, people, context.size) for trial in trials}


def _specs(trials: list[Trial], keys: dict[int, str]) -> dict[str, dict]:
    """Video key → trial spec (what its two sides show)."""
    return {keys[t.id]: trial_spec(t) for t in trials}


class _Published(pipeline.RenderProgress):
    """A shard run's progress: each finished video is published into the video folder (no job row)."""

    def __init__(self, app: Flask):
        self.app, self.published = app, 0

    def video_done(self, key: str, video: Path) -> None:
        _install(video_path(self.app, key), lambda partial: pipeline.link_or_copy(video, partial))
        self.published += 1


def render_shard(app: Flask, study_id: int, shard: tuple[int, int]) -> tuple[int, int]:
    """Render this node's part (``shard=(K, N)``, the renderer's partition) of the study's missing videos into
    the shared clip cache, publishing every video that exists by then, through the configured executor
    (``RENDER_SCHEDULER`` or local processes). No job row: once every shard is done, one ``run`` (the
    dashboard's job, or ``generate-stimuli`` without ``--shard``) finds the videos and points the trials at
    them. Returns (videos published now, videos still missing: other shards' part)."""
    with db.new_session(app) as s:
        context, trials, keys = _render_inputs(app, s, s.get(Study, study_id))
        specs = _specs(trials, keys)
    published = _Published(app)  # every trial, published or not: each node must cut the same partition
    pipeline.render_videos(specs, context, workers=render_workers(app), progress=published,
                           scheduler=app.config.get("RENDER_SCHEDULER"), shard=shard)
    return published.published, sum(not video_path(app, key).exists() for key in specs)


def _render_stimuli(app: Flask, s: Session, job: Job) -> None:
    """Render every missing video of the job's study (see `run`)."""
    hook = app.config["STIMULUS_RENDERER"]
    context, trials, keys = _render_inputs(app, s, s.get(Study, job.study_id))
    row = _JobRow(app, s, job, list(trials), keys)
    job.total, job.done = len(trials), 0
    s.commit()
    missing = {key: spec for key, spec in _specs(trials, keys).items() if not video_path(app, key).exists()}
    for key in row.by_key.keys() - missing.keys():
        row.video_done(key)
    if hook is None:
        pipeline.render_videos(missing, context, workers=render_workers(app), progress=row,
                               scheduler=app.config.get("RENDER_SCHEDULER"))
    else:
        for key, spec in missing.items():
            _install(video_path(app, key), lambda partial, spec=spec: hook(spec, partial, context))
            row.video_done(key)


RENDERERS: dict[str, Callable[[Flask, Session, Job], None]] = {STIMULI: _render_stimuli, PREVIEW: _render_preview}


def run(app: Flask, job_id: int) -> None:
    """Run the job (if no other runner holds it); progress and errors go to the job row.

    A stimuli job renders every missing video of its study: with the real renderer all of them go to the
    renderer's process pool at once (each clip rendered once, pairs composed from cached clips, each video
    published as it completes); a ``STIMULUS_RENDERER`` hook (tests, other renderers) is called once per
    missing video instead. A preview job renders one participant's walk preview."""
    with db.new_session(app) as s:
        if not _claim(app, s, job_id):
            return
        job = s.get(Job, job_id)
        try:
            with _heartbeat(app, job_id):
                RENDERERS[job.kind](app, s, job)
            job.status = "done"
        except Exception as err:  # noqa: BLE001 — any failure must reach the researcher's page
            s.rollback()
            job = s.get(Job, job_id)
            job.status, job.message = "failed", f"{type(err).__name__}: {err}"
        s.commit()


def resume_stale(app: Flask) -> list[threading.Thread]:
    """After a restart of a thread-running app: start the jobs that were queued or whose runner died."""
    return [start(app, job_id) for job_id in pending(app)]
