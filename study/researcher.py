"""Researcher pages (login required): studies, participants, walks, stimuli, invitations, exports, models."""

from __future__ import annotations

import io
import json
import tempfile
import unicodedata
from pathlib import Path
from urllib.parse import quote

from flask import (
    Blueprint,
    Response,
    abort,
    current_app,
    flash,
    redirect,
    render_template,
    request,
    send_file,
    url_for,
)
from flask_login import current_user, login_required, login_user, logout_user
from sqlalchemy import func, select
from werkzeug.security import check_password_hash

from motion.errors import GaitwebError

from . import db, exports, jobs, operations, pipeline
from .models import DEFAULT_QUESTIONS, Job, ModelCard, Participant, Researcher, Study, Trial, walk_files
from .participant import withdraw_participant
from .plan import CONDITIONS
from .security import account_name, clear_login_failures, login_key, login_wait, record_login_failure

researcher = Blueprint("researcher", __name__)
GAITWEB_FORMATS = {"csv": "text/csv", "json": "application/json", "graphml": "application/xml"}


@researcher.route("/login", methods=["GET", "POST"])
def login():
    if request.method != "POST":  # GET, and HEAD (which must not log anyone in)
        return render_template("researcher/login.html")
    username, password = account_name(request.form.get("username", "")), request.form.get("password", "")
    s = db.session()
    key = login_key(username)
    wait = login_wait(s, key)
    if wait:
        page = render_template("researcher/login.html",
                               error=f"Too many failed attempts; try again in {wait} seconds.")
        return page, 429, {"Retry-After": str(wait)}
    account = s.scalar(select(Researcher).where(Researcher.username == username))
    if account is None or not check_password_hash(account.password_hash, password):
        record_login_failure(s, key)
        return render_template("researcher/login.html", error="Wrong username or password."), 401
    clear_login_failures(s, key)
    login_user(account)
    return redirect(url_for(".dashboard"))


@researcher.post("/logout")
@login_required
def logout():
    """Log out everywhere: the session version moves on, so no cookie issued before works again."""
    current_user.session_version += 1
    db.session().commit()
    logout_user()
    return redirect(url_for(".login"))


@researcher.get("/")
@login_required
def dashboard():
    return render_template("researcher/dashboard.html", studies=_studies(), conditions=CONDITIONS,
                           questions=DEFAULT_QUESTIONS, user=current_user)


def _studies() -> list[tuple[Study, int]]:
    """Every study, newest first, with its participant count (counted by the database, none loaded)."""
    counts = (select(Participant.study_id, func.count().label("n")).group_by(Participant.study_id).subquery())
    return db.session().execute(select(Study, func.coalesce(counts.c.n, 0))
                                .outerjoin(counts, counts.c.study_id == Study.id)
                                .order_by(Study.created_at.desc())).all()


@researcher.post("/studies")
@login_required
def create_study():
    s = db.session()
    try:
        settings = request.form.to_dict()
        settings["same_gender"] = "same_gender" in request.form  # an unticked box sends nothing
        study = operations.create_study(s, settings)
    except GaitwebError as err:
        s.rollback()
        return render_template("researcher/dashboard.html", studies=_studies(), conditions=CONDITIONS,
                               questions=DEFAULT_QUESTIONS, error=str(err), form=request.form, user=current_user), 400
    return redirect(url_for(".study_page", study_id=study.id))


def _study(study_id: int) -> Study:
    return db.get_or_404(Study, study_id)


def _participant(study: Study, participant_id: int) -> Participant:
    person = db.session().get(Participant, participant_id)
    if person is None or person.study_id != study.id:
        abort(404)
    return person


@researcher.get("/studies/<int:study_id>")
@login_required
def study_page(study_id: int, **extra):
    study = _study(study_id)
    s = db.session()
    job = s.scalar(select(Job).where(Job.study_id == study.id, Job.kind == jobs.STIMULI).order_by(Job.id.desc()))
    cards = s.scalars(select(ModelCard).where(ModelCard.study_id == study.id).order_by(ModelCard.id.desc())).all()
    return render_template("researcher/study.html", study=study, job=job, cards=cards,
                           progress=exports.progress(s, study), demographics=exports.demographics(study),
                           previews=jobs.preview_states(current_app, s, study),
                           platform_urls=operations.platform_urls(study, request.host_url), **extra)


