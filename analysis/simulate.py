"""Simulated participants: a generative model of people judging gait pairs, for testing and power analysis.

The model (every symbol is a field of `ParticipantModel`):

1. **Gaits.** Every participant contributes one gait (the paper's design: the participants are the
   gait database). A gait has a hidden perceptual embedding ``e``: the z-scored style parameters of a
   procedural walker (`motion.walker.WalkerParams`, body proportions left out because the videos show
   every motion on the participant's own avatar; stride as a share of height), scaled by the per-
   parameter perceptual ``weights`` (W, default `PERCEPTUAL_WEIGHTS`) and by 1/√k — or, with
   ``source="latent"``, a standard normal vector in ``latent_dims`` dimensions.
2. **Who judges whom.** Participant p judges ``gaits_per_gender`` other gaits of their own gender,
   drawn without replacement, each on a screen with their own gait on a random side.
3. **Perceived distance.** d(p, j) = ‖S_p (e_p − e_j)‖ with the judge's own-gait salience
   S_p = diag(1 + ``self_salience`` · |z_p|) / (1 + ``self_salience`` · √(2/π)), z_p the judge's own
   z-scored embedding: what is unusual in one's own walk is what one looks for in the avatar. The trial's
   perceived distance is d̃ = d + ε, ε ~ N(0, ``distance_noise`` · σ_d), σ_d the spread (sd) of d over all
   ordered same-gender pairs.
4. **Answer.** The recoded latent η = ``slope`` · s_p · (θ_p − d̃) / σ_d, with θ_p = θ + c_p σ_d: θ the
   ``threshold_quantile`` quantile of d over the same-gender pairs, c_p ~ N(0, ``criterion_sd``) the
   judge's own criterion (signal detection theory: observers differ in how much difference they still
   accept). Near gaits push towards 7 (reference accepted as own), far ones towards 1. The participant-
   specific sensitivity s_p ~ LogNormal(0, ``sensitivity_sd``) makes some judges more decided than others,
   so p→j and j→p differ (asymmetry; salience and criterion add to it).
   On the screen the latent is +η with the own gait on the left and −η on the right, minus the
   participant's side bias b_p ~ N(``side_bias``, ``side_bias_sd``) (b > 0 pulls towards "Left much
   better"). The raw screen value follows an ordered logit with ``cutpoints``: P(raw ≤ k) = σ(c_k − L).
   With probability ``lapse`` the answer is instead uniform over 1–7 (inattention).
5. **Two questions.** Q2 ("depicts your gait") uses η; Q1 ("better depiction of yourself") uses
   ``q1_weight`` · η + N(0, ``q1_noise``) (appearance and taste blur it), on the same screen.
6. **Response time.** log t ~ N(log ``rt_median_s`` − ``rt_speedup`` · |L|, ``rt_sd_log``): clear
   differences are answered faster. ``answered_at`` follows from one session per participant, each
   pair's videos (``video_s``) before its Q1 answer, then Q2.

Why unequal weights, own-gait salience and individual criteria (the defaults since issue 11; before,
every parameter weighed 1 and every judge shared θ, which makes a plain distance threshold on the style
parameters the judges' own rule, so no learned pair model could beat it except by chance):

* One population sd of a parameter is not equally visible. A sd of stance fraction is 1.5 % of the cycle
  (~16 ms), of asymmetry 3 %; a sd of arm swing is 8° of shoulder range, of trunk lean 2°. Observers who
  recognize friends from point-light walkers name speed, rhythm, arm swing, bounciness and step length as
  their cues (Cutting & Kozlowski 1977, *Bull. Psychon. Soc.* 9:353); gender and identity judgements rest
  on dynamic cues such as the lateral sway of hips and shoulders (Mather & Murdoch 1994, *Proc. R. Soc. B*
  258:273; Troje 2002, *J. Vision* 2:371), and kinematics carry identity beyond body structure (Troje,
  Westhoff & Lavrov 2005, *Percept. Psychophys.* 67:667). `PERCEPTUAL_WEIGHTS` puts those parameters in a
  high tier, the visible but secondary ones in a middle tier, and the ones whose population spread is a
  few milliseconds or degrees in a low tier. The tiers are an ordinal modelling choice motivated by these
  studies, not weights estimated from them.
* People recognize their own walk from point-light displays (Beardsworth & Buckner 1981, *Bull. Psychon.
  Soc.* 18:19; Loula et al. 2005, *J. Exp. Psychol. Hum. Percept. Perform.* 31:210; Jokisch, Daum & Troje
  2006, *Perception* 35:911), so a judge compares the avatar with their own gait, not with an average one:
  own-gait salience (step 3).
* Observers differ in response criterion as well as sensitivity (signal detection theory; Green & Swets
  1966): the per-judge criterion c_p (step 4).

`equal_perception` restores the earlier equal-weight judges (no salience, one criterion), the case where
nothing can beat the distance threshold on the style parameters; `selective_perception` is the other
extreme (judges who see only some parameters).

The answers come out as the study stores them (raw screen value + own_side, in the tidy responses CSV
of docs/responses-csv.md); the hidden quantities are kept apart in ``SimulatedStudy.truth``.
`power_curve` runs part B's cross-validation (`analysis.evaluation`) on simulated studies of growing size.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.special import expit

from motion.errors import GaitwebError
from motion.walker import WalkerParams, generate_walker

from .gaitweb import GaitWeb

PERCEPTUAL_PARAMETERS = (
    "cadence_steps_s", "stride_ratio", "stance_fraction", "step_width_m", "toe_out_deg", "hip_flexion_bias_deg",
    "knee_stance_flexion_deg", "knee_swing_flexion_deg", "ankle_pushoff_deg", "arm_swing_deg",
    "arm_abduction_deg", "elbow_flexion_deg", "elbow_swing_deg", "pelvis_rotation_deg", "pelvis_tilt_deg",
    "pelvis_obliquity_deg", "thorax_rotation_deg", "trunk_lean_deg", "lateral_sway_m", "head_bob_deg",
    "asymmetry",
)
PERCEPTUAL_TIERS: dict[float, tuple[str, ...]] = {
    1.0: ("cadence_steps_s", "stride_ratio", "arm_swing_deg", "lateral_sway_m", "trunk_lean_deg",
          "knee_stance_flexion_deg"),
    0.5: ("step_width_m", "toe_out_deg", "knee_swing_flexion_deg", "arm_abduction_deg", "elbow_flexion_deg",
          "elbow_swing_deg", "pelvis_rotation_deg", "pelvis_obliquity_deg", "thorax_rotation_deg", "head_bob_deg"),
    0.2: ("stance_fraction", "hip_flexion_bias_deg", "ankle_pushoff_deg", "pelvis_tilt_deg", "asymmetry"),
}
"""Perceptual weight tiers (per population sd of each parameter; see the module docstring): speed, rhythm,
step length, arm swing, lateral sway, posture and bounce (stance knee flexion) high; visible secondary
movements middle; parameters whose spread is a few ms or degrees of a barely visible joint low."""
PERCEPTUAL_WEIGHTS: dict[str, float] = {name: weight for weight, names in PERCEPTUAL_TIERS.items() for name in names}
SOURCES = ("walker", "latent")
FEATURES = ("descriptor", "params", "embedding")


@dataclass(frozen=True)
class ParticipantModel:
    """Parameters of the simulated judges (see the module docstring for the model).

    The defaults roughly reproduce the paper's answer shares with walker gaits (measured on 400
    simulated participants: Q2 62 % recoded ≤ 3, 25 % strongest, 11 % neutral; Q1 54 %; the equal judges of
    `equal_perception` 61 %, 25 %, 11 %, 56 %).
    """

    slope: float = 1.5
    threshold_quantile: float = 0.22
    cutpoints: tuple[float, ...] = (-3.0, -1.0, -0.35, 0.35, 1.0, 2.5)
    distance_noise: float = 0.5
    sensitivity_sd: float = 0.25
    side_bias: float = 0.2
    side_bias_sd: float = 0.2
    lapse: float = 0.05
    q1_weight: float = 0.6
    q1_noise: float = 0.8
    rt_median_s: float = 4.0
    rt_sd_log: float = 0.35
    rt_speedup: float = 0.15
    video_s: float = 12.0
    weights: Mapping[str, float] = field(default_factory=lambda: dict(PERCEPTUAL_WEIGHTS))
    self_salience: float = 0.5
    criterion_sd: float = 0.3

    def __post_init__(self) -> None:
        cuts = np.asarray(self.cutpoints, dtype=float)
        if cuts.shape != (6,) or not np.all(np.diff(cuts) > 0):
            raise GaitwebError(f"cutpoints must be 6 increasing numbers, got {self.cutpoints}")
        if not 0 < self.threshold_quantile < 1:
            raise GaitwebError(f"threshold_quantile must lie in (0, 1), got {self.threshold_quantile}")
        if not 0 <= self.lapse <= 1:
            raise GaitwebError(f"lapse must be a probability, got {self.lapse}")
        if self.self_salience < 0 or self.criterion_sd < 0:
            raise GaitwebError(f"self_salience and criterion_sd must be ≥ 0, got {self.self_salience}, "
                               f"{self.criterion_sd}")
        unknown = set(self.weights) - set(PERCEPTUAL_PARAMETERS)
        if unknown:
            raise GaitwebError(f"unknown perceptual parameters in weights: {', '.join(sorted(unknown))}")


def equal_perception(base: ParticipantModel | None = None) -> ParticipantModel:
    """The judges before issue 11: every style parameter weighs 1, no own-gait salience, one shared
    criterion. Their rule is a plain distance on the style parameters, so a distance threshold on those is
    already optimal: the ceiling case for any learned pair model."""
    base = base or ParticipantModel()
    return replace(base, weights=dict.fromkeys(PERCEPTUAL_PARAMETERS, 1.0), self_salience=0.0, criterion_sd=0.0)


def selective_perception(perceived: Sequence[str], base: ParticipantModel | None = None) -> ParticipantModel:
    """Judges who perceive only the ``perceived`` style parameters (weight 1; the others 0), otherwise the
    equal judges of `equal_perception` unless ``base`` says otherwise: the extreme case where a learned
    pair metric can beat a distance threshold that weighs every feature alike."""
    unknown = set(perceived) - set(PERCEPTUAL_PARAMETERS)
    if unknown:
        raise GaitwebError(f"unknown perceptual parameters: {', '.join(sorted(unknown))}")
    base = base or equal_perception()
    return replace(base, weights={name: float(name in perceived) for name in PERCEPTUAL_PARAMETERS})


@dataclass
class SimulatedGaits:
    """The simulated gait pool: ids, genders, hidden embeddings and (for walkers) their parameters."""

    ids: list[str]
    genders: np.ndarray
    embedding: np.ndarray
    params: list[WalkerParams] | None = None
    parameter_table: np.ndarray | None = None

    def features(self, kind: str = "descriptor", *, seed: int = 0, noise: float = 0.3) -> np.ndarray:
        """What a classifier gets to see of each gait.

        ``descriptor``: the paper's 24 numbers of the generated walk (`analysis.descriptor.describe`);
        ``params``: the z-scored walker parameters plus N(0, ``noise``) measurement noise;
        ``embedding``: the hidden embedding itself plus the same noise (an optimistic upper bound).
        """
        if kind not in FEATURES:
            raise GaitwebError(f"features must be one of {', '.join(FEATURES)}, got {kind!r}")
        rng = np.random.default_rng(seed)
        if kind == "embedding":
            base = self.embedding * np.sqrt(self.embedding.shape[1])
            return base + rng.normal(0.0, noise, base.shape)
        if self.params is None:
            raise GaitwebError(f"features={kind!r} needs walker gaits (source='walker')")
        if kind == "params":
            return self.parameter_table + rng.normal(0.0, noise, self.parameter_table.shape)
        from .descriptor import describe

        return np.vstack([describe(generate_walker(p)) for p in self.params])


def perceptual_parameters(params: WalkerParams) -> np.ndarray:
    """The style parameters a viewer sees on their own avatar (stride relative to height)."""
    values = params.as_dict() | {"stride_ratio": params.stride_length_m / params.height_m}
    return np.array([values[name] for name in PERCEPTUAL_PARAMETERS], dtype=float)


def _zscore(table: np.ndarray) -> np.ndarray:
    spread = table.std(axis=0)
    return (table - table.mean(axis=0)) / np.where(spread > 0, spread, 1.0)


def make_gaits(n: int, seed: int = 0, *, source: str = "walker", model: ParticipantModel | None = None,
               latent_dims: int = 6) -> SimulatedGaits:
    """``n`` gaits with balanced genders (shuffled) and their perceptual embeddings."""
    if n < 2:
        raise GaitwebError(f"a simulated study needs at least 2 participants, got {n}")
    if source not in SOURCES:
        raise GaitwebError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
    model = model or ParticipantModel()
    rng = np.random.default_rng(seed)
    genders = rng.permutation(np.where(np.arange(n) % 2 == 0, "female", "male"))
    ids = [f"P{i + 1:03d}" for i in range(n)]
    if source == "latent":
        return SimulatedGaits(ids, genders, rng.standard_normal((n, latent_dims)) / np.sqrt(latent_dims))
    params = [WalkerParams.random(int(s), str(g)) for s, g in zip(rng.integers(0, 2**31, n), genders, strict=True)]
    table = _zscore(np.vstack([perceptual_parameters(p) for p in params]))
    weights = np.array([model.weights.get(name, 1.0) for name in PERCEPTUAL_PARAMETERS])
    return SimulatedGaits(ids, genders, table * weights / np.sqrt(len(weights)), params, table)


@dataclass
class SimulatedStudy:
    """Answers as the study stores them, the hidden truth per trial, and the gaits behind them."""

    answers: pd.DataFrame
    truth: pd.DataFrame
    gaits: SimulatedGaits
    model: ParticipantModel

    def web(self) -> GaitWeb:
        return GaitWeb.from_answers(self.answers, source="simulation")

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the tidy responses CSV (docs/responses-csv.md)."""
        path = Path(path)
        self.answers.to_csv(path, index=False)
        return path

    def write_motions(self, folder: str | os.PathLike) -> list[Path]:
        """Write every walker gait as ``<id>.bvh`` into ``folder`` (the `--motions` folder of training)."""
        if self.gaits.params is None:
            raise GaitwebError("latent gaits have no motion to write (use source='walker')")
        from motion.formats.bvh import write_bvh

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        paths = [folder / f"{gait_id}.bvh" for gait_id in self.gaits.ids]
        for params, path in zip(self.gaits.params, paths, strict=True):
            write_bvh(generate_walker(params), path)
        return paths


