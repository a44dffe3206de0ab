"""Simulated participants: answers as the study stores them, the model's effects, power analysis."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.gaitweb import REQUIRED_COLUMNS, GaitWeb
from analysis.recode import recode_series
from analysis.simulate import (
    PERCEPTUAL_PARAMETERS,
    PERCEPTUAL_WEIGHTS,
    ParticipantModel,
    answer_trials,
    equal_perception,
    make_gaits,
    participants_needed,
    power_answer,
    power_studies,
    selective_perception,
    simulate_study,
    summarize_power,
)
from motion.errors import GaitwebError


def recoded(answers):
    return recode_series(answers["response"], answers["own_side"])


def test_answers_are_stored_like_the_study_stores_them(tmp_path):
    study = simulate_study(25, 5, seed=11)
    answers = study.answers
    assert set(REQUIRED_COLUMNS) <= set(answers.columns)
    assert set(answers["response"]) <= set(range(1, 8)) and set(answers["own_side"]) == {"left", "right"}
    assert len(answers) == 2 * 25 * 5
    assert (answers["gender"] == answers["reference_gender"]).all()
    assert (answers["participant"] != answers["reference"]).all()
    per_participant = answers[answers["question"] == "Q2"].groupby("participant")["reference"]
    assert (per_participant.nunique() == 5).all()
    # Q1 and Q2 of one trial are asked on the same screen.
    sides = answers.pivot_table(index=["participant", "reference"], columns="question", values="own_side",
                                aggfunc="first")
    assert (sides["Q1"] == sides["Q2"]).all()
    stamps = pd.to_datetime(answers["answered_at"])
    assert stamps.dt.tz is not None
    assert stamps.groupby(answers["participant"]).apply(lambda t: t.is_monotonic_increasing).all()
    path = study.to_csv(tmp_path / "sim.csv")
    web = GaitWeb.from_responses_csv(path)
    assert web.graph.number_of_edges() == 125 and len(web) == 25
    assert 90 <= len(web.labelled_pairs()) <= 125


def test_seed_makes_it_reproducible():
    first, again, other = (simulate_study(20, 4, seed=s).answers for s in (5, 5, 6))
    assert first.equals(again)
    assert not first["response"].equals(other["response"])


def test_nearer_gaits_are_accepted_more_often():
    study = simulate_study(300, 5, seed=1, model=ParticipantModel(lapse=0.0))
    truth = study.truth[study.truth["question"] == "Q2"]
    answers = recoded(study.answers)[truth.index]
    near = truth["distance"] < truth["distance"].quantile(0.25)
    far = truth["distance"] > truth["distance"].quantile(0.75)
    assert answers[near].mean() > answers[far].mean() + 1.0
    q2 = recoded(study.answers[study.answers["question"] == "Q2"])
    assert 0.5 < (q2 <= 3).mean() < 0.75                   # the paper's 61 % recognition, roughly


def test_side_bias_acts_on_the_screen_not_on_the_recoded_scale():
    model = ParticipantModel(slope=0.0, side_bias=1.5, side_bias_sd=0.0, lapse=0.0, q1_noise=0.0)
    answers = simulate_study(300, 5, seed=2, model=model).answers
    assert answers["response"].mean() < 3.5                # pulled towards "Left much better"
    assert abs(recoded(answers).mean() - 4.0) < 0.25       # but not towards either gait


def test_full_lapse_gives_uniform_answers():
    answers = simulate_study(300, 5, seed=3, model=ParticipantModel(lapse=1.0)).answers
    shares = np.bincount(answers["response"], minlength=8)[1:] / len(answers)
    assert np.all(np.abs(shares - 1 / 7) < 0.03)


def test_asymmetry_comes_from_sensitivity_own_gait_salience_and_criterion():
    def latent_gap(**judges) -> float:
        """Mean |η(i→j) − η(j→i)| over pairs judged both ways (every same-gender pair here)."""
        quiet = {"sensitivity_sd": 0.0, "self_salience": 0.0, "criterion_sd": 0.0, "distance_noise": 0.0}
        study = simulate_study(20, 9, seed=4, model=ParticipantModel(**(quiet | judges)))
        truth = study.truth[study.truth["question"] == "Q2"]
        keyed = truth.set_index(["participant", "reference"])["latent"]
        reverse = keyed.copy()
        reverse.index = reverse.index.swaplevel()
        return float((keyed - reverse.reindex(keyed.index)).abs().mean())

    assert latent_gap() == pytest.approx(0.0, abs=1e-12)      # without them, perception is symmetric
    assert latent_gap(sensitivity_sd=0.5) > 0.3
    assert latent_gap(self_salience=0.5) > 0.1                  # each judge looks for what is unusual in their own gait
    assert latent_gap(criterion_sd=0.3) > 0.3                   # and accepts differences up to their own criterion


def test_default_judges_weigh_visible_parameters_more():
    """The default perceptual weights follow `PERCEPTUAL_TIERS`; `equal_perception` restores equal weights."""
    default, equal = make_gaits(40, 0), make_gaits(40, 0, model=equal_perception())
    spread = dict(zip(PERCEPTUAL_PARAMETERS, default.embedding.std(axis=0) / equal.embedding.std(axis=0), strict=True))
    assert spread["arm_swing_deg"] == pytest.approx(1.0) and spread["stance_fraction"] == pytest.approx(0.2)
    assert spread["elbow_swing_deg"] == pytest.approx(0.5)
    assert set(PERCEPTUAL_WEIGHTS) == set(PERCEPTUAL_PARAMETERS)
    assert np.allclose(equal.embedding * np.sqrt(len(PERCEPTUAL_PARAMETERS)), equal.parameter_table)
    assert equal_perception().self_salience == 0.0 == equal_perception().criterion_sd
    with pytest.raises(GaitwebError, match="self_salience and criterion_sd"):
        ParticipantModel(criterion_sd=-1.0)


def test_latent_gaits_and_bad_parameters():
    gaits = make_gaits(10, seed=0, source="latent", latent_dims=4)
    assert gaits.embedding.shape == (10, 4) and gaits.params is None
    study = simulate_study(10, 3, seed=0, gaits=gaits)
    assert len(study.answers) == 2 * 10 * 3
    with pytest.raises(GaitwebError, match="use source='walker'"):
        study.write_motions("unused")
    with pytest.raises(GaitwebError, match="cutpoints"):
        ParticipantModel(cutpoints=(1, 2, 3))
    with pytest.raises(GaitwebError, match="unknown perceptual parameters"):
        ParticipantModel(weights={"height_m": 2.0})
    with pytest.raises(GaitwebError, match="at least 2 participants"):
        simulate_study(1, 5)


def test_walker_gaits_become_motion_files(tmp_path):
    from motion.io import load

    study = simulate_study(4, 1, seed=0)
    paths = study.write_motions(tmp_path)
    assert [p.name for p in paths] == ["P001.bvh", "P002.bvh", "P003.bvh", "P004.bvh"]
    assert set(study.answers["motion"]) == {p.name for p in paths}
    motion = load(paths[0])
    assert motion.n_frames > 100


def test_power_grows_with_participants():
    """Six simulated studies of 8 and of 40 participants: the larger studies detect recognition more often,
    with narrower clustered intervals, and their pair model scores a higher grouped-CV F1."""
    studies = power_studies([8, 40], features="params", n_studies=6, seed=0)
    assert len(studies) == 12 and studies.groupby("n_participants")["seed"].nunique().tolist() == [6, 6]
    curve = summarize_power(studies, target_width=0.2)
    small, large = curve.iloc[0], curve.iloc[1]
    assert small.power_recognition < 0.5 < large.power_recognition
    assert large.width_gee < 0.5 * small.width_gee and large.width_wilson < small.width_wilson
    assert (small.share_width, large.share_width) == (0.0, 1.0)
    assert large.f1_macro > small.f1_macro and large.n_labelled > 5 * small.n_labelled
    assert participants_needed(curve, "power_recognition") == 40
    assert participants_needed(curve, "share_width", level=1.01) is None
    answer = power_answer(curve, target_width=0.2)
    assert answer[0].startswith("to detect recognition above chance") and "40 participants" in answer[0]


def test_answer_trials_follow_distance_and_side():
    gaits = make_gaits(40, seed=3, source="latent")
    rng = np.random.default_rng(0)
    judge = rng.integers(0, 40, 4000)
    reference = (judge + rng.integers(1, 40, 4000)) % 40
    own_left = rng.random(4000) < 0.5
    quiet = ParticipantModel(lapse=0.0, side_bias=0.0, side_bias_sd=0.0)
    screens = answer_trials(gaits, judge, reference, own_left, model=quiet, seed=1)
    assert set(np.unique(screens["Q2"])) <= set(range(1, 8))
    recoded = recode_series(pd.Series(screens["Q2"]), pd.Series(np.where(own_left, "left", "right")))
    near = screens["distance"] < np.quantile(screens["distance"], 0.25)
    far = screens["distance"] > np.quantile(screens["distance"], 0.75)
    # near gaits are accepted as one's own (high recoded values), far ones rejected
    assert recoded[near].mean() > recoded[far].mean() + 1.0
    # without side bias the raw screen value mirrors with the side of the own gait
    assert abs(recoded[own_left].mean() - recoded[~own_left].mean()) < 0.3


def test_selective_perception_weighs_only_the_named_parameters():
    model = selective_perception(PERCEPTUAL_PARAMETERS[:3], ParticipantModel(lapse=0.1))
    assert model.lapse == 0.1 and sum(model.weights.values()) == 3
    gaits = make_gaits(12, 0, model=model)
    assert np.all(gaits.embedding[:, 3:] == 0) and np.all(gaits.embedding[:, :3].std(axis=0) > 0)
    with pytest.raises(GaitwebError, match="unknown perceptual parameters: nose"):
        selective_perception(["nose"])
