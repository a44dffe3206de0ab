"""Statistics of a study's answers (paper, section 5.2), with a plain-language summary.

All functions take the long answer table of `GaitWeb.answers()` (one row per answer, ``recoded`` 1–7,
1 = own gait much better). *Recognition* means recoded ≤ 3: the participant preferred their own gait.

Null hypothesis of the exact binomial test (``null``, a parameter everywhere):

* ``"uniform"`` (default): a participant who cannot tell the gaits apart answers uniformly over the
  seven levels, so P(recoded ≤ 3) = 3/7 ≈ 0.4286; the test uses all n answers.
* ``"non-neutral"``: a participant who cannot tell the gaits apart is as likely to lean towards either
  video, so among the answers that are not 4, P(recoded ≤ 3) = 0.5; the test uses only those answers.

``chance`` overrides the level of either null. The accuracy and its Wilson interval are always over all
n answers of the question; the test is two-sided unless ``alternative`` says otherwise.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
from scipy.stats import binomtest, chi2_contingency
from sklearn.metrics import cohen_kappa_score
from statsmodels.stats.proportion import proportion_confint

from motion.errors import GaitwebError, NotEnoughDataError

from .recode import LEVELS, NEUTRAL, QUESTIONS, RECODED_LABELS, LabelRule

NULLS = {
    "uniform": ("answers uniform over the 7 levels, so P(recoded <= 3) = 3/7", 3 / 7),
    "non-neutral": ("no lean either way among non-neutral answers, so P(recoded <= 3 | recoded != 4) = 1/2",
                    0.5),
}
RECOGNIZED_MAX = 3
DEFAULT_RULE = LabelRule()
STRONGEST = 1


def _question_answers(answers: pd.DataFrame, question: str) -> pd.DataFrame:
    if question not in QUESTIONS:
        raise GaitwebError(f"question {question!r} is not one of {', '.join(QUESTIONS)}")
    return answers[answers["question"] == question]


# ---------------------------------------------------------------------- recognition
@dataclass(frozen=True)
class Recognition:
    """Recognition of one's own gait for one question: share recoded ≤ 3, interval and exact test."""

    question: str
    n: int
    k: int
    accuracy: float
    interval: tuple[float, float]
    confidence: float
    n_strongest: int
    share_strongest: float
    null: str
    null_description: str
    chance: float
    test_n: int
    alternative: str
    p_value: float

    def headline(self) -> dict:
        """The summary.json entry: n, accuracy, interval [lo, hi], p_value, share_strongest, and context."""
        out = asdict(self)
        out["interval"] = list(self.interval)
        return out


def recognition(answers: pd.DataFrame, question: str, *, null: str = "uniform", chance: float | None = None,
                alternative: str = "two-sided", confidence: float = 0.95) -> Recognition:
    """Accuracy (share of recoded ≤ 3) with a Wilson interval and an exact binomial test against ``null``."""
    if null not in NULLS:
        raise GaitwebError(f"null {null!r} is not one of {', '.join(NULLS)}")
    if alternative not in ("two-sided", "greater", "less"):
        raise GaitwebError(f"alternative {alternative!r} is not two-sided, greater or less")
    recoded = _question_answers(answers, question)["recoded"].to_numpy(dtype=int)
    n = len(recoded)
    if n == 0:
        raise NotEnoughDataError(f"no answers to {question}")
    k = int((recoded <= RECOGNIZED_MAX).sum())
    strongest = int((recoded == STRONGEST).sum())
    low, high = proportion_confint(k, n, alpha=1 - confidence, method="wilson")
    description, default_chance = NULLS[null]
    level = default_chance if chance is None else float(chance)
    if not 0 < level < 1:
        raise GaitwebError(f"chance level {level} must lie strictly between 0 and 1")
    test_n = n if null == "uniform" else int((recoded != NEUTRAL).sum())
    p_value = binomtest(k, test_n, level, alternative=alternative).pvalue if test_n else float("nan")
    return Recognition(question=question, n=n, k=k, accuracy=k / n, interval=(float(low), float(high)),
                       confidence=confidence, n_strongest=strongest, share_strongest=strongest / n, null=null,
                       null_description=description, chance=level, test_n=test_n, alternative=alternative,
                       p_value=float(p_value))