def _ordered_logit_draw(latent: np.ndarray, cutpoints: np.ndarray, uniform: np.ndarray) -> np.ndarray:
    """Sample levels 1–7 with P(level ≤ k) = σ(c_k − latent), by inverting the CDF at ``uniform``."""
    cdf = expit(cutpoints[None, :] - latent[:, None])
    return 1 + (uniform[:, None] > cdf).sum(axis=1)


STUDY_START = pd.Timestamp("2017-03-01T09:00:00Z")


def _answer_times(answers: pd.DataFrame, model: ParticipantModel) -> pd.Series:
    """ISO timestamps as the study stores them: one session per participant, 20 min apart, each pair's
    videos (``video_s``) followed by its answers, in trial and question order."""
    step = pd.to_timedelta(answers["response_time_s"], unit="s") + pd.to_timedelta(
        np.where(answers["question"] == "Q1", model.video_s, 0.0), unit="s")
    session = pd.to_timedelta(answers["participant"].rank(method="dense").to_numpy() * 20, unit="min")
    stamps = STUDY_START + session + step.groupby(answers["participant"]).cumsum()
    return stamps.dt.strftime("%Y-%m-%dT%H:%M:%S.%f") + "+00:00"


def own_gait_salience(embedding: np.ndarray, strength: float) -> np.ndarray:
    """Per judge and dimension, how much a difference there counts (step 3 of the model): 1 + ``strength``
    · |z| of the judge's own z-scored embedding, normalized so that a typical dimension counts 1."""
    spread = embedding.std(axis=0)
    z = np.divide(embedding - embedding.mean(axis=0), spread, out=np.zeros_like(embedding), where=spread > 0)
    return (1.0 + strength * np.abs(z)) / (1.0 + strength * np.sqrt(2.0 / np.pi))