@researcher.post("/studies/<int:study_id>/participants")
@login_required
def import_participants(study_id: int):
    study = _study(study_id)
    upload = request.files.get("csv")
    if upload is None or not upload.filename:
        return study_page_error(study_id, ["Choose a participants CSV file."])
    try:
        text = upload.read().decode("utf-8-sig")
    except UnicodeDecodeError:
        return study_page_error(study_id, [f"{upload.filename}: not UTF-8 text"])
    s = db.session()
    try:
        added = operations.import_participants(s, study, text, upload.filename)
    except operations.ParticipantImportError as err:
        s.rollback()
        return study_page_error(study_id, err.errors, title=f"{upload.filename}: nothing imported")
    except GaitwebError as err:
        s.rollback()
        return study_page_error(study_id, [str(err)])
    flash(f"Imported {added} participant(s).")
    return redirect(url_for(".study_page", study_id=study_id))


SHOWN_ERRORS, SHOWN_ERROR_CHARS = 50, 300


def study_page_error(study_id: int, errors: list[str], title: str = "Not done"):
    """The study page again, with the problems listed (the first ``SHOWN_ERRORS``, each cut to
    ``SHOWN_ERROR_CHARS``, so a hostile file cannot make a huge page); status 400."""
    shown = [e if len(e) <= SHOWN_ERROR_CHARS else e[:SHOWN_ERROR_CHARS] + "…" for e in errors[:SHOWN_ERRORS]]
    if len(errors) > SHOWN_ERRORS:
        shown.append(f"… and {len(errors) - SHOWN_ERRORS} more")
    return study_page(study_id, errors=shown, error_title=title), 400


@researcher.post("/studies/<int:study_id>/participants/<int:participant_id>/walk")
@login_required
def upload_walk(study_id: int, participant_id: int):
    """Upload and check a walk at once: cycles found and warnings, or the reason it is refused."""
    study = _study(study_id)
    person = _participant(study, participant_id)
    walk = request.files.get("walk")
    if walk is None or not walk.filename:
        return study_page_error(study_id, ["Choose a walk file (BVH, AMC with its ASF, a Kinect export or a video)."])
    s = db.session()
    with operations.temporary_folder() as scratch:
        path = operations.save_upload(walk, Path(scratch))
        asf_upload = request.files.get("asf")
        asf = operations.save_upload(asf_upload, Path(scratch)) if asf_upload and asf_upload.filename else None
        try:
            report = operations.attach_walk(s, person, path, Path(current_app.config["DATA_DIR"]), asf,
                                            keep_video=bool(request.form.get("keep_video")))
        except GaitwebError as err:
            s.rollback()
            return render_template("researcher/walk_report.html", study=study, person=person,
                                   refused=str(err)), 400
    _queue_walk_preview(person)
    return render_template("researcher/walk_report.html", study=study, person=person, report=report)


def _queue_walk_preview(person: Participant) -> None:
    """Queue the render of ``person``'s walk preview for the worker (the request never renders)."""
    jobs.start(current_app._get_current_object(), jobs.create_preview_job(db.session(), person).id)


@researcher.post("/studies/<int:study_id>/participants/<int:participant_id>/exclude")
@login_required
def exclude(study_id: int, participant_id: int):
    person = _participant(_study(study_id), participant_id)
    operations.exclude(db.session(), person, request.form.get("reason", ""))
    flash(f"Participant {person.code} excluded.")
    return redirect(url_for(".study_page", study_id=study_id))


@researcher.post("/studies/<int:study_id>/participants/<int:participant_id>/withdraw")
@login_required
def withdraw(study_id: int, participant_id: int):
    person = _participant(_study(study_id), participant_id)
    withdraw_participant(person)
    flash(f"Participant {person.code} withdrawn: their answers and walk are deleted; other participants' "
          "answers about their gait are kept but left out of exports and analysis.")
    return redirect(url_for(".study_page", study_id=study_id))


