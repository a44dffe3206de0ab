"""Recoding of raw screen answers and the labels derived from them (paper, section 4.4 and 5.1)."""

from __future__ import annotations

import pandas as pd
import pytest

from analysis.gaitweb import GaitWeb
from analysis.recode import (
    DISSIMILAR,
    SIMILAR,
    AnswerError,
    LabelRule,
    label,
    recode,
    recode_series,
    to_screen,
)
from motion.errors import GaitwebError

# Written out by hand from the screen scale (1 = "Left much better" … 7 = "Right much better"), not
# computed with the formula under test: with the own gait on the right, "Left much better" means the
# reference is much better (7).
EXPECTED = {
    "left": {1: 1, 2: 2, 3: 3, 4: 4, 5: 5, 6: 6, 7: 7},
    "right": {1: 7, 2: 6, 3: 5, 4: 4, 5: 3, 6: 2, 7: 1},
}
CASES = [(side, raw, recoded) for side, table in EXPECTED.items() for raw, recoded in table.items()]


@pytest.mark.parametrize(("own_side", "raw", "recoded"), CASES)
def test_recode_every_value_on_both_sides(own_side, raw, recoded):
    assert recode(raw, own_side) == recoded
    assert recode(str(raw), own_side.upper()) == recoded
    assert to_screen(recoded, own_side) == raw


@pytest.mark.parametrize("question", ["Q1", "Q2"])
def test_both_questions_are_recoded_the_same_way_in_a_gait_web(question):
    rows = [{"participant": f"p{raw}{side}", "reference": "ref", "question": question, "response": raw,
             "own_side": side} for side, raw, _ in CASES]
    web = GaitWeb.from_records(rows, study="s")
    attribute = question.lower()
    for side, raw, recoded in CASES:
        edge = web.graph.edges[f"p{raw}{side}", "ref", "s"]
        assert edge[attribute] == recoded
        assert edge[f"raw_{attribute}"] == raw
        assert edge[f"own_side_{attribute}"] == side
        other = "q2" if attribute == "q1" else "q1"
        assert other not in edge


def test_label_follows_the_paper_on_q2():
    assert [label(v) for v in range(1, 8)] == [DISSIMILAR] * 3 + [None] + [SIMILAR] * 3
    web = GaitWeb.from_records([
        {"participant": "a", "reference": "b", "question": "Q2", "response": 2, "own_side": "left"},   # 2: own better
        {"participant": "b", "reference": "a", "question": "Q2", "response": 2, "own_side": "right"},  # 6: ref better
        {"participant": "a", "reference": "c", "question": "Q2", "response": 4, "own_side": "right"},  # neutral
        {"participant": "c", "reference": "a", "question": "Q1", "response": 1, "own_side": "left"},   # Q1 only
    ])
    assert sorted(web.labelled_pairs()) == [("a", "b", DISSIMILAR), ("b", "a", SIMILAR)]
    assert web.graph.edges["a", "b", "study"]["label"] == DISSIMILAR
    assert "label" not in web.graph.edges["a", "c", "study"]
    assert web.labelled_pairs(LabelRule("Q1")) == [("c", "a", DISSIMILAR)]


def test_label_rule_thresholds_and_question_are_configurable():
    strict = LabelRule("q1", dissimilar_max=1, similar_min=7)
    assert strict.question == "Q1"
    assert [strict.label(v) for v in range(1, 8)] == [DISSIMILAR] + [None] * 5 + [SIMILAR]
    series = strict.label_series(pd.Series([1, 2, 7]))
    assert series.iloc[0] == DISSIMILAR and series.isna().iloc[1] and series.iloc[2] == SIMILAR
    with pytest.raises(GaitwebError, match="dissimilar_max"):
        LabelRule(dissimilar_max=5, similar_min=4)
    with pytest.raises(GaitwebError, match="LabelRule.question"):
        LabelRule("Q3")


@pytest.mark.parametrize("raw", [0, 8, 9, 3.5, "x", "", None, True])
def test_invalid_response_names_field_and_value(raw):
    with pytest.raises(AnswerError, match=r"response .* is not an integer from 1 to 7") as info:
        recode(raw, "left")
    assert repr(raw) in str(info.value)


def test_invalid_side_names_field_and_value():
    with pytest.raises(AnswerError, match=r"own_side 'middle' is not 'left' or 'right'"):
        recode(3, "middle")


def test_vectorized_recode_matches_scalar_and_names_bad_rows():
    raw = pd.Series([r for _, r, _ in CASES], index=range(100, 100 + len(CASES)))
    sides = pd.Series([s for s, _, _ in CASES], index=raw.index)
    assert recode_series(raw, sides).tolist() == [v for _, _, v in CASES]
    with pytest.raises(AnswerError, match=r"row 102: response 9"):
        recode_series(pd.Series([1, 2, 9], index=[100, 101, 102]), pd.Series(["left"] * 3, index=[100, 101, 102]))
    with pytest.raises(AnswerError, match=r"row 1: own_side 'up'"):
        recode_series(pd.Series([1, 2]), pd.Series(["left", "up"]))
