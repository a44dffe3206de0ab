"""What a researcher does to a study, shared by the web pages and the ``gaitweb study`` commands:
create it, import participants, attach walks, exclude, plan, issue invitations.

Each operation validates everything first and writes nothing when any part is wrong.
"""

from __future__ import annotations

import csv
import io
import shutil
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import urlencode

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session
from werkzeug.security import generate_password_hash
from werkzeug.utils import secure_filename

from motion.errors import GaitwebError

from . import pipeline
from .models import DEFAULT_QUESTIONS, Participant, Researcher, Response, Study, Trial
from .plan import CONDITIONS, Design, Person, plan_study
from .security import account_name, new_token, token_hash

GENDERS = ("female", "male", "non-binary")
AVATAR_COLUMNS = ("height", "build", "skin", "hair", "top", "bottom", "shoes", "hair_style", "body")
PARTICIPANT_COLUMNS = ("code", "gender", "age", "platform_id", "glb", *(f"avatar_{c}" for c in AVATAR_COLUMNS))
COLUMN_ALIASES = {"avatar": "glb", "shirt": "avatar_top", "trousers": "avatar_bottom",
                  **{c: f"avatar_{c}" for c in AVATAR_COLUMNS}}
PLATFORM_QUERY = {
    "prolific": {"PROLIFIC_PID": "{{%PROLIFIC_PID%}}", "STUDY_ID": "{{%STUDY_ID%}}",
                 "SESSION_ID": "{{%SESSION_ID%}}"},
    "mturk": {"workerId": "${workerId}", "assignmentId": "${assignmentId}", "hitId": "${hitId}"},
    "sona": {"id": "%SURVEY_CODE%"},
}


class StudyError(GaitwebError):
    """A study setting or operation is invalid; the message names the field."""


class ParticipantImportError(GaitwebError):
    """A participants CSV has bad rows; ``errors`` names every one (nothing was imported)."""

    def __init__(self, source: str, errors: list[str]):
        self.errors = errors
        super().__init__(f"{source}: {len(errors)} bad row(s), nothing imported: " + "; ".join(errors))


def create_admin(db: Session, username: str, password: str) -> Researcher:
    """A researcher account with a hashed password."""
    username = account_name(username)
    if not username or len(username) > 80:
        raise StudyError("username: 1 to 80 characters")
    if len(password) < 10:
        raise StudyError("password: at least 10 characters")
    if db.scalar(select(Researcher).where(Researcher.username == username)):
        raise StudyError(f"username: {username!r} already exists")
    account = Researcher(username=username, password_hash=generate_password_hash(password))
    db.add(account)
    db.commit()
    return account


def _integer(settings: dict, name: str, low: int, high: int, default: int) -> int:
    raw = settings.get(name, default)
    try:
        value = int(str(raw).strip()) if str(raw).strip() != "" else default
    except ValueError:
        raise StudyError(f"{name}: {raw!r} is not a whole number") from None
    if not low <= value <= high:
        raise StudyError(f"{name}: {value} must be between {low} and {high}")
    return value


def create_study(db: Session, settings: dict) -> Study:
    """A new study from form or command values (names as on the Study model)."""
    name = str(settings.get("name", "")).strip()
    if not name or len(name) > 200:
        raise StudyError("name: 1 to 200 characters")
    if db.scalar(select(Study).where(Study.name == name)):
        raise StudyError(f"name: a study called {name!r} exists")
    same_gender = settings.get("same_gender", True)
    if isinstance(same_gender, str):
        same_gender = same_gender.lower() in ("1", "true", "yes", "on", "y")
    study = Study(
        name=name, seed=_integer(settings, "seed", 0, 2**31 - 1, 0), same_gender=bool(same_gender),
        n_2afc_pairs=_integer(settings, "n_2afc_pairs", 0, 20, 4),
        cycles_per_clip=_integer(settings, "cycles_per_clip", 1, 10, 3),
        catch_trials=_integer(settings, "catch_trials", 0, 10, 0),
        repeat_trials=_integer(settings, "repeat_trials", 0, 10, 0),
        section1_a=str(settings.get("section1_a") or CONDITIONS[0]),
        section1_b=str(settings.get("section1_b") or CONDITIONS[1]),
        consent_text=str(settings.get("consent_text") or ""),
        instructions_text=str(settings.get("instructions_text") or ""),
        completion_code=str(settings.get("completion_code") or "").strip()[:64],
        completion_url=str(settings.get("completion_url") or "").strip()[:500],
        **{f"question_{q}": _question(settings, q) for q in DEFAULT_QUESTIONS})
    if study.completion_url and not study.completion_url.startswith(("https://", "http://")):
        raise StudyError("completion_url: must start with https:// or http://")
    design_of(study)  # validates the section-1 conditions
    db.add(study)
    db.commit()
    return study