@researcher.post("/studies/<int:study_id>/stimuli")
@login_required
def generate_stimuli(study_id: int):
    """Plan the trials (once) and start rendering their videos in the background."""
    study = _study(study_id)
    s = db.session()
    try:
        operations.plan(s, study)
    except GaitwebError as err:
        s.rollback()
        return study_page_error(study_id, [str(err)])
    job = jobs.create_stimuli_job(s, study)
    jobs.start(current_app._get_current_object(), job.id)
    return redirect(url_for(".study_page", study_id=study_id))


def _trial(study: Study, trial_id: int) -> Trial:
    trial = db.session().get(Trial, trial_id)
    if trial is None or trial.participant.study_id != study.id:
        abort(404)
    return trial


@researcher.get("/studies/<int:study_id>/trials/<int:trial_id>/video")
@login_required
def trial_video(study_id: int, trial_id: int):
    """A stimulus, for the researcher's preview (range requests, like the participant's)."""
    trial = _trial(_study(study_id), trial_id)
    path = jobs.video_path(current_app, trial.video_key) if trial.video_key else None
    if path is None or not path.is_file():
        abort(404)
    return send_file(path, mimetype="video/mp4", conditional=True, etag=trial.video_key, max_age=None)


@researcher.post("/studies/<int:study_id>/trials/<int:trial_id>/rerender")
@login_required
def rerender(study_id: int, trial_id: int):
    """Render one stimulus anew (e.g. after a look at its preview) in a background job."""
    study = _study(study_id)
    s = db.session()
    trial = _trial(study, trial_id)
    if trial.about_withdrawn:
        return study_page_error(study_id, ["That stimulus shows the gait of a participant who withdrew."])
    jobs.forget_video(current_app, s, trial)
    job = jobs.create_stimuli_job(s, study)
    jobs.start(current_app._get_current_object(), job.id)
    flash("Re-rendering that stimulus.")
    return redirect(url_for(".study_page", study_id=study_id) + "#stimuli")


@researcher.post("/studies/<int:study_id>/participants/<int:participant_id>/preview")
@login_required
def render_walk_preview(study_id: int, participant_id: int):
    """Render (again) the preview of a participant's walk on their avatar."""
    person = _participant(_study(study_id), participant_id)
    if person.walk_hash:
        _queue_walk_preview(person)
    return redirect(url_for(".study_page", study_id=study_id))


@researcher.get("/studies/<int:study_id>/participants/<int:participant_id>/preview.mp4")
@login_required
def walk_preview(study_id: int, participant_id: int):
    """The participant's walk on their avatar beside the generic one, rendered after the upload."""
    person = _participant(_study(study_id), participant_id)
    path = jobs.preview_path(current_app, person) if person.walk_hash else None
    if path is None or not path.is_file():
        abort(404)
    return send_file(path, mimetype="video/mp4", conditional=True, max_age=None)


@researcher.get("/studies/<int:study_id>/gaitweb.png")
@login_required
def gaitweb_picture(study_id: int):
    """The gait-web drawn by the analysis wing (404 until there are section-2 answers)."""
    try:
        png = pipeline.gaitweb_png(exports.study_gaitweb(db.session(), _study(study_id)))
    except GaitwebError:
        abort(404)
    return Response(png, mimetype="image/png")


@researcher.post("/studies/<int:study_id>/invitations.csv")
@login_required
def invitations(study_id: int):
    study = _study(study_id)
    s = db.session()
    rows = operations.issue_invitations(s, study, request.host_url,
                                        reissue_started=request.form.get("reissue_started") == "on", commit=False)
    response = csv_download(rows, ["code", "url"], f"{study.name}-invitations.csv")
    s.commit()  # the new tokens replace the old ones only together with the response that carries them
    return response


def attachment(body: str | bytes, mimetype: str, filename: str) -> Response:
    """A download named ``filename`` (kept out of caches, like every researcher page). A name outside
    ASCII (a study called "步态") goes in RFC 5987's ``filename*`` with an ASCII ``filename`` beside it,
    as werkzeug's ``send_file`` does: a header must be Latin-1."""
    response = Response(body, mimetype=mimetype)
    try:
        filename.encode("ascii")
        names = {"filename": filename}
    except UnicodeEncodeError:
        fallback = unicodedata.normalize("NFKD", filename).encode("ascii", "ignore").decode("ascii")
        names = {"filename": fallback, "filename*": f"UTF-8''{quote(filename, safe='!#$&+-.^_`|~')}"}
    response.headers.set("Content-Disposition", "attachment", **names)
    return response