def judged_distances(embedding: np.ndarray, salience: np.ndarray, judge: np.ndarray,
                     reference: np.ndarray) -> np.ndarray:
    """Noiseless perceived distances d(judge, reference) = ‖S_judge (e_judge − e_reference)‖."""
    return np.linalg.norm(salience[judge] * (embedding[judge] - embedding[reference]), axis=1)


def answer_trials(gaits: SimulatedGaits, judge: np.ndarray, reference: np.ndarray, own_left: np.ndarray, *,
                  model: ParticipantModel | None = None, seed: int = 0,
                  rng: np.random.Generator | None = None) -> pd.DataFrame:
    """The simulated judges' raw screen answers (Q1, Q2: 1–7) and response times for trials where gait
    ``judge[t]`` (their own) is shown against ``reference[t]``, own on the left where ``own_left[t]``.

    Steps 3–6 of the model; each judge's sensitivity and side bias are drawn once per call. Used by
    `simulate_study` and by anything that answers a real study's trials (e.g. ``gaitweb demo``).
    """
    model = model or ParticipantModel()
    rng = rng if rng is not None else np.random.default_rng([seed, 2])
    judge, reference = np.asarray(judge, dtype=int), np.asarray(reference, dtype=int)
    own_left = np.asarray(own_left, dtype=bool)
    n, trials = len(gaits.ids), len(judge)
    salience = own_gait_salience(gaits.embedding, model.self_salience)
    same_gender = (gaits.genders[:, None] == gaits.genders[None, :]) & ~np.eye(n, dtype=bool)
    pair_distances = judged_distances(gaits.embedding, salience, *np.nonzero(same_gender))
    scale = float(np.std(pair_distances))
    threshold = float(np.quantile(pair_distances, model.threshold_quantile))
    sensitivity = rng.lognormal(0.0, model.sensitivity_sd, n)
    bias = rng.normal(model.side_bias, model.side_bias_sd, n)
    # no draw without criterion spread: equal and selective judges keep the answers they gave before
    criterion = threshold + scale * (rng.normal(0.0, model.criterion_sd, n) if model.criterion_sd else np.zeros(n))
    distances = judged_distances(gaits.embedding, salience, judge, reference)
    perceived = np.maximum(distances + rng.normal(0.0, model.distance_noise * scale, trials), 0.0)
    eta_q2 = model.slope * sensitivity[judge] * (criterion[judge] - perceived) / scale
    eta_q1 = model.q1_weight * eta_q2 + rng.normal(0.0, model.q1_noise, trials)
    cuts = np.asarray(model.cutpoints, dtype=float)
    columns: dict[str, np.ndarray] = {"distance": distances, "perceived_distance": perceived}
    for question, eta in (("Q1", eta_q1), ("Q2", eta_q2)):
        screen = np.where(own_left, eta, -eta) - bias[judge]
        raw = _ordered_logit_draw(screen, cuts, rng.random(trials))
        lapsed = rng.random(trials) < model.lapse
        columns[question] = np.where(lapsed, rng.integers(1, 8, trials), raw)
        columns[f"response_time_s_{question}"] = np.round(np.exp(
            np.log(model.rt_median_s) - model.rt_speedup * np.abs(screen) + rng.normal(0.0, model.rt_sd_log, trials)), 3)
        columns[f"latent_{question}"], columns[f"lapsed_{question}"] = eta, lapsed
    return pd.DataFrame(columns)


