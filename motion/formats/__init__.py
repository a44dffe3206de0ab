"""Motion file formats, one module per format (bvh, asfamc, kinect); shared helpers for the file boundary.

Every reader converts to the house units (metres, seconds, radians, Y up) and raises
:class:`~motion.errors.MotionFormatError` naming the file and line for anything malformed.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

from ..errors import MotionFormatError

INCH = 0.0254
#: Length units a file may use, as metres per file unit. ``cmu`` is the CMU database's unit: ASF
#: ``length 0.45`` means one unit is 1/0.45 inch (about 5.644 cm).
UNIT_SCALES: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": INCH,
    "cmu": INCH / 0.45,
}
_UNIT_ALIASES = {"metre": "m", "meter": "m", "metres": "m", "meters": "m", "centimetre": "cm",
                 "centimeter": "cm", "millimetre": "mm", "millimeter": "mm", "in": "inch", "inches": "inch"}


def unit_scale(units: str | float) -> tuple[str, float]:
    """(unit name, metres per file unit) for a unit name from :data:`UNIT_SCALES` or a positive factor."""
    if isinstance(units, int | float) and not isinstance(units, bool):
        if not units > 0:
            raise MotionFormatError(f"unit scale must be a positive number of metres per unit, got {units}")
        return f"x{float(units):g}", float(units)
    name = _UNIT_ALIASES.get(str(units).lower(), str(units).lower())
    if name not in UNIT_SCALES:
        raise MotionFormatError(f"unknown units {units!r}; use one of {', '.join(UNIT_SCALES)} or a factor")
    return name, UNIT_SCALES[name]


def read_text(path: str | PathLike) -> str:
    """A text file's content (UTF-8 with or without BOM, else Latin-1), line ends normalized to ``\\n``.

    Binary content (NUL bytes) and unreadable paths raise :class:`MotionFormatError` naming the file.
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as err:
        raise MotionFormatError(f"cannot read file: {err.strerror or err}", path) from err
    return decode_text(raw, path)


def decode_text(raw: bytes, path: str | PathLike, *, truncated: bool = False) -> str:
    """Bytes of a text motion file as text: UTF-8 (BOM allowed), else Latin-1; NUL bytes are an error.

    With ``truncated`` (the first bytes of a file) a UTF-8 character cut at the end is dropped rather
    than taken for Latin-1.
    """
    if b"\x00" in raw:
        raise MotionFormatError("binary content (NUL bytes), not a text motion file", path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        cut_at_end = truncated and err.start > len(raw) - 4
        text = raw[:err.start].decode("utf-8-sig") if cut_at_end else raw.decode("latin-1")
    return normalize_newlines(text)


def normalize_newlines(text: str) -> str:
    """CRLF, lone CR and mixed line ends → ``\\n`` (a text without CR returned as it is: one scan, not two
    copies)."""
    return text.replace("\r\n", "\n").replace("\r", "\n") if "\r" in text else text