def likert_table(answers: pd.DataFrame) -> pd.DataFrame:
    """Counts and shares of each recoded level per question (paper, Figure 3)."""
    table = pd.crosstab(pd.Categorical(answers["recoded"], categories=LEVELS),
                        pd.Categorical(answers["question"], categories=list(QUESTIONS)), dropna=False)
    table.index = pd.Index(LEVELS, name="recoded")
    table.columns = [str(c) for c in table.columns]
    out = pd.DataFrame({"meaning": [RECODED_LABELS[level] for level in LEVELS]}, index=table.index)
    for question in QUESTIONS:
        total = table[question].sum()
        out[f"{question}_count"] = table[question].astype(int)
        out[f"{question}_share"] = table[question] / total if total else np.nan
    return out


# ---------------------------------------------------------------------- reference effect
@dataclass
class ReferenceEffect:
    """Does recognition depend on which reference gait was shown? ``method`` says which test was used."""

    question: str
    method: str
    statistic: float
    df: int
    p_value: float
    note: str
    per_reference: pd.DataFrame

    def headline(self) -> dict:
        return {"question": self.question, "method": self.method, "statistic": self.statistic, "df": self.df,
                "p_value": self.p_value, "note": self.note}


def reference_effect(answers: pd.DataFrame, question: str = "Q2") -> ReferenceEffect:
    """GEE logistic model recognized ~ reference, participants as groups; chi-square test when GEE can't fit.

    GEE needs each reference to be recognized by some but not all of its judges (otherwise the
    logistic coefficients diverge) and more participants than coefficients (the sandwich covariance has
    rank at most the number of groups). When either fails, or the fit does not converge, the
    reference × recognized contingency table gets Pearson's chi-square test instead.
    """
    data = _question_answers(answers, question)[["participant", "reference", "recoded"]].copy()
    data["recognized"] = (data["recoded"] <= RECOGNIZED_MAX).astype(int)
    per_reference = (data.groupby("reference")["recognized"].agg(n="size", recognized="sum")
                     .assign(rate=lambda t: t["recognized"] / t["n"]).reset_index())
    if len(per_reference) < 2:
        raise NotEnoughDataError(f"{question}: a reference effect needs at least two reference gaits")
    n_params = len(per_reference)
    n_groups = data["participant"].nunique()
    separated = ((per_reference["recognized"] == 0) | (per_reference["recognized"] == per_reference["n"])).any()
    if separated:
        reason = "some reference gaits were recognized by all or by none of their judges (separation)"
    elif n_groups <= n_params:
        reason = f"{n_groups} participants are too few for {n_params} coefficients"
    else:
        gee = _gee_reference_test(data)
        if isinstance(gee, ReferenceEffect):
            gee.per_reference = per_reference
            gee.question = question
            return gee
        reason = gee
    return _chi_square_reference_test(data, per_reference, question, f"GEE not used: {reason}")


def _gee_reference_test(data: pd.DataFrame) -> ReferenceEffect | str:
    """Wald test of all reference terms of a GEE logistic fit, or the reason it failed."""
    import statsmodels.formula.api as smf
    from statsmodels.genmod.cov_struct import Exchangeable
    from statsmodels.genmod.families import Binomial
    from statsmodels.tools.sm_exceptions import ConvergenceWarning

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", ConvergenceWarning)
            warnings.simplefilter("ignore", RuntimeWarning)
            fit = smf.gee("recognized ~ C(reference)", groups="participant", data=data, family=Binomial(),
                          cov_struct=Exchangeable()).fit()
            terms = fit.wald_test_terms(skip_single=False, scalar=True).table
    except (ConvergenceWarning, np.linalg.LinAlgError, ValueError) as err:
        return f"the GEE fit failed ({type(err).__name__}: {str(err).splitlines()[0]})"
    row = terms.loc["C(reference)"]
    statistic, p_value, df = float(row["statistic"]), float(row["pvalue"]), int(row["df_constraint"])
    if not (np.isfinite(statistic) and np.isfinite(p_value)):
        return "the GEE Wald test was not finite"
    return ReferenceEffect(question="", method="GEE logistic (exchangeable, participant groups), Wald test",
                           statistic=statistic, df=df, p_value=p_value,
                           note=f"{data['participant'].nunique()} participant groups", per_reference=pd.DataFrame())


def _chi_square_reference_test(data: pd.DataFrame, per_reference: pd.DataFrame, question: str,
                               note: str) -> ReferenceEffect:
    table = pd.crosstab(data["reference"], data["recognized"]).reindex(columns=[0, 1], fill_value=0)
    if (table.sum(axis=0) == 0).any():
        return ReferenceEffect(question, "none", float("nan"), 0, float("nan"),
                               f"{note}; every answer was on one side of the threshold, nothing to test",
                               per_reference)
    result = chi2_contingency(table.to_numpy())
    small = float((result.expected_freq < 5).mean())
    if small > 0.2:
        note += f"; {small:.0%} of expected counts are below 5, so the chi-square p-value is approximate"
    return ReferenceEffect(question, "Pearson chi-square test of reference x recognized",
                           float(result.statistic), int(result.dof), float(result.pvalue), note, per_reference)