def simulate_study(n_participants: int = 25, gaits_per_gender: int = 5, seed: int = 0, *,
                   model: ParticipantModel | None = None, gaits: SimulatedGaits | None = None,
                   source: str = "walker", study: str = "simulated", motion_names: bool = True) -> SimulatedStudy:
    """Simulate a study: each of ``n_participants`` judges ``gaits_per_gender`` other gaits of their gender.

    ``gaits_per_gender`` is capped by the number of other participants of that gender. A ``gaits`` pool
    (from `make_gaits`) replaces the one drawn from ``n_participants``, ``seed`` and ``source``. With
    ``motion_names`` the answers name each gait's motion file ``<id>.bvh`` (see `write_motions`).
    The paper's size is about 25 participants × 5 comparisons = 125 answers per question.
    """
    model = model or ParticipantModel()
    gaits = gaits or make_gaits(n_participants, seed, source=source, model=model)
    n = len(gaits.ids)
    if gaits_per_gender < 1:
        raise GaitwebError(f"gaits_per_gender must be at least 1, got {gaits_per_gender}")
    rng = np.random.default_rng([seed, 1])
    judges, references = [], []
    for p in range(n):
        pool = np.flatnonzero((gaits.genders == gaits.genders[p]) & (np.arange(n) != p))
        chosen = rng.permutation(pool)[:gaits_per_gender]
        judges.extend([p] * len(chosen))
        references.extend(chosen)
    if not judges:
        raise GaitwebError("no participant has another gait of their gender to judge")
    judge, reference = np.array(judges), np.array(references)
    own_left = rng.random(len(judge)) < 0.5
    screens = answer_trials(gaits, judge, reference, own_left, model=model, rng=rng)
    frames = []
    for question in ("Q1", "Q2"):
        frames.append(pd.DataFrame({
            "participant": np.asarray(gaits.ids)[judge], "reference": np.asarray(gaits.ids)[reference],
            "study": study, "question": question, "response": screens[question],
            "own_side": np.where(own_left, "left", "right"),
            "gender": gaits.genders[judge], "reference_gender": gaits.genders[reference],
            "response_time_s": screens[f"response_time_s_{question}"], "trial": np.arange(len(judge)),
            "_latent": screens[f"latent_{question}"], "_lapsed": screens[f"lapsed_{question}"]}))
    answers = pd.concat(frames, ignore_index=True).sort_values(["participant", "trial", "question"], kind="stable")
    answers["trial"] = answers.groupby("participant")["trial"].rank(method="dense").astype(int)
    answers["answered_at"] = _answer_times(answers, model)
    if motion_names:
        answers["motion"] = answers["participant"] + ".bvh"
        answers["reference_motion"] = answers["reference"] + ".bvh"
    truth = answers[["participant", "reference", "question", "_latent", "_lapsed"]].rename(
        columns={"_latent": "latent", "_lapsed": "lapsed"}).reset_index(drop=True)
    truth["distance"] = np.tile(screens["distance"], 2)[answers.index]
    truth["perceived_distance"] = np.tile(screens["perceived_distance"], 2)[answers.index]
    answers = answers.drop(columns=["_latent", "_lapsed"]).reset_index(drop=True)
    return SimulatedStudy(answers, truth, gaits, model)