def _question(settings: dict, question: str) -> str:
    """The study's wording of ``question`` (the default when left empty)."""
    text = " ".join(str(settings.get(f"question_{question}") or "").split()) or DEFAULT_QUESTIONS[question]
    if len(text) > 300:
        raise StudyError(f"question_{question}: at most 300 characters")
    return text


def design_of(study: Study) -> Design:
    """The plan's view of a study's settings."""
    return Design(seed=study.seed, same_gender=study.same_gender, n_2afc_pairs=study.n_2afc_pairs,
                  section1_a=study.section1_a, section1_b=study.section1_b, catch_trials=study.catch_trials,
                  repeat_trials=study.repeat_trials)


def import_participants(db: Session, study: Study, text: str, source: str, base: Path | None = None) -> int:
    """Add the participants of a CSV (``code,gender[,age,platform_id,glb,avatar_*]``); all or nothing.

    Avatar columns may also be named without the prefix (``height``, …), ``shirt``/``trousers`` stand for
    ``top``/``bottom`` and ``avatar`` for ``glb``."""
    try:
        reader = csv.DictReader(io.StringIO(text.lstrip("\ufeff")))
        header = [COLUMN_ALIASES.get(h.strip().lower(), h.strip().lower()) for h in reader.fieldnames or []]
        reader.fieldnames = header
        records = list(reader)
    except csv.Error as err:
        raise ParticipantImportError(source, [f"not a CSV file ({err})"]) from None
    errors = [f"header: missing column {c!r}" for c in ("code", "gender") if c not in header]
    errors += [f"header: unknown column {c!r} (known: {', '.join(PARTICIPANT_COLUMNS)}, or {', '.join(COLUMN_ALIASES)})"
               for c in header if c not in PARTICIPANT_COLUMNS]
    if errors:
        raise ParticipantImportError(source, errors)
    existing = set(db.scalars(select(Participant.code).where(Participant.study_id == study.id)))
    platform_ids = set(db.scalars(select(Participant.platform_id).where(Participant.study_id == study.id)))
    seen: set[str] = set()
    new: list[Participant] = []
    for line, raw in enumerate(records, start=2):
        row = {k.strip(): (v or "").strip() for k, v in raw.items() if k is not None}
        if None in raw:
            errors.append(f"line {line}: more fields than columns")
            continue
        problems = _row_problems(row, existing | seen, platform_ids, base)
        if problems:
            errors.extend(f"line {line}: {p}" for p in problems)
            continue
        try:
            new.append(_participant(study, row, base))
        except GaitwebError as err:  # the renderer's avatar rules
            errors.append(f"line {line}: {err}")
            continue
        seen.add(row["code"])
        if row.get("platform_id"):
            platform_ids.add(row["platform_id"])
    if errors:
        raise ParticipantImportError(source, errors)
    if not new:
        raise ParticipantImportError(source, ["no participant rows"])
    db.add_all(new)
    db.commit()
    return len(new)


def _row_problems(row: dict, taken: set[str], platform_ids: set, base: Path | None) -> list[str]:
    problems = []
    code = row.get("code", "")
    if not code or len(code) > 64 or code == "generic":
        problems.append(f"code {code!r} must be 1–64 characters (not 'generic')")
    elif code in taken:
        problems.append(f"code {code!r} appears twice")
    if row.get("gender", "").lower() not in GENDERS:
        problems.append(f"gender {row.get('gender', '')!r} is not one of {', '.join(GENDERS)}")
    age = row.get("age", "")
    if age and (not age.isdigit() or not 1 <= int(age) <= 120):
        problems.append(f"age {age!r} is not a whole number of years from 1 to 120")
    if row.get("platform_id") and row["platform_id"] in platform_ids:
        problems.append(f"platform_id {row['platform_id']!r} appears twice")
    glb = row.get("glb", "")
    if glb and not (_resolve(glb, base).is_file() and glb.lower().endswith(".glb")):
        problems.append(f"glb {glb!r} is not an existing .glb file")
    return problems


