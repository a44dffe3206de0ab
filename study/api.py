"""The small JSON API: participants' answers, playback events and finishing; researchers' job progress.

Answers are saved at once and idempotently: one row per (participant, trial, question); the same
idempotency key again is acknowledged without a write; a changed value updates the row and writes an
audit row. Anything out of range or for a trial not assigned to this participant is a 400 and nothing
is stored.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime

from flask import Blueprint, abort, jsonify, request
from flask_login import login_required
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from . import db
from .models import Job, Response, ResponseAudit, Trial, TrialEvent
from .participant import completion_redirect, current, next_step

api = Blueprint("api", __name__)

IDEMPOTENCY_KEY = re.compile(r"[A-Za-z0-9_-]{8,64}")
CHOICES = {"choice": (1, 2)}  # 1 = left, 2 = right
LIKERT = tuple(range(1, 8))
EVENTS = ("played", "replay", "error", "stalled")


def bad_request(message: str):
    return jsonify(error="bad request", message=message), 400


def _payload() -> dict:
    data = request.get_json(silent=True)
    if not isinstance(data, dict):
        abort(400, "expected a JSON object")
    return data


def _assigned_trial(person, data: dict) -> Trial | None:
    trial_id = data.get("trial_id")
    if not isinstance(trial_id, int) or isinstance(trial_id, bool):
        return None
    trial = db.session().get(Trial, trial_id)
    return trial if trial is not None and trial.participant_id == person.id else None


@api.post("/answers")
def save_answer():
    """Save one answer: ``{trial_id, question, value, idempotency_key, response_time_ms}``."""
    person = current()
    if next_step(person) != ".trial":
        return bad_request("answers are accepted only during the trials")
    data = _payload()
    trial = _assigned_trial(person, data)
    if trial is None:
        return bad_request("trial_id is not a trial assigned to you")
    question, value, key = data.get("question"), data.get("value"), data.get("idempotency_key")
    if question not in trial.questions:
        return bad_request(f"question must be one of {', '.join(trial.questions)} for this trial")
    allowed = CHOICES.get(question, LIKERT)
    if not isinstance(value, int) or isinstance(value, bool) or value not in allowed:
        return bad_request(f"value must be an integer from {allowed[0]} to {allowed[-1]}")
    if not isinstance(key, str) or not IDEMPOTENCY_KEY.fullmatch(key):
        return bad_request("idempotency_key must be 8–64 letters, digits, '-' or '_'")
    elapsed = data.get("response_time_ms")
    if elapsed is not None and (not isinstance(elapsed, int | float) or isinstance(elapsed, bool)
                                or not 0 <= elapsed < 86_400_000):
        return bad_request("response_time_ms must be a number of milliseconds")

    s = db.session()
    now = datetime.now(UTC)
    where = (Response.participant_id == person.id, Response.trial_id == trial.id, Response.question == question)
    row = s.scalar(select(Response).where(*where))
    if row is None:
        s.add(Response(participant_id=person.id, trial_id=trial.id, question=question, value=value,
                       idempotency_key=key, response_time_ms=None if elapsed is None else int(elapsed),
                       created_at=now, updated_at=now))
        if person.started_at is None:
            person.started_at = now
        try:
            s.commit()
        except IntegrityError:  # the same answer raced in from a retry: the first one stands
            s.rollback()
            row = s.scalar(select(Response).where(*where))
    if row is not None and row.idempotency_key != key:
        if row.value != value:
            s.add(ResponseAudit(participant_id=person.id, trial_id=trial.id, question=question,
                                old_value=row.value, new_value=value, idempotency_key=key, at=now))
        row.value, row.idempotency_key, row.updated_at = value, key, now
        if elapsed is not None:
            row.response_time_ms = int(elapsed)
        s.commit()
    return jsonify(saved=True, trial_id=trial.id, question=question, value=value if row is None else row.value)


@api.post("/events")
def playback_event():
    """Record a playback event of a trial's video (played through, replay, error)."""
    person = current()
    data = _payload()
    trial = _assigned_trial(person, data)
    if trial is None:
        return bad_request("trial_id is not a trial assigned to you")
    if data.get("event") not in EVENTS:
        return bad_request(f"event must be one of {', '.join(EVENTS)}")
    s = db.session()
    s.add(TrialEvent(participant_id=person.id, trial_id=trial.id, event=data["event"],
                     detail=str(data.get("detail", ""))[:200]))
    s.commit()
    return jsonify(saved=True)


@api.post("/finish")
def finish():
    """Mark the participant finished once every question of every trial has a saved answer."""
    person = current()
    s = db.session()
    if person.finished_at is None:
        if next_step(person) != ".trial":
            return bad_request("the survey is not at its trials")
        needed = sum(len(t.questions) for t in person.trials)
        saved = s.scalar(select(func.count()).select_from(Response).where(Response.participant_id == person.id))
        if not person.trials or saved < needed:
            return bad_request(f"{needed - saved} answer(s) still missing")
        person.finished_at = datetime.now(UTC)
        s.commit()
    return jsonify(finished=True, completion_code=person.study.completion_code,
                   redirect=completion_redirect(person.study, person))


@api.get("/jobs/<int:job_id>")
@login_required
def job_progress(job_id: int):
    """Progress of a background job, polled by the researcher's study page."""
    job = db.session().get(Job, job_id)
    if job is None:
        abort(404)
    return jsonify(id=job.id, status=job.status, done=job.done, total=job.total, message=job.message)
