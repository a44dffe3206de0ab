"""Participant pages: invitation link → consent → demographics → instructions → trials → completion.

The invitation token is exchanged for a session cookie on the first visit and the browser is sent to a
clean URL, so the token is not left in the history or in a Referer. Where a participant is in the survey
is derived from the database alone, so they resume exactly where they stopped, from any device.
"""

from __future__ import annotations

import shutil
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import quote

from flask import (
    Blueprint,
    abort,
    current_app,
    redirect,
    render_template,
    request,
    send_file,
    session,
    url_for,
)
from sqlalchemy import delete, or_, select, update

from . import db, jobs
from .models import Participant, Response, ResponseAudit, Study, Trial, TrialEvent
from .pipeline import LIKERT_LABELS
from .security import token_hash

participant = Blueprint("participant", __name__)

GENDERS = ("female", "male", "non-binary", "prefer not to say")
PLATFORM_PARAMETERS = {  # platform → (participant id parameter, other parameters kept with the session)
    "prolific": ("PROLIFIC_PID", ("STUDY_ID", "SESSION_ID")),
    "mturk": ("workerId", ("assignmentId", "hitId")),
    "sona": ("id", ()),
}


def may_take_part(person) -> bool:
    """Whether a participant (model or row with the same fields) can still use the survey."""
    return person is not None and person.withdrawn_at is None and not person.excluded and person.consent is not False


def current() -> Participant:
    """The participant of this session; 404 when there is none or they can no longer take part."""
    participant_id = session.get("participant_id")
    person = db.session().get(Participant, participant_id) if participant_id else None
    if not may_take_part(person):
        abort(404)
    return person


def _enter(person: Participant | None):
    if not may_take_part(person):
        abort(404)
    session.clear()
    session.permanent = True
    session["participant_id"] = person.id
    return redirect(url_for(".home"))


@participant.get("/<string(minlength=20):token>")
def invitation(token: str):
    """Exchange an invitation token for a session and redirect to the clean survey URL."""
    person = db.session().scalar(select(Participant).where(Participant.token_hash == token_hash(token)))
    return _enter(person)


@participant.get("/enter/<int:study_id>/<platform>")
def platform_entry(study_id: int, platform: str):
    """Entry from a recruitment platform (Prolific, MTurk, SONA): the platform's id names the participant."""
    if platform not in PLATFORM_PARAMETERS:
        abort(404)
    id_parameter, kept = PLATFORM_PARAMETERS[platform]
    platform_id = request.args.get(id_parameter, "").strip()
    if not platform_id:
        abort(404)
    s = db.session()
    person = s.scalar(select(Participant).where(Participant.study_id == study_id,
                                                Participant.platform_id == platform_id))
    if person is not None:
        person.platform_session = {"platform": platform, **{k: request.args.get(k, "") for k in kept}}
        s.commit()
    return _enter(person)


def next_step(person) -> str:
    """The endpoint where this participant (model or row with the same fields) continues."""
    if person.finished_at is not None:
        return ".complete"
    if person.consent is None:
        return ".consent"
    if person.reported_gender is None:
        return ".demographics"
    if person.instructions_at is None:
        return ".instructions"
    return ".trial"


@participant.get("/")
def home():
    return redirect(url_for(next_step(current())))


@participant.route("/consent", methods=["GET", "POST"])
def consent():
    person = current()
    if person.consent is not None:
        return redirect(url_for(next_step(person)))
    if request.method == "POST":
        choice = request.form.get("consent")
        if choice not in ("agree", "decline"):
            return render_template("participant/consent.html", study=person.study,
                                   error="Please choose whether you agree to take part."), 400
        s = db.session()
        person.consent, person.consent_at = choice == "agree", datetime.now(UTC)
        s.commit()
        if not person.consent:
            session.clear()
            return render_template("participant/declined.html")
        return redirect(url_for(".demographics"))
    return render_template("participant/consent.html", study=person.study)


@participant.route("/demographics", methods=["GET", "POST"])
def demographics():
    person = current()
    if person.reported_gender is not None or person.consent is not True:
        return redirect(url_for(next_step(person)))
    if request.method == "POST":
        gender, age_text = request.form.get("gender", ""), request.form.get("age", "").strip()
        errors = {}
        if gender not in GENDERS:
            errors["gender"] = "Please choose one of the options."
        if not age_text.isdigit() or not 18 <= int(age_text) <= 120:
            errors["age"] = "Please give your age in years (18 to 120)."
        if errors:
            return render_template("participant/demographics.html", genders=GENDERS, errors=errors,
                                   form=request.form), 400
        person.reported_gender, person.reported_age = gender, int(age_text)
        db.session().commit()
        return redirect(url_for(".instructions"))
    return render_template("participant/demographics.html", genders=GENDERS, errors={}, form={})


@participant.route("/instructions", methods=["GET", "POST"])
def instructions():
    person = current()
    if next_step(person) != ".instructions":
        return redirect(url_for(next_step(person)))
    if request.method == "POST":
        person.instructions_at = datetime.now(UTC)
        db.session().commit()
        return redirect(url_for(".trial"))
    n_choice = sum(t.kind == "2afc" for t in person.trials)
    return render_template("participant/instructions.html", study=person.study, n_trials=len(person.trials),
                           n_choice=n_choice, n_pairs=len(person.trials) - n_choice)


def answered_questions(person: Participant) -> dict[int, dict[str, int]]:
    """trial id → {question: value} of this participant's saved answers."""
    rows = db.session().execute(select(Response.trial_id, Response.question, Response.value)
                                .where(Response.participant_id == person.id))
    answers: dict[int, dict[str, int]] = {}
    for trial_id, question, value in rows:
        answers.setdefault(trial_id, {})[question] = value
    return answers