# ---------------------------------------------------------------------- asymmetry
@dataclass
class Asymmetry:
    """Pairs judged in both directions (i judged j and j judged i in the same study)."""

    question: str
    n_pairs: int
    agreement: float
    kappa: float
    weighted_kappa: float
    note: str
    pairs: pd.DataFrame = field(repr=False)

    @property
    def asymmetric(self) -> pd.DataFrame:
        return self.pairs[self.pairs["kind"] != "symmetric"]

    def headline(self) -> dict:
        return {"question": self.question, "n_pairs": self.n_pairs, "agreement": self.agreement,
                "kappa": self.kappa, "weighted_kappa": self.weighted_kappa,
                "n_asymmetric": int(len(self.asymmetric)),
                "n_opposite": int((self.pairs["kind"] == "opposite").sum()) if self.n_pairs else 0,
                "note": self.note}


def asymmetry(answers: pd.DataFrame, rule: LabelRule = DEFAULT_RULE) -> Asymmetry:
    """Agreement of the two directions' labels (``rule``), Cohen's kappa and the asymmetric pairs.

    ``kind`` is "symmetric" (same label both ways), "opposite" (similar one way, dissimilar the other)
    or "partial" (labelled one way only). ``weighted_kappa`` (quadratic) compares the recoded answers.
    """
    data = _question_answers(answers, rule.question)
    keyed = data.set_index(["study", "participant", "reference"])["recoded"]
    reverse = keyed.copy()
    reverse.index = reverse.index.set_names(["study", "reference", "participant"]).reorder_levels(
        ["study", "participant", "reference"])
    both = pd.concat({"ab": keyed, "ba": reverse}, axis=1, join="inner").reset_index()
    both = both[both["participant"] < both["reference"]].rename(
        columns={"participant": "gait_a", "reference": "gait_b"}).reset_index(drop=True)
    names = {1: "dissimilar", -1: "similar"}
    for column in ("ab", "ba"):
        labels = rule.label_series(both[column]) if len(both) else pd.Series(dtype="Int64")
        both[f"label_{column}"] = [names.get(v, "none") if v is not pd.NA else "none" for v in labels]
    kinds = np.where(both["label_ab"] == both["label_ba"], "symmetric",
                     np.where((both["label_ab"] != "none") & (both["label_ba"] != "none"), "opposite", "partial"))
    both["kind"] = kinds
    both = both.rename(columns={"ab": "recoded_ab", "ba": "recoded_ba"})
    n_pairs = len(both)
    note = ""
    if n_pairs == 0:
        return Asymmetry(rule.question, 0, float("nan"), float("nan"), float("nan"),
                         "no pair was judged in both directions", both)
    agreement = float((both["kind"] == "symmetric").mean())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        kappa = float(cohen_kappa_score(both["label_ab"], both["label_ba"]))
        weighted = float(cohen_kappa_score(both["recoded_ab"], both["recoded_ba"], weights="quadratic",
                                           labels=list(LEVELS)))
    if not np.isfinite(kappa):
        note = "kappa undefined: both directions used a single label category"
    return Asymmetry(rule.question, n_pairs, agreement, kappa, weighted, note, both)


# ---------------------------------------------------------------------- ordinal regression
@dataclass
class OrdinalFit:
    """Ordered-logit regression of the recoded answers; ``fitted`` False with a ``note`` when degenerate."""

    fitted: bool
    note: str
    n: int
    terms: list[str]
    coefficients: pd.DataFrame = field(repr=False)
    thresholds: list[float] = field(default_factory=list)

    def headline(self) -> dict:
        out = {"fitted": self.fitted, "note": self.note, "n": self.n, "terms": self.terms}
        if self.fitted:
            out["coefficients"] = self.coefficients.reset_index().to_dict("records")
        return out


