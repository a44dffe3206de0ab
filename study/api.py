"""The small JSON API: participants' answers, playback events and finishing; researchers' job progress.

Answers are saved at once and idempotently: one row per (participant, trial, question); the same
idempotency key again is acknowledged without a write; a changed value updates the row and writes an
audit row. Anything out of range or for a trial not assigned to this participant is a 400 and nothing
is stored.
"""

from __future__ import annotations

import re
from datetime import UTC, datetime

from flask import Blueprint, abort, jsonify, request, session
from flask_login import login_required
from sqlalchemy import func, insert, select, update
from sqlalchemy.dialects import postgresql, sqlite

from . import db, exports
from .models import Job, Participant, Response, ResponseAudit, Study, Trial, TrialEvent, questions_of
from .participant import completion_redirect, current, may_take_part, next_step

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


ANSWERING = (Participant.id, Participant.consent, Participant.reported_gender, Participant.instructions_at,
             Participant.finished_at, Participant.withdrawn_at, Participant.excluded, Participant.started_at)
RESPONSE_KEY = ("participant_id", "trial_id", "question")


def _insert(dialect: str):
    """INSERT … ON CONFLICT DO NOTHING for the database in use (SQLite and PostgreSQL both have it)."""
    return postgresql.insert if dialect == "postgresql" else sqlite.insert


@api.post("/answers")
def save_answer():
    """Save one answer: ``{trial_id, question, value, idempotency_key, response_time_ms}``.

    The hot path of the survey, so it runs a handful of Core statements in one short transaction: read
    the participant's state and the trial, insert-or-nothing on the unique key, and only when a row was
    there already compare keys and values (update + audit row on a change).
    """
    s = db.session()
    connection = s.connection()  # Core all the way: no ORM identity map for a few rows
    participant_id = session.get("participant_id")
    person = connection.execute(select(*ANSWERING).where(Participant.id == participant_id)).first() if participant_id else None
    if not may_take_part(person):
        abort(404)
    if next_step(person) != ".trial":
        return bad_request("answers are accepted only during the trials")
    data = _payload()
    trial_id = data.get("trial_id")
    trial = None
    if isinstance(trial_id, int) and not isinstance(trial_id, bool):
        trial = connection.execute(select(Trial.id, Trial.kind).where(Trial.id == trial_id,
                                                             Trial.participant_id == person.id)).first()
    if trial is None:
        return bad_request("trial_id is not a trial assigned to you")
    questions = questions_of(trial.kind)
    question, value, key = data.get("question"), data.get("value"), data.get("idempotency_key")
    if question not in questions:
        return bad_request(f"question must be one of {', '.join(questions)} for this trial")
    allowed = CHOICES.get(question, LIKERT)
    if not isinstance(value, int) or isinstance(value, bool) or value not in allowed:
        return bad_request(f"value must be an integer from {allowed[0]} to {allowed[-1]}")
    if not isinstance(key, str) or not IDEMPOTENCY_KEY.fullmatch(key):
        return bad_request("idempotency_key must be 8–64 letters, digits, '-' or '_'")
    elapsed = data.get("response_time_ms")
    if elapsed is not None and (not isinstance(elapsed, int | float) or isinstance(elapsed, bool)
                                or not 0 <= elapsed < 86_400_000):
        return bad_request("response_time_ms must be a number of milliseconds")
    elapsed = None if elapsed is None else int(elapsed)

    now = datetime.now(UTC)
    where = (Response.participant_id == person.id, Response.trial_id == trial.id, Response.question == question)
    inserted = connection.execute(
        _insert(connection.dialect.name)(Response)
        .values(participant_id=person.id, trial_id=trial.id, question=question, value=value, idempotency_key=key,
                response_time_ms=elapsed, created_at=now, updated_at=now)
        .on_conflict_do_nothing(index_elements=RESPONSE_KEY)).rowcount == 1
    if inserted and person.started_at is None:
        connection.execute(update(Participant).where(Participant.id == person.id, Participant.started_at.is_(None))
                  .values(started_at=now))
    if not inserted:
        existing = connection.execute(select(Response.value, Response.idempotency_key).where(*where).with_for_update()).one()
        if existing.idempotency_key != key:  # a new answer, not a retry of the saved one
            if existing.value != value:
                connection.execute(insert(ResponseAudit).values(participant_id=person.id, trial_id=trial.id, question=question,
                                                       old_value=existing.value, new_value=value,
                                                       idempotency_key=key, at=now))
            changes = {"value": value, "idempotency_key": key, "updated_at": now}
            if elapsed is not None:
                changes["response_time_ms"] = elapsed
            connection.execute(update(Response).where(*where).values(**changes))
        else:
            value = existing.value
    s.commit()
    return jsonify(saved=True, trial_id=trial.id, question=question, value=value)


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


@api.get("/studies/<int:study_id>/progress")
@login_required
def study_progress(study_id: int):
    """Live progress of a study, polled by the researcher's study page."""
    study = db.session().get(Study, study_id)
    if study is None:
        abort(404)
    return jsonify(exports.progress(db.session(), study))


@api.get("/jobs/<int:job_id>")
@login_required
def job_progress(job_id: int):
    """Progress of a background job, polled by the researcher's study page."""
    job = db.session().get(Job, job_id)
    if job is None:
        abort(404)
    return jsonify(id=job.id, status=job.status, done=job.done, total=job.total, message=job.message)
