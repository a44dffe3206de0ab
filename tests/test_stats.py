"""Recognition statistics (paper, section 5.2): accuracy, Wilson interval, exact test, and the rest."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import binomtest, chi2_contingency
from sklearn.metrics import cohen_kappa_score
from statsmodels.stats.proportion import proportion_confint

from analysis.gaitweb import GaitWeb
from analysis.recode import LabelRule, to_screen
from analysis.simulate import simulate_study
from analysis.stats import (
    analyze,
    asymmetry,
    likert_table,
    ordinal_regression,
    plain_summary,
    recognition,
    reference_effect,
)


def paper_answers() -> pd.DataFrame:
    """A study with the paper's counts: Q2 128 answers, 78 ≤ 3 of which 27 are 1; Q1 66 of 128 ≤ 3.

    Built as raw screen answers with random sides and read through the GaitWeb, like a real study.
    """
    q2 = [1] * 27 + [2] * 30 + [3] * 21 + [4] * 14 + [5] * 14 + [6] * 12 + [7] * 10
    q1 = [1] * 18 + [2] * 28 + [3] * 20 + [4] * 20 + [5] * 18 + [6] * 14 + [7] * 10
    rng = np.random.default_rng(7)
    records = []
    for i, (a1, a2) in enumerate(zip(rng.permutation(q1), rng.permutation(q2), strict=True)):
        participant, reference = f"P{i % 25:02d}", f"P{(i % 25 + 1 + i // 25) % 25:02d}"
        side = "left" if rng.random() < 0.5 else "right"
        for question, recoded in (("Q1", a1), ("Q2", a2)):
            records.append({"participant": participant, "reference": reference, "question": question,
                            "response": to_screen(int(recoded), side), "own_side": side})
    return GaitWeb.from_records(records, study="paper").answers()


def test_paper_counts_give_the_paper_percentages_and_scipy_figures():
    answers = paper_answers()
    q2, q1 = recognition(answers, "Q2"), recognition(answers, "Q1")
    assert (q2.n, q2.k, q2.n_strongest, q1.n, q1.k) == (128, 78, 27, 128, 66)
    assert round(100 * q2.accuracy, 2) == 60.94
    assert round(100 * q2.share_strongest, 2) == 21.09
    assert round(100 * q1.accuracy, 2) == 51.56
    for result, k in ((q2, 78), (q1, 66)):
        assert result.interval == pytest.approx(proportion_confint(k, 128, alpha=0.05, method="wilson"), abs=1e-12)
        assert result.p_value == pytest.approx(binomtest(k, 128, 3 / 7).pvalue, rel=1e-12)
        assert result.chance == pytest.approx(3 / 7)
    assert q2.p_value < 0.001 < 0.01 < q1.p_value < 0.2


def test_the_null_is_a_parameter():
    answers = paper_answers()
    non_neutral = recognition(answers, "Q2", null="non-neutral")
    assert non_neutral.test_n == 128 - 14
    assert non_neutral.p_value == pytest.approx(binomtest(78, 114, 0.5).pvalue, rel=1e-12)
    assert non_neutral.accuracy == pytest.approx(78 / 128)                       # accuracy stays over all answers
    greater = recognition(answers, "Q1", chance=0.5, alternative="greater")
    assert greater.p_value == pytest.approx(binomtest(66, 128, 0.5, alternative="greater").pvalue, rel=1e-12)
    with pytest.raises(Exception, match="null 'fair' is not one of"):
        recognition(answers, "Q1", null="fair")


def test_likert_table_counts_each_level():
    table = likert_table(paper_answers())
    assert table["Q2_count"].tolist() == [27, 30, 21, 14, 14, 12, 10]
    assert table["Q1_count"].tolist() == [18, 28, 20, 20, 18, 14, 10]
    assert table["Q2_share"].sum() == pytest.approx(1.0)


def _reference_study(rates: dict[str, float], n_participants: int, seed: int) -> pd.DataFrame:
    """Every participant judges every reference once; recognized (recoded 2) with the reference's rate."""
    rng = np.random.default_rng(seed)
    rows = [{"participant": f"p{p}", "reference": ref, "study": "s", "question": "Q2",
             "recoded": 2 if rng.random() < rate else 6}
            for p in range(n_participants) for ref, rate in rates.items()]
    return pd.DataFrame(rows)