def ordinal_predictors(answers: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """The design matrix: Q2 indicator, female reference, same gender of participant and reference, log
    response time.

    Predictors that are missing for some answers or constant are left out (and named in the notes).
    """
    columns, notes = {}, []
    candidates = {"question_Q2": (answers["question"] == "Q2").astype(float)}
    if "reference_gender" in answers.columns and answers["reference_gender"].notna().all():
        candidates["reference_female"] = (answers["reference_gender"] == "female").astype(float)
    else:
        notes.append("reference_female left out: reference genders not known for every answer")
    if {"gender", "reference_gender"} <= set(answers.columns) and answers[["gender", "reference_gender"]].notna().all(
            axis=None):
        candidates["same_gender"] = (answers["gender"] == answers["reference_gender"]).astype(float)
    else:
        notes.append("same_gender left out: genders not known for every answer")
    if "response_time_s" in answers.columns and answers["response_time_s"].notna().all():
        candidates["log_response_time"] = np.log1p(answers["response_time_s"].astype(float))
    else:
        notes.append("log_response_time left out: response times not known for every answer")
    for name, values in candidates.items():
        if values.nunique() > 1:
            columns[name] = values.to_numpy()
        else:
            notes.append(f"{name} left out: constant")
    return pd.DataFrame(columns, index=answers.index), notes


def ordinal_regression(answers: pd.DataFrame) -> OrdinalFit:
    """statsmodels OrderedModel (logit) of recoded answers on `ordinal_predictors`; degenerate data → a note."""
    from statsmodels.miscmodels.ordinal_model import OrderedModel
    from statsmodels.tools.sm_exceptions import ConvergenceWarning, HessianInversionWarning

    n = len(answers)
    exog, notes = ordinal_predictors(answers)
    levels = sorted(answers["recoded"].unique())
    empty = pd.DataFrame(columns=["coef", "std_err", "z", "p_value", "odds_ratio"])
    if len(levels) < 3:
        return OrdinalFit(False, "; ".join([f"only {len(levels)} answer level(s) used: nothing to order",
                                            *notes]), n, [], empty)
    if exog.empty:
        return OrdinalFit(False, "; ".join(["no predictor varies", *notes]), n, [], empty)
    if n <= exog.shape[1] + len(levels):
        return OrdinalFit(False, f"{n} answers are too few for {exog.shape[1]} predictors and "
                                 f"{len(levels) - 1} thresholds", n, list(exog.columns), empty)
    endog = pd.Series(pd.Categorical(answers["recoded"], categories=levels, ordered=True), index=answers.index)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", ConvergenceWarning)
            warnings.simplefilter("error", HessianInversionWarning)
            warnings.simplefilter("ignore", RuntimeWarning)
            result = OrderedModel(endog, exog, distr="logit").fit(method="bfgs", disp=False, maxiter=2000)
    except (ConvergenceWarning, HessianInversionWarning, np.linalg.LinAlgError, ValueError) as err:
        return OrdinalFit(False, "; ".join([f"the ordered-logit fit failed ({type(err).__name__})", *notes]),
                          n, list(exog.columns), empty)
    names = list(exog.columns)
    table = pd.DataFrame({"coef": result.params[names], "std_err": result.bse[names],
                          "z": result.tvalues[names], "p_value": result.pvalues[names]})
    table["odds_ratio"] = np.exp(table["coef"])
    table.index.name = "term"
    if not np.isfinite(table[["std_err", "p_value"]].to_numpy()).all():
        notes.insert(0, "standard errors not finite (near-separation): read the coefficients with care")
    notes.append("answers are treated as independent (no participant random effect)")
    cuts = np.asarray(result.params[len(names):], dtype=float)
    thresholds = list(np.concatenate([cuts[:1], cuts[:1] + np.cumsum(np.exp(cuts[1:]))]))
    return OrdinalFit(True, "; ".join(notes), n, names, table, thresholds)


# ---------------------------------------------------------------------- everything at once
@dataclass
class Analysis:
    """Every statistic of a study's answers; `plain_summary` says what they mean."""

    n_answers: int
    n_participants: int
    n_gaits: int
    studies: list[str]
    recognition: dict[str, Recognition]
    likert: pd.DataFrame
    reference: dict[str, ReferenceEffect]
    asymmetry: Asymmetry
    ordinal: OrdinalFit
    rule: LabelRule
    notes: list[str] = field(default_factory=list)

    def headline(self) -> dict:
        """The content of summary.json."""
        return {
            "n_answers": self.n_answers, "n_participants": self.n_participants, "n_gaits": self.n_gaits,
            "studies": self.studies,
            "label_rule": asdict(self.rule),
            "questions": {q: r.headline() for q, r in self.recognition.items()},
            "reference_effect": {q: r.headline() for q, r in self.reference.items()},
            "asymmetry": self.asymmetry.headline(),
            "ordinal_regression": self.ordinal.headline(),
            "notes": self.notes,
        }


def analyze(answers: pd.DataFrame, *, rule: LabelRule = DEFAULT_RULE, null: str = "uniform",
            chance: float | None = None, alternative: str = "two-sided") -> Analysis:
    """All statistics for the questions present in ``answers``."""
    if answers.empty:
        raise NotEnoughDataError("no answers to analyse")
    present = [q for q in QUESTIONS if (answers["question"] == q).any()]
    notes = [f"no answers to {q}" for q in QUESTIONS if q not in present]
    recognitions = {q: recognition(answers, q, null=null, chance=chance, alternative=alternative) for q in present}
    references = {}
    for question in present:
        try:
            references[question] = reference_effect(answers, question)
        except NotEnoughDataError as err:
            notes.append(str(err))
    if rule.question in present:
        asym = asymmetry(answers, rule)
    else:
        asym = Asymmetry(rule.question, 0, float("nan"), float("nan"), float("nan"),
                         f"no answers to {rule.question}", pd.DataFrame())
    gaits = set(answers["participant"]) | set(answers["reference"])
    return Analysis(n_answers=len(answers), n_participants=answers["participant"].nunique(), n_gaits=len(gaits),
                    studies=sorted(answers["study"].unique()), recognition=recognitions,
                    likert=likert_table(answers), reference=references, asymmetry=asym,
                    ordinal=ordinal_regression(answers), rule=rule, notes=notes)


def _percent(x: float) -> str:
    return f"{100 * x:.1f} %"


def _p(p: float) -> str:
    if not np.isfinite(p):
        return "p not defined"
    return "p < 0.0001" if p < 1e-4 else f"p = {p:.4f}"


def plain_summary(analysis: Analysis) -> list[str]:
    """Plain-language paragraphs: what the numbers say, with their uncertainty, for a reader of the report."""
    lines = [f"{analysis.n_participants} participants gave {analysis.n_answers} answers about "
             f"{analysis.n_gaits} gaits (studies: {', '.join(analysis.studies)})."]
    for question, r in analysis.recognition.items():
        tested_share = r.k / r.test_n if r.test_n else float("nan")
        verdict = ("they recognized their own gait more often than chance" if r.p_value < 0.05
                   and tested_share > r.chance
                   else "they preferred their own gait less often than chance" if r.p_value < 0.05
                   else "their recognition is not distinguishable from chance")
        lines.append(
            f"{question} ({QUESTIONS[question]!r}): participants preferred their own gait (recoded 1-3) in "
            f"{r.k} of {r.n} answers, {_percent(r.accuracy)} (95 % Wilson interval {_percent(r.interval[0])} to "
            f"{_percent(r.interval[1])}); {r.n_strongest} answers ({_percent(r.share_strongest)}) were the "
            f"strongest, 'own much better'. Against the null of {r.null_description} (chance "
            f"{_percent(r.chance)}, {r.test_n} answers tested), an exact {r.alternative} binomial test gives "
            f"{_p(r.p_value)}: {verdict}.")
    for question, effect in analysis.reference.items():
        if effect.method == "none":
            lines.append(f"{question}: whether recognition depends on the reference gait could not be tested "
                         f"({effect.note}).")
            continue
        depends = "depends" if effect.p_value < 0.05 else "shows no detectable dependence"
        lines.append(f"{question}: recognition {depends} on which reference gait was shown "
                     f"({effect.method}: statistic {effect.statistic:.2f}, df {effect.df}, {_p(effect.p_value)}"
                     f"{'; ' + effect.note if effect.note else ''}).")
    a = analysis.asymmetry
    if a.n_pairs:
        lines.append(f"{a.n_pairs} pairs were judged in both directions ({a.question}); the two directions gave "
                     f"the same label in {_percent(a.agreement)} of them (Cohen's kappa {a.kappa:.2f}, quadratic "
                     f"weighted kappa on the answers {a.weighted_kappa:.2f}); {len(a.asymmetric)} pairs are "
                     f"asymmetric. Similarity judged this way is {'largely' if a.agreement >= 0.5 else 'not'} "
                     f"symmetric.{' ' + a.note if a.note else ''}")
    else:
        lines.append(f"No pair was judged in both directions ({a.question}), so asymmetry could not be measured.")
    o = analysis.ordinal
    if o.fitted:
        effects = "; ".join(f"{term}: odds ratio {row.odds_ratio:.2f} ({_p(row.p_value)})"
                            for term, row in o.coefficients.iterrows())
        lines.append("Ordered-logit regression of the recoded answers (an odds ratio above 1 means answers "
                     f"towards 'reference better'): {effects}.{' Notes: ' + o.note if o.note else ''}")
    else:
        lines.append(f"The ordinal regression was not fitted: {o.note}.")
    lines.extend(analysis.notes)
    return lines