def study_pairs(simulated: SimulatedStudy) -> tuple[np.ndarray, np.ndarray]:
    """The labelled pairs of a simulated study (paper rule) as gait-index pairs (n, 2) and labels ±1."""
    index = {gait_id: i for i, gait_id in enumerate(simulated.gaits.ids)}
    labelled = simulated.web().labelled_pairs()
    pairs = np.array([(index[i], index[j]) for i, j, _ in labelled], dtype=int).reshape(-1, 2)
    return pairs, np.array([lab for _, _, lab in labelled], dtype=int)


POWER_LEVEL = 0.8


def power_studies(participant_counts: Sequence[int], *, gaits_per_gender: int = 5, seed: int = 0,
                  n_studies: int = 20, model: ParticipantModel | None = None, classifier=None,
                  protocol: str = "grouped", features: str = "descriptor", n_splits: int = 4, n_repeats: int = 1,
                  source: str = "walker", question: str = "Q2") -> pd.DataFrame:
    """Repeated simulated studies of each size: one row per study with what its analysis would find.

    For each participant count, ``n_studies`` studies are simulated (seeds ``seed``, ``seed + 1``, …; a
    smaller study is not nested in a larger one). Per study: the ``question``'s recognition (share
    recoded ≤ 3) with the width of its pooled Wilson and its participant-clustered GEE interval and
    whether the GEE test finds it above chance (3/7, p < 0.05); the labelled pairs (paper rule) and
    the grouped-CV macro F1 of the pair classifier (`analysis.evaluation`, NaN when too few pairs).
    """
    from statsmodels.stats.proportion import proportion_confint

    from .classifier import PairClassifier
    from .clustered import gee_proportion
    from .evaluation import PairData, TooFewPairsError, class_report, cross_validate_pairs

    if n_studies < 1:
        raise GaitwebError(f"n_studies must be at least 1, got {n_studies}")
    if not participant_counts or min(participant_counts) < 4:
        raise GaitwebError(f"participant counts must be at least 4, got {list(participant_counts)}")
    classifier = classifier or PairClassifier()
    chance = 3 / 7
    rows = []
    for count in participant_counts:
        for study_seed in range(seed, seed + n_studies):
            simulated = simulate_study(count, gaits_per_gender, study_seed, model=model, source=source,
                                       motion_names=False)
            answers = simulated.web().answers()
            asked = answers[answers["question"] == question]
            recognized = (asked["recoded"] <= 3).to_numpy(dtype=float)
            low, high = proportion_confint(int(recognized.sum()), len(recognized), alpha=0.05, method="wilson")
            gee = gee_proportion(recognized, asked["participant"].to_numpy(), chance)
            pairs, labels = study_pairs(simulated)
            row = {"n_participants": count, "seed": study_seed, "n_answers": len(asked),
                   "recognition": float(recognized.mean()), "width_wilson": float(high - low),
                   "width_gee": gee.high - gee.low, "detected": bool(gee.p_value < 0.05 and gee.estimate > chance),
                   "n_labelled": len(labels), "n_similar": int((labels == -1).sum()),
                   "n_dissimilar": int((labels == 1).sum()), "f1_macro": float("nan"),
                   "f1_similar": float("nan"), "f1_dissimilar": float("nan")}
            try:
                data = PairData(simulated.gaits.features(features, seed=study_seed), pairs, labels,
                                simulated.gaits.ids)
                report = class_report(cross_validate_pairs(classifier, data, protocol, n_splits=n_splits,
                                                           n_repeats=n_repeats, seed=study_seed),
                                      n_boot=1, seed=study_seed)
                for name, key in (("macro avg", "macro"), ("similar", "similar"), ("dissimilar", "dissimilar")):
                    row[f"f1_{key}"] = float(report.loc[name, "f1"])
                row["test_pairs_per_trial"] = float(report.loc["macro avg", "support"])
            except TooFewPairsError:
                pass
            rows.append(row)
    return pd.DataFrame(rows)