def first_unanswered(trials: list[Trial], answers: dict[int, dict[str, int]]) -> int | None:
    """Index of the first trial with a question left, or None when all are answered (a trial about a
    withdrawn gait, kept for the answers it has, asks nothing more)."""
    return next((n for n, t in enumerate(trials) if t.open_questions(answers.get(t.id, {}))), None)


@participant.get("/trial")
def trial():
    """One trial page; ``?position=n`` revisits the n-th trial (from 0; changing an answer is audited).

    Trials are counted in the participant's order as it stands (a withdrawn participant's pairs are gone).
    """
    person = current()
    if next_step(person) != ".trial":
        return redirect(url_for(next_step(person)))
    trials = person.trials
    if not trials:
        return render_template("participant/not_ready.html"), 503
    answers = answered_questions(person)
    resume = first_unanswered(trials, answers)
    wanted = request.args.get("position", type=int)
    if wanted is not None and not 0 <= wanted < len(trials):
        abort(404)
    index = resume if wanted is None or resume is not None and wanted > resume else wanted
    if index is None:
        return render_template("participant/finish.html", n_trials=len(trials))
    shown = trials[index]
    return render_template("participant/trial.html", trial=shown, index=index, n_trials=len(trials),
                           answers=answers.get(shown.id, {}), labels=LIKERT_LABELS,
                           questions={q: person.study.question_text(q) for q in shown.questions},
                           last=index == len(trials) - 1)


@participant.get("/video/<int:trial_id>")
def video(trial_id: int):
    """A trial's pair video, only to the participant it was made for (404 otherwise); range requests."""
    person = current()
    shown = db.session().get(Trial, trial_id)
    if shown is None or shown.participant_id != person.id or not shown.video_key:
        abort(404)
    path = jobs.video_path(current_app, shown.video_key)
    if not path.is_file():
        abort(404)
    return send_file(path, mimetype="video/mp4", conditional=True, etag=shown.video_key, max_age=None)


@participant.get("/complete")
def complete():
    person = current()
    if person.finished_at is None:
        return redirect(url_for(next_step(person)))
    study: Study = person.study
    return render_template("participant/complete.html", study=study,
                           redirect_url=completion_redirect(study, person))


def completion_redirect(study: Study, person: Participant) -> str:
    """The study's completion URL with ``{code}`` and platform fields filled in, each URL-encoded (they
    come from the platform's query string and must not add parameters or a fragment); "" when none."""
    if not study.completion_url:
        return ""
    fields = {name: quote(str(value), safe="") for name, value in
              {"code": study.completion_code, "participant": person.platform_id or person.code,
               **(person.platform_session or {})}.items()}
    try:
        return study.completion_url.format(**fields)
    except (KeyError, IndexError, ValueError):
        return study.completion_url


@participant.get("/withdraw")
def withdraw_confirm():
    """What withdrawing means, and the one button that does it (a step of its own: no stray keypress on
    the trial page deletes anything)."""
    current()
    return render_template("participant/withdraw.html")


@participant.post("/withdraw")
def withdraw():
    """The participant withdraws (only with the confirmation page's ``confirm=yes``): see
    `withdraw_participant`."""
    person = current()
    if request.form.get("confirm") != "yes":
        return render_template("participant/withdraw.html"), 400
    withdraw_participant(person)
    session.clear()
    return render_template("participant/withdrawn.html")


def withdraw_participant(person: Participant) -> None:
    """Delete everything of a participant: their answers, audit rows, events and trials, the trials about
    their gait that nobody has answered yet (no one is asked about them any more), the pair videos that
    showed their gait, their walk previews and their walk file; the invitation stops working. Answers that other participants
    already gave about their gait are theirs: they are kept, marked by the withdrawn reference, and left
    out of exports and analysis by default. What remains of the person is the row saying they withdrew."""
    s = db.session()
    about = select(Trial.id).where(Trial.other_id == person.id)
    answered_about = set(s.scalars(select(Response.trial_id).distinct().where(Response.trial_id.in_(about))))
    doomed = select(Trial.id).where(or_(Trial.participant_id == person.id, Trial.other_id == person.id),
                                    Trial.id.not_in(answered_about))
    shown = select(Trial.id).where(or_(Trial.participant_id == person.id, Trial.other_id == person.id))
    keys = set(s.scalars(select(Trial.video_key).where(Trial.id.in_(shown), Trial.video_key.is_not(None))))
    for table in (Response, ResponseAudit, TrialEvent):
        s.execute(delete(table).where(or_(table.participant_id == person.id, table.trial_id.in_(doomed))))
    s.execute(delete(Trial).where(Trial.id.in_(doomed)))
    s.execute(update(Trial).where(Trial.id.in_(answered_about)).values(video_key=None))  # its video is deleted
    still_shown = set(s.scalars(select(Trial.video_key).where(Trial.video_key.in_(keys))))
    walk = Path(person.walk_path) if person.walk_path else None
    report = person.walk_report or {}
    from_video = [Path(report[k]) for k in ("video", "avatar_preview") if report.get(k)]  # kept upload, preview
    person.withdrawn_at = datetime.now(UTC)
    person.token_hash = person.walk_path = person.walk_hash = person.walk_report = None
    s.commit()
    for key in keys - still_shown:
        jobs.video_path(current_app, key).unlink(missing_ok=True)
    shutil.rmtree(jobs.clip_cache(current_app), ignore_errors=True)  # single clips of their gait, among others
    shutil.rmtree(jobs.preview_folder(current_app, person.id), ignore_errors=True)  # their walk on their avatar
    for path in [walk, *from_video] if walk is not None else from_video:
        path.unlink(missing_ok=True)