def test_reference_effect_uses_gee_when_it_can_and_finds_a_real_effect():
    effect = reference_effect(_reference_study({"A": 0.9, "B": 0.5, "C": 0.15}, 60, seed=1))
    assert effect.method.startswith("GEE")
    assert effect.df == 2 and effect.p_value < 1e-6
    assert effect.per_reference.set_index("reference").loc["A", "rate"] > 0.75
    flat = reference_effect(_reference_study({"A": 0.5, "B": 0.5, "C": 0.5}, 60, seed=2))
    assert flat.method.startswith("GEE") and flat.p_value > 0.01


def test_reference_effect_falls_back_to_chi_square_and_says_why():
    data = _reference_study({"A": 1.0, "B": 0.5, "C": 0.2}, 30, seed=3)          # A: always recognized
    effect = reference_effect(data)
    assert "chi-square" in effect.method and "separation" in effect.note
    table = pd.crosstab(data["reference"], data["recoded"] <= 3)
    assert effect.p_value == pytest.approx(chi2_contingency(table.to_numpy()).pvalue)


def test_asymmetry_over_pairs_judged_both_ways():
    judgements = {("a", "b"): 2, ("b", "a"): 6, ("a", "c"): 1, ("c", "a"): 2, ("b", "c"): 7, ("c", "b"): 5,
                  ("a", "d"): 4, ("d", "a"): 3, ("b", "d"): 3}                   # b→d has no reverse
    answers = pd.DataFrame([{"participant": i, "reference": j, "study": "s", "question": "Q2", "recoded": v}
                            for (i, j), v in judgements.items()])
    result = asymmetry(answers)
    assert result.n_pairs == 4
    kinds = dict(zip(zip(result.pairs["gait_a"], result.pairs["gait_b"], strict=True), result.pairs["kind"],
                     strict=True))
    assert kinds == {("a", "b"): "opposite", ("a", "c"): "symmetric", ("b", "c"): "symmetric",
                     ("a", "d"): "partial"}
    assert result.agreement == 0.5
    ab = ["dissimilar", "dissimilar", "similar", "none"]
    ba = ["similar", "dissimilar", "similar", "dissimilar"]
    assert result.kappa == pytest.approx(cohen_kappa_score(ab, ba))
    assert sorted(map(tuple, result.asymmetric[["gait_a", "gait_b"]].to_numpy())) == [("a", "b"), ("a", "d")]
    strict = asymmetry(answers, LabelRule(dissimilar_max=1, similar_min=7))
    assert strict.pairs.set_index(["gait_a", "gait_b"]).loc[("a", "c"), "kind"] == "partial"


def test_ordinal_regression_fits_and_handles_degenerate_data():
    answers = simulate_study(40, 5, seed=3).web().answers()
    fit = ordinal_regression(answers)
    assert fit.fitted and {"question_Q2", "reference_female", "log_response_time"} <= set(fit.terms)
    assert "same_gender left out: constant" in fit.note          # the simulated design pairs one gender only
    assert np.isfinite(fit.coefficients["p_value"]).all()
    assert np.all(np.diff(fit.thresholds) > 0)
    constant = answers.assign(recoded=4)
    degenerate = ordinal_regression(constant)
    assert not degenerate.fitted and "only 1 answer level" in degenerate.note
    few = ordinal_regression(answers.head(4))
    assert not few.fitted and few.note


def test_analyze_and_plain_summary():
    analysis = analyze(paper_answers())
    assert set(analysis.recognition) == {"Q1", "Q2"}
    headline = analysis.headline()
    assert headline["questions"]["Q2"]["interval"] == list(analysis.recognition["Q2"].interval)
    text = " ".join(plain_summary(analysis))
    assert "78 of 128 answers, 60.9 %" in text and "21.1 %" in text and "66 of 128 answers, 51.6 %" in text
    assert "more often than chance" in text
    only_q2 = analyze(paper_answers().query("question == 'Q2'"))
    assert set(only_q2.recognition) == {"Q2"} and "no answers to Q1" in only_q2.notes