def summarize_power(studies: pd.DataFrame, *, target_f1: float | None = None,
                    target_width: float | None = None) -> pd.DataFrame:
    """One row per participant count: means and 10th/90th percentiles of the interval widths and F1, the
    share of studies detecting recognition above chance, and with targets the share reaching them."""
    rows = []
    for count, group in studies.groupby("n_participants", sort=True):
        row = {"n_participants": int(count), "n_studies": len(group),
               "n_labelled": float(group["n_labelled"].mean()),
               "recognition": float(group["recognition"].mean()),
               "power_recognition": float(group["detected"].mean())}
        for column in ("width_wilson", "width_gee", "f1_macro", "f1_similar", "f1_dissimilar"):
            values = group[column].dropna()
            row[column] = float(values.mean()) if len(values) else float("nan")
            low, high = np.percentile(values, [10, 90]) if len(values) else (float("nan"), float("nan"))
            row[f"{column}_p10"], row[f"{column}_p90"] = float(low), float(high)
        row["f1_macro_sd"] = float(group["f1_macro"].std(ddof=1)) if len(group) > 1 else float("nan")
        if "test_pairs_per_trial" in group:
            row["test_pairs_per_trial"] = float(group["test_pairs_per_trial"].mean())
        if target_f1 is not None:
            row["power_f1"] = float((group["f1_macro"] >= target_f1).mean())
        if target_width is not None:
            row["share_width"] = float((group["width_gee"] <= target_width).mean())
        rows.append(row)
    return pd.DataFrame(rows)