def _resolve(path: str, base: Path | None) -> Path:
    candidate = Path(path)
    return candidate if candidate.is_absolute() or base is None else base / candidate


def _participant(study: Study, row: dict, base: Path | None) -> Participant:
    gender = row["gender"].lower()
    if row.get("glb"):
        avatar = {"glb": str(_resolve(row["glb"], base).resolve())}
    else:
        attributes = {c: row[f"avatar_{c}"] for c in AVATAR_COLUMNS if row.get(f"avatar_{c}")}
        attributes["gender"] = gender if gender in ("female", "male") else "neutral"
        if attributes.get("body", "").strip().lower() == "makehuman" and row.get("age"):
            attributes["age"] = row["age"]    # a MakeHuman body is shaped by the participant's age
        avatar = pipeline.check_avatar(attributes)
    return Participant(study_id=study.id, code=row["code"], gender=gender,
                       age=int(row["age"]) if row.get("age") else None,
                       platform_id=row.get("platform_id") or None, avatar=avatar)


def attach_walk(db: Session, participant: Participant, upload: Path, data_dir: Path,
                asf: Path | None = None, *, keep_video: bool = False) -> dict:
    """Check a participant's walk and keep it; an unusable recording is refused and nothing is kept.

    A video (.mp4, .mov, .webm, .avi) is captured first: the walk and the participant's avatar come from it
    (the avatar's gender and a .glb avatar stay as they were), and the video itself is kept only with
    ``keep_video`` (it is personal data; withdrawal deletes it with the walk)."""
    if participant.study.planned_at is not None:
        raise StudyError(f"participant {participant.code}: the stimuli are planned; walks can no longer change")
    folder = data_dir / "walks" / str(participant.study_id) / str(participant.id)  # codes may collide as names
    if is_video(upload):
        with temporary_folder() as scratch:
            return _attach_video(db, participant, upload, Path(scratch), folder, keep_video)
    report = pipeline.inspect_walk(upload, asf)
    folder.mkdir(parents=True, exist_ok=True)
    if asf is not None:
        stored_asf = folder / (secure_filename(asf.name) or "skeleton.asf")
        shutil.copyfile(asf, stored_asf)
        report["asf"] = str(stored_asf)
    return _keep_walk(db, participant, upload, folder / (secure_filename(upload.name) or "walk"), report)


def is_video(path: Path) -> bool:
    """Whether an upload is a video (captured), not a motion file."""
    from motion.formats.video import VIDEO_EXTENSIONS

    return path.suffix.lower() in VIDEO_EXTENSIONS


def _keep_walk(db: Session, participant: Participant, walk: Path, stored: Path, report: dict) -> dict:
    stored.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(walk, stored)
    participant.walk_path, participant.walk_hash, participant.walk_report = (
        str(stored), report["content_hash"], report)
    db.commit()
    return report


def _attach_video(db: Session, participant: Participant, video: Path, scratch: Path, folder: Path,
                  keep_video: bool) -> dict:
    """Capture the walk (and, without a .glb avatar, the avatar) from a video, check it like any walk."""
    from renderer.capture import capture_video

    avatar = dict(participant.avatar or {})
    own_avatar = "glb" not in avatar
    height = float(avatar["height"]) if own_avatar and avatar.get("height") else None
    walk = scratch / "walk.json"
    result = capture_video(video, walk, height=height, avatar=scratch / "avatar.json" if own_avatar else None,
                           body=avatar.get("body", "capsule"), age=avatar.get("age"))
    report = pipeline.inspect_walk(walk)
    report.update(captured_from=video.name, capture=result.capture, warnings=result.warnings)
    if own_avatar:
        estimated = dict(vars(result.avatar.attributes))   # with the figure (body, age) the study chose
        estimated["gender"] = avatar.get("gender") or participant.gender or "neutral"
        if estimated["gender"] not in ("female", "male"):
            estimated["gender"] = "neutral"
        participant.avatar = pipeline.check_avatar(estimated)
        folder.mkdir(parents=True, exist_ok=True)
        preview = folder / "avatar-preview.png"
        shutil.copyfile(result.preview_path, preview)
        report.update(avatar=participant.avatar, avatar_preview=str(preview))
    if keep_video:
        folder.mkdir(parents=True, exist_ok=True)
        kept = folder / (secure_filename(video.name) or "walk-video")
        shutil.copyfile(video, kept)
        report["video"] = str(kept)
    return _keep_walk(db, participant, walk, folder / "walk.json", report)


