"""SQLAlchemy 2.0 models of the study database.

Gaits are referred to by content hash; answers are unique per (participant, trial, question) so that
double submits, back buttons and retries never duplicate a row; a changed answer keeps an audit row.
Invitation tokens are stored only as sha256 hashes.
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import UTC, datetime

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    ForeignKey,
    Integer,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> datetime:
    """Timezone-aware now in UTC (stored as UTC everywhere)."""
    return datetime.now(UTC)


class Base(DeclarativeBase):
    """Declarative base; naming convention so that Alembic batch mode can name constraints on SQLite."""

    type_annotation_map = {datetime: DateTime(timezone=True)}


Base.metadata.naming_convention = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Researcher(Base):
    """A researcher account (Flask-Login user); passwords are stored as werkzeug scrypt hashes."""

    __tablename__ = "researchers"
    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(80), unique=True)
    password_hash: Mapped[str] = mapped_column(String(255))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    session_version: Mapped[int] = mapped_column(Integer, default=0)

    # Flask-Login protocol
    is_authenticated = True
    is_active = True
    is_anonymous = False

    def get_id(self) -> str:
        """The session's user id carries the session version, so that logging out (which bumps the
        version) revokes every cookie issued before."""
        return f"{self.id}.{self.session_version}"


class LoginAttempt(Base):
    """A failed login, kept for the rate limiter (per client address and username)."""

    __tablename__ = "login_attempts"
    id: Mapped[int] = mapped_column(primary_key=True)
    key: Mapped[str] = mapped_column(String(64), index=True)
    at: Mapped[datetime] = mapped_column(default=utcnow, index=True)


DEFAULT_QUESTIONS = {  # the study's questions, as the paper's study asked them; a researcher may reword them
    "choice": "Which video shows a better depiction of yourself?",
    "q1": "Which video shows a better depiction of yourself?",
    "q2": "Which video depicts your gait (walking style)?",
}


class Study(Base):
    """One perceptual study and its design settings."""

    __tablename__ = "studies"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    seed: Mapped[int] = mapped_column(Integer, default=0)
    same_gender: Mapped[bool] = mapped_column(Boolean, default=True)
    n_2afc_pairs: Mapped[int] = mapped_column(Integer, default=4)
    section1_a: Mapped[str] = mapped_column(String(40), default="own-gait/own-avatar")
    section1_b: Mapped[str] = mapped_column(String(40), default="own-gait/generic-avatar")
    cycles_per_clip: Mapped[int] = mapped_column(Integer, default=3)
    catch_trials: Mapped[int] = mapped_column(Integer, default=0)
    repeat_trials: Mapped[int] = mapped_column(Integer, default=0)
    consent_text: Mapped[str] = mapped_column(Text, default="")
    instructions_text: Mapped[str] = mapped_column(Text, default="")
    completion_code: Mapped[str] = mapped_column(String(64), default="")
    completion_url: Mapped[str] = mapped_column(String(500), default="")
    question_choice: Mapped[str] = mapped_column(String(300), default=DEFAULT_QUESTIONS["choice"])
    question_q1: Mapped[str] = mapped_column(String(300), default=DEFAULT_QUESTIONS["q1"])
    question_q2: Mapped[str] = mapped_column(String(300), default=DEFAULT_QUESTIONS["q2"])
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    planned_at: Mapped[datetime | None] = mapped_column(nullable=True)

    def question_text(self, question: str) -> str:
        """The wording of ``question`` ("choice", "q1", "q2") in this study."""
        return getattr(self, f"question_{question}")

    participants: Mapped[list[Participant]] = relationship(back_populates="study", order_by="Participant.id")


class Participant(Base):
    """A person in the study: their recording, their avatar, their progress through the survey."""

    __tablename__ = "participants"
    __table_args__ = (UniqueConstraint("study_id", "code"), UniqueConstraint("study_id", "platform_id"))
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    code: Mapped[str] = mapped_column(String(64))
    gender: Mapped[str] = mapped_column(String(16))
    age: Mapped[int | None] = mapped_column(Integer, nullable=True)
    avatar: Mapped[dict] = mapped_column(JSON, default=dict)
    platform_id: Mapped[str | None] = mapped_column(String(128), nullable=True)
    token_hash: Mapped[str | None] = mapped_column(String(64), unique=True, nullable=True)
    walk_path: Mapped[str | None] = mapped_column(String(500), nullable=True)
    walk_hash: Mapped[str | None] = mapped_column(String(64), nullable=True)
    walk_report: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    excluded: Mapped[bool] = mapped_column(Boolean, default=False)
    exclusion_reason: Mapped[str] = mapped_column(String(500), default="")
    consent: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    consent_at: Mapped[datetime | None] = mapped_column(nullable=True)
    reported_gender: Mapped[str | None] = mapped_column(String(32), nullable=True)
    reported_age: Mapped[int | None] = mapped_column(Integer, nullable=True)
    instructions_at: Mapped[datetime | None] = mapped_column(nullable=True)
    started_at: Mapped[datetime | None] = mapped_column(nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(nullable=True)
    withdrawn_at: Mapped[datetime | None] = mapped_column(nullable=True)
    platform_session: Mapped[dict] = mapped_column(JSON, default=dict)

    study: Mapped[Study] = relationship(back_populates="participants")
    trials: Mapped[list[Trial]] = relationship(
        back_populates="participant", order_by="Trial.position", foreign_keys="Trial.participant_id",
        cascade="all, delete-orphan")


def walk_files(people: Iterable[Participant]) -> dict[str, tuple[str, str | None]]:
    """Code → (walk path, stored ASF path or None) of the people with a walk attached: the ``walks`` that
    rendering and training take."""
    return {p.code: (p.walk_path, (p.walk_report or {}).get("asf")) for p in people if p.walk_path}


class Trial(Base):
    """One pair video shown to one participant, with where their own gait (or condition A) is."""

    __tablename__ = "trials"
    __table_args__ = (UniqueConstraint("participant_id", "position"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), index=True)
    position: Mapped[int] = mapped_column(Integer)
    section: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(16))  # "2afc", "pair", "catch", "repeat"
    own_side: Mapped[str] = mapped_column(String(5))  # "left" | "right"
    left: Mapped[dict] = mapped_column(JSON)  # {"gait": code|"generic", "avatar": code|"generic", "clip": i}
    right: Mapped[dict] = mapped_column(JSON)
    other_id: Mapped[int | None] = mapped_column(
        ForeignKey("participants.id", ondelete="CASCADE"), nullable=True, index=True)
    repeat_of: Mapped[int | None] = mapped_column(Integer, nullable=True)  # position of the original
    video_key: Mapped[str | None] = mapped_column(String(64), nullable=True)

    participant: Mapped[Participant] = relationship(back_populates="trials", foreign_keys=[participant_id])
    other: Mapped[Participant | None] = relationship(foreign_keys=[other_id])

    @property
    def questions(self) -> tuple[str, ...]:
        return questions_of(self.kind)

    @property
    def about_withdrawn(self) -> bool:
        """Whether the other gait shown is of a participant who withdrew (the trial is kept only for the
        answers given before)."""
        return self.other is not None and self.other.withdrawn_at is not None

    def open_questions(self, answered: Iterable[str]) -> set[str]:
        """The questions still to answer, given those ``answered``."""
        return set() if self.about_withdrawn else set(self.questions) - set(answered)


def questions_of(kind: str) -> tuple[str, ...]:
    """Section 1 asks one forced choice; section 2 asks Q1 and Q2 on the 7-point scale."""
    return ("choice",) if kind == "2afc" else ("q1", "q2")


class Response(Base):
    """The current answer of a participant to one question of one trial (one row, updated in place)."""

    __tablename__ = "responses"
    __table_args__ = (UniqueConstraint("participant_id", "trial_id", "question"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), index=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    question: Mapped[str] = mapped_column(String(8))
    value: Mapped[int] = mapped_column(Integer)
    idempotency_key: Mapped[str] = mapped_column(String(64))
    response_time_ms: Mapped[int | None] = mapped_column(Integer, nullable=True)
    shown_at: Mapped[datetime | None] = mapped_column(nullable=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)


class ResponseAudit(Base):
    """A changed answer: the old and the new value, when and under which idempotency key."""

    __tablename__ = "response_audit"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), index=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    question: Mapped[str] = mapped_column(String(8))
    old_value: Mapped[int] = mapped_column(Integer)
    new_value: Mapped[int] = mapped_column(Integer)
    idempotency_key: Mapped[str] = mapped_column(String(64))
    at: Mapped[datetime] = mapped_column(default=utcnow)


class TrialEvent(Base):
    """Playback events of a trial's video (played through, replayed, failed), kept with the trial data."""

    __tablename__ = "trial_events"
    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"), index=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    event: Mapped[str] = mapped_column(String(16))
    detail: Mapped[str] = mapped_column(String(200), default="")
    at: Mapped[datetime] = mapped_column(default=utcnow)


class Job(Base):
    """A background job (a study's stimuli, or one participant's walk preview) with progress; resumable
    because every step is idempotent."""

    __tablename__ = "jobs"
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    participant_id: Mapped[int | None] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"),
                                                       index=True, nullable=True)  # whose walk a preview shows
    kind: Mapped[str] = mapped_column(String(32))  # "stimuli" | "preview"
    status: Mapped[str] = mapped_column(String(16), default="queued")  # queued|running|done|failed
    total: Mapped[int] = mapped_column(Integer, default=0)
    done: Mapped[int] = mapped_column(Integer, default=0)
    message: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    heartbeat_at: Mapped[datetime | None] = mapped_column(nullable=True)


class ModelCard(Base):
    """The card of a pair classifier trained from a study's answers."""

    __tablename__ = "model_cards"
    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    path: Mapped[str] = mapped_column(String(500))
    card: Mapped[dict] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