def csv_download(rows: list[dict], columns: list[str], filename: str) -> Response:
    """A CSV download of ``rows`` (cells made spreadsheet-safe)."""
    return attachment(exports.csv_text(rows, columns), "text/csv", filename)


@researcher.get("/studies/<int:study_id>/responses.csv")
@login_required
def export_responses(study_id: int):
    study = _study(study_id)
    tidy = exports.tidy_responses(db.session(), study, include_withdrawn=request.args.get("include_withdrawn") == "1")
    return attachment(exports.tidy_csv(tidy), "text/csv", f"{study.name}-responses.csv")


@researcher.get("/studies/<int:study_id>/demographics.csv")
@login_required
def export_demographics(study_id: int):
    study = _study(study_id)
    return csv_download(exports.demographics(study), list(exports.DEMOGRAPHIC_COLUMNS),
                        f"{study.name}-demographics.csv")


@researcher.get("/studies/<int:study_id>/gaitweb.<fmt>")
@login_required
def export_gaitweb(study_id: int, fmt: str):
    if fmt not in GAITWEB_FORMATS:
        abort(404)
    study = _study(study_id)
    with tempfile.TemporaryDirectory() as scratch:
        try:
            path = exports.write_gaitweb(db.session(), study, Path(scratch) / f"gaitweb.{fmt}")
        except GaitwebError as err:
            return study_page_error(study_id, [str(err)])
        data = path.read_bytes()
    return attachment(data, GAITWEB_FORMATS[fmt], f"{study.name}-gaitweb.{fmt}")


@researcher.get("/studies/<int:study_id>/report.html")
@login_required
def report(study_id: int):
    """The analysis wing's report of the study's gait-web (recognition, Likert distribution, …): one
    self-contained HTML page (inline style and images, hence its own narrow CSP)."""
    study = _study(study_id)
    try:
        html = pipeline.analysis_report(exports.study_gaitweb(db.session(), study))
    except GaitwebError as err:
        return study_page_error(study_id, [str(err)])
    response = Response(html, mimetype="text/html")
    response.headers["Content-Security-Policy"] = ("default-src 'none'; style-src 'unsafe-inline'; "
                                                   "img-src data:; frame-ancestors 'none'")
    return response


@researcher.post("/studies/<int:study_id>/train")
@login_required
def train(study_id: int):
    """Retrain the pair classifier on the labels of this study and every earlier one with answers (the next
    version of one model, whose card says what changed); show its model card."""
    study = _study(study_id)
    s = db.session()
    versions = Path(current_app.config["DATA_DIR"]) / "models" / "pair-model"
    try:
        webs, walks = {study.name: exports.study_gaitweb(s, study)}, {}
        for other in s.scalars(select(Study).where(Study.id < study.id).order_by(Study.id)):
            try:
                webs[other.name] = exports.study_gaitweb(s, other)
            except GaitwebError:          # an earlier study without section-2 answers adds nothing
                continue
        for other in s.scalars(select(Study).where(Study.name.in_(webs))):
            walks[other.name] = walk_files(other.participants)
        model_dir, card = pipeline.train_model(webs.values(), walks, versions)
    except GaitwebError as err:
        return study_page_error(study_id, [str(err)])
    s.add(ModelCard(study_id=study.id, path=str(model_dir), card=card))
    s.commit()
    return redirect(url_for(".study_page", study_id=study_id))


@researcher.get("/studies/<int:study_id>/models/<int:card_id>")
@login_required
def model_card(study_id: int, card_id: int):
    card = db.session().get(ModelCard, card_id)
    if card is None or card.study_id != study_id:
        abort(404)
    return send_file(io.BytesIO(json.dumps(card.card, indent=1, default=str).encode()),
                     mimetype="application/json", download_name=f"model-card-{card_id}.json")
