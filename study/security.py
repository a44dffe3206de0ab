"""Security helpers: invitation tokens, response headers, the login rate limiter, log redaction.

Tokens carry 192 bits from ``secrets`` and are stored only as sha256 hashes; they never reach the logs
(request lines are redacted by a logging filter installed on werkzeug's and gunicorn's access loggers).
"""

from __future__ import annotations

import hashlib
import logging
import re
import secrets
from datetime import UTC, datetime, timedelta

from flask import Flask, Response, request
from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from motion.errors import GaitwebError

from .models import LoginAttempt

TOKEN_BYTES = 24  # 192 bits
LOGIN_WINDOW = timedelta(minutes=15)
LOGIN_MAX_FAILURES = 5

CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; media-src 'self'; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)

# Invitation paths and recruitment-platform identifiers must not be written to logs in clear.
_SECRET_IN_URL = re.compile(
    r"(/p/)[A-Za-z0-9_-]{16,}|([?&](?:PROLIFIC_PID|SESSION_ID|STUDY_ID|workerId|assignmentId|hitId|id)=)[^&\s\"]+")


def new_token() -> str:
    """A fresh unguessable invitation token (URL-safe)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def token_hash(token: str) -> str:
    """The stored form of a token: hex sha256 (tokens are random, so no salt is needed)."""
    return hashlib.sha256(token.encode()).hexdigest()


def as_utc(moment: datetime | None) -> datetime | None:
    """SQLite returns naive datetimes; every stored time is UTC, so attach the zone again."""
    if moment is None or moment.tzinfo is not None:
        return moment
    return moment.replace(tzinfo=UTC)


def redact(text: str) -> str:
    """``text`` with invitation tokens and platform identifiers replaced by ``<redacted>``."""
    return _SECRET_IN_URL.sub(lambda m: (m.group(1) or m.group(2)) + "<redacted>", text)


class RedactSecrets(logging.Filter):
    """Rewrites a log record's message so that tokens in request lines never appear in clear."""

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        cleaned = redact(message)
        if cleaned != message:
            record.msg, record.args = cleaned, None
        return True


def install_log_redaction() -> None:
    """Attach the redaction filter to the access loggers of werkzeug and gunicorn (once)."""
    for name in ("werkzeug", "gunicorn.access", "gunicorn.error"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactSecrets) for f in logger.filters):
            logger.addFilter(RedactSecrets())


def login_key(username: str) -> str:
    """Rate-limiter key for this client address and username (hashed, so no username is stored)."""
    return hashlib.sha256(f"{request.remote_addr}|{username.lower()}".encode()).hexdigest()


def login_blocked(db: Session, key: str) -> bool:
    """Whether this key had too many failed logins in the window."""
    cutoff = datetime.now(UTC) - LOGIN_WINDOW
    failures = db.scalar(select(func.count()).select_from(LoginAttempt)
                         .where(LoginAttempt.key == key, LoginAttempt.at > cutoff))
    return failures >= LOGIN_MAX_FAILURES


def record_login_failure(db: Session, key: str) -> None:
    """Count one failure (and forget failures older than the window)."""
    db.execute(delete(LoginAttempt).where(LoginAttempt.at <= datetime.now(UTC) - LOGIN_WINDOW))
    db.add(LoginAttempt(key=key))
    db.commit()


def clear_login_failures(db: Session, key: str) -> None:
    """A successful login resets the counter of its key."""
    db.execute(delete(LoginAttempt).where(LoginAttempt.key == key))
    db.commit()


def page_csrf_token(html: str) -> str:
    """The CSRF token a page carries in its ``csrf-token`` meta tag (for clients scripted in Python)."""
    found = re.search(r'name="csrf-token" content="([^"]+)"', html)
    if not found:
        raise GaitwebError("the participant page carries no CSRF token")
    return found.group(1)


def init_app(app: Flask) -> None:
    """Security headers on every response; ``no-store`` on participant pages, videos and the API."""
    install_log_redaction()

    @app.after_request
    def _headers(response: Response) -> Response:
        response.headers.setdefault("Content-Security-Policy", CONTENT_SECURITY_POLICY)
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = "no-referrer"
        response.headers["X-Frame-Options"] = "DENY"
        if request.blueprint in ("participant", "api"):
            response.headers["Cache-Control"] = "private, no-store"
        if app.config.get("SESSION_COOKIE_SECURE"):
            response.headers["Strict-Transport-Security"] = "max-age=31536000"
        return response