def save_upload(storage, folder: Path) -> Path:
    """Write an uploaded file (werkzeug FileStorage) into ``folder`` under a safe name."""
    name = secure_filename(storage.filename or "") or "upload"
    path = folder / name
    storage.save(path)
    return path


def temporary_folder() -> tempfile.TemporaryDirectory:
    """Scratch space for uploads while they are checked."""
    return tempfile.TemporaryDirectory(prefix="gaitweb-upload-")


def exclude(db: Session, participant: Participant, reason: str) -> None:
    """Leave a participant out (e.g. too noisy a recording); their answers stay, flagged, in exports."""
    participant.excluded, participant.exclusion_reason = True, reason.strip()[:500] or "excluded"
    db.commit()


def plan(db: Session, study: Study) -> int:
    """Create every participant's trials (once; before anyone has started). Returns the trial count."""
    if study.planned_at is not None:
        return db.scalar(select(func.count()).select_from(Trial).join(Participant, Trial.participant_id == Participant.id)
                         .where(Participant.study_id == study.id))
    people = [p for p in study.participants if p.withdrawn_at is None]
    missing = [p.code for p in people if not p.excluded and not p.walk_path]
    if missing:
        raise StudyError(f"study {study.name!r}: no walk uploaded for {', '.join(missing)}")
    if not any(not p.excluded for p in people):
        raise StudyError(f"study {study.name!r}: no participants to plan for")
    short = [f"{p.code} ({p.walk_report['cycles_one_foot']})" for p in people if not p.excluded
             and (p.walk_report or {}).get("cycles_one_foot", study.cycles_per_clip) < study.cycles_per_clip]
    if short:
        raise StudyError(f"study {study.name!r}: clips show {study.cycles_per_clip} gait cycles, but these walks "
                         f"have fewer cycles of one foot: {', '.join(short)}; lower 'gait cycles per clip' or "
                         "upload longer walks")
    plans = plan_study(design_of(study), [Person(p.code, p.gender, p.excluded) for p in people])
    by_code = {p.code: p for p in people}
    db.execute(delete(Trial).where(Trial.participant_id.in_([p.id for p in people])))
    for code, specs in plans.items():
        for spec in specs:
            db.add(Trial(participant_id=by_code[code].id, position=spec.position, section=spec.section,
                         kind=spec.kind, own_side=spec.own_side, left=spec.left, right=spec.right,
                         other_id=by_code[spec.other].id if spec.other else None, repeat_of=spec.repeat_of))
    study.planned_at = datetime.now(UTC)
    db.commit()
    return sum(len(s) for s in plans.values())


def issue_invitations(db: Session, study: Study, base_url: str, reissue_started: bool = False,
                      commit: bool = True) -> list[dict]:
    """New invitation links for participants who have not started (or all, with ``reissue_started``).

    Only the tokens' hashes are stored, so a link is shown once; issuing again replaces earlier links.
    Without ``commit`` the caller commits once the links are safely on their way (or rolls back).
    """
    rows = []
    answered = set(db.scalars(select(Response.participant_id).distinct()
                              .join(Participant).where(Participant.study_id == study.id)))
    for person in study.participants:
        if person.withdrawn_at is not None or person.excluded or person.consent is False:
            continue
        if person.id in answered and not reissue_started:
            continue
        token = new_token()
        person.token_hash = token_hash(token)
        rows.append({"code": person.code, "url": f"{base_url.rstrip('/')}/p/{token}"})
    if commit:
        db.commit()
    return rows


def platform_urls(study: Study, base_url: str) -> dict[str, str]:
    """Entry URLs to paste into Prolific, MTurk and SONA (the platforms fill the placeholders)."""
    return {name: f"{base_url.rstrip('/')}/p/enter/{study.id}/{name}?" + urlencode(query, safe="{}%$")
            for name, query in PLATFORM_QUERY.items()}