def power_curve(participant_counts: Sequence[int], *, target_f1: float | None = None,
                target_width: float | None = None, **options) -> pd.DataFrame:
    """`power_studies` summarized by `summarize_power`: a power analysis in one call."""
    return summarize_power(power_studies(participant_counts, **options), target_f1=target_f1,
                           target_width=target_width)


def participants_needed(curve: pd.DataFrame, column: str, level: float = POWER_LEVEL) -> int | None:
    """The smallest participant count whose ``column`` (a share of studies) reaches ``level``; None if none."""
    reached = curve.loc[curve[column] >= level, "n_participants"]
    return int(reached.min()) if len(reached) else None


def power_answer(curve: pd.DataFrame, *, target_f1: float | None = None, target_width: float | None = None,
                 level: float = POWER_LEVEL) -> list[str]:
    """"How many participants do I need?" in sentences, from a `power_curve`."""
    tried = ", ".join(str(c) for c in curve["n_participants"])
    goals = [("power_recognition", "to detect recognition above chance (participant-clustered GEE, p < 0.05)")]
    if target_width is not None:
        goals.append(("share_width", f"for a clustered 95 % interval of recognition at most "
                                     f"{100 * target_width:.0f} points wide"))
    if target_f1 is not None:
        goals.append(("power_f1", f"for a grouped-CV macro F1 of at least {target_f1:.2f}"))
    lines = []
    for column, goal in goals:
        needed = participants_needed(curve, column, level)
        lines.append(f"{goal}: {needed} participants reach it in {100 * level:.0f} % of simulated studies"
                     if needed is not None else
                     f"{goal}: none of the counts tried ({tried}) reaches it in {100 * level:.0f} % of simulated "
                     "studies; try larger ones")
    return lines
