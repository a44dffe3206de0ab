"""Recoding of the study's raw answers and the similar/dissimilar labels derived from them.

The survey screen shows two videos, left and right, and a 7-point scale read left to right:
1 = "Left much better" … 4 = "No Difference" … 7 = "Right much better". One side shows the
participant's own gait, the other side a reference gait (another person's). The analysis works on the
*recoded* scale, independent of the screen side:

    1 = own motion much better … 4 = neither … 7 = reference motion much better

Own gait on the left → recoded = raw; own gait on the right → recoded = 8 − raw.

Two questions are asked per pair (paper, section 4.4): Q1 "which is a better depiction of yourself?"
and Q2 "which depicts your gait?". Labels come from Q2 by default: recoded ≤ 3 (the participant
preferred their own gait) → the reference is *dissimilar* (+1); ≥ 5 → *similar* (−1); 4 → no label.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from motion.errors import GaitwebError

QUESTIONS: dict[str, str] = {
    "Q1": "Which video is a better depiction of yourself?",
    "Q2": "Which video depicts your gait?",
}
SIDES = ("left", "right")
LEVELS = tuple(range(1, 8))
NEUTRAL = 4
DISSIMILAR = 1
SIMILAR = -1
SCREEN_LABELS = {1: "Left much better", 4: "No Difference", 7: "Right much better"}
RECODED_LABELS = {1: "own much better", 2: "own better", 3: "own slightly better", 4: "neither",
                  5: "reference slightly better", 6: "reference better", 7: "reference much better"}


class AnswerError(GaitwebError):
    """An answer value is out of range; the message names the field, the value and where it came from."""

    def __init__(self, field: str, value: object, expected: str, where: str = ""):
        if isinstance(value, np.generic):
            value = value.item()
        self.field = field
        self.value = value
        prefix = f"{where}: " if where else ""
        super().__init__(f"{prefix}{field} {value!r} is not {expected}")


def check_question(question: object, where: str = "", field: str = "question") -> str:
    """Return the canonical question id ("Q1"/"Q2"); accepts any case and surrounding spaces."""
    text = str(question).strip().upper()
    if text not in QUESTIONS:
        raise AnswerError(field, question, "one of Q1, Q2", where)
    return text


def check_side(own_side: object, where: str = "", field: str = "own_side") -> str:
    """Return "left" or "right" (any case); anything else is an error."""
    text = str(own_side).strip().lower()
    if text not in SIDES:
        raise AnswerError(field, own_side, "'left' or 'right'", where)
    return text


def check_level(value: object, where: str = "", field: str = "response") -> int:
    """Return a Likert value as int 1–7; booleans, fractions, text and other numbers are errors."""
    if isinstance(value, bool | np.bool_):
        raise AnswerError(field, value, "an integer from 1 to 7", where)
    try:
        number = float(str(value).strip()) if isinstance(value, str) else float(value)
    except (TypeError, ValueError):
        raise AnswerError(field, value, "an integer from 1 to 7", where) from None
    if not number.is_integer() or not 1 <= number <= 7:
        raise AnswerError(field, value, "an integer from 1 to 7", where)
    return int(number)


def recode(raw: object, own_side: object) -> int:
    """Screen answer (1–7, left → right) → recoded answer (1 = own much better … 7 = reference much better)."""
    level = check_level(raw)
    return level if check_side(own_side) == "left" else 8 - level


def to_screen(recoded: object, own_side: object) -> int:
    """Inverse of `recode`: the raw screen value that gives ``recoded`` with the own gait on ``own_side``."""
    return recode(check_level(recoded, field="recoded"), own_side)


@dataclass(frozen=True)
class LabelRule:
    """How a recoded answer becomes a pair label: which question, and the thresholds.

    ``recoded <= dissimilar_max`` → +1 (dissimilar: the own gait was clearly preferred);
    ``recoded >= similar_min`` → −1 (similar: the reference was accepted as one's own); between → no label.
    """

    question: str = "Q2"
    dissimilar_max: int = 3
    similar_min: int = 5

    def __post_init__(self) -> None:
        object.__setattr__(self, "question", check_question(self.question, field="LabelRule.question"))
        for name in ("dissimilar_max", "similar_min"):
            check_level(getattr(self, name), field=f"LabelRule.{name}")
        if not self.dissimilar_max < self.similar_min:
            raise GaitwebError(f"LabelRule: dissimilar_max ({self.dissimilar_max}) must be below "
                               f"similar_min ({self.similar_min})")

    def label(self, recoded: object) -> int | None:
        """+1 dissimilar, −1 similar, None for answers between the thresholds."""
        level = check_level(recoded, field="recoded")
        if level <= self.dissimilar_max:
            return DISSIMILAR
        if level >= self.similar_min:
            return SIMILAR
        return None

    def label_series(self, recoded: pd.Series) -> pd.Series:
        """Vectorized `label` for a column of recoded answers (nullable Int64; <NA> = no label)."""
        values = checked_levels(recoded, "recoded")
        out = pd.Series(pd.NA, index=recoded.index, dtype="Int64")
        out[values <= self.dissimilar_max] = DISSIMILAR
        out[values >= self.similar_min] = SIMILAR
        return out


def label(recoded: object, dissimilar_max: int = 3, similar_min: int = 5) -> int | None:
    """Label of one recoded answer with the paper's thresholds by default (+1 dissimilar, −1 similar)."""
    return LabelRule("Q2", dissimilar_max, similar_min).label(recoded)


def _location(series: pd.Series, position: int, where: Sequence[str] | None) -> str:
    """Where row ``position`` came from: the caller's label (file:line) or the row's index label."""
    return where[position] if where is not None else f"row {series.index[position]}"


def checked_levels(values: pd.Series, field: str, where: Sequence[str] | None = None) -> np.ndarray:
    """Column → int array of levels 1–7; the first bad entry raises an error naming where it came from."""
    numeric = pd.to_numeric(values, errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(numeric) | (numeric % 1 != 0) | (numeric < 1) | (numeric > 7)
    bad |= np.array([isinstance(v, bool | np.bool_) for v in values], dtype=bool)
    if bad.any():
        first = np.flatnonzero(bad)[0]
        raise AnswerError(field, values.iloc[first], "an integer from 1 to 7", _location(values, first, where))
    return numeric.astype(int)


def recode_series(raw: pd.Series, own_side: pd.Series, where: Sequence[str] | None = None) -> pd.Series:
    """Vectorized `recode` for pandas columns; errors name the offending row (``where`` or index) and value."""
    levels = checked_levels(raw, "response", where)
    sides = own_side.astype(str).str.strip().str.lower()
    bad = ~sides.isin(SIDES).to_numpy()
    if bad.any():
        first = np.flatnonzero(bad)[0]
        raise AnswerError("own_side", own_side.iloc[first], "'left' or 'right'", _location(own_side, first, where))
    recoded = np.where(sides.to_numpy() == "left", levels, 8 - levels)
    return pd.Series(recoded, index=raw.index, name="recoded", dtype=int)
