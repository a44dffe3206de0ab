"""The one exception family of gaitweb.

Every error caused by a user's input (a malformed file, a wrong form value, a missing column) is a
``GaitwebError``; the CLI prints its message on one line and exits 2. Anything else is a bug.
"""

from __future__ import annotations

from os import PathLike


class GaitwebError(Exception):
    """Base of all user-facing errors; ``str(err)`` is a one-line message."""


class MotionFormatError(GaitwebError):
    """A motion file could not be read; the message names the file and, when known, the line."""

    def __init__(self, message: str, path: str | PathLike | None = None, line: int | None = None):
        self.path = str(path) if path is not None else None
        self.line = line
        self.reason = message
        where = ""
        if self.path is not None:
            where = f"{self.path}:{line}: " if line is not None else f"{self.path}: "
        elif line is not None:
            where = f"line {line}: "
        super().__init__(f"{where}{message}".replace("\n", " "))


class MissingJointsError(GaitwebError):
    """A computation needs canonical joints that the skeleton lacks."""

    def __init__(self, missing: list[str], context: str = ""):
        self.missing = list(missing)
        prefix = f"{context}: " if context else ""
        super().__init__(f"{prefix}skeleton lacks the joints {', '.join(self.missing)}")


class NotEnoughDataError(GaitwebError):
    """The recording is too short or too broken for the requested computation (e.g. no gait cycle)."""
