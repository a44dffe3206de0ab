"""Model files: `gaitweb train` on a simulated study of the paper's size prints both CV tables against the
baselines and writes a versioned model with its card; load round trip; incompatible cards refused;
retraining on merged gait-webs records what changed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from analysis.classifier import SIMILAR
from analysis.models import CARD_FILE, MODEL_FILE, ModelError, list_models, load_model
from analysis.simulate import simulate_study
from motion.io import load
from study.cli import gaitweb, main


def run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    try:
        main(args)
        code = 0
    except SystemExit as exit_:
        code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def study_files(tmp_path_factory) -> dict[str, Path]:
    """A 25-participant simulated study (≈115 labelled pairs), a second study judging the same gaits, and
    the walkers' BVH files."""
    root = tmp_path_factory.mktemp("study")
    first = simulate_study(25, seed=4, study="spring")
    second = simulate_study(25, seed=5, study="autumn", gaits=first.gaits)
    first.write_motions(root / "motions")
    return {"first": first.to_csv(root / "spring.csv"), "second": second.to_csv(root / "autumn.csv"),
            "motions": root / "motions", "models": root / "models"}


@pytest.fixture(scope="module")
def trained(study_files) -> dict:
    """Train v1 on the first study, then v2 on both (merged), through the CLI."""
    out_dir = study_files["models"] / "narang"
    runs = [CliRunner().invoke(gaitweb, ["train", *map(str, webs), "--motions", str(study_files["motions"]),
                                         "-o", str(out_dir), "--repeats", "3"])
            for webs in ([study_files["first"]], [study_files["first"], study_files["second"]])]
    return {"codes": [r.exit_code for r in runs], "out": "".join(r.output for r in runs),
            "err": "".join(repr(r.exception) for r in runs), "dir": out_dir}


def test_train_prints_both_protocols_against_the_baselines(trained):
    assert trained["codes"] == [0, 0], trained["err"]
    out = trained["out"]
    print(out.split("changes against")[0][:4000])
    assert out.count("repeated cross-validation (3 trials)") == 2
    assert out.count("grouped cross-validation (3 trials)") == 2
    for name in ("MLP (paper)", "majority class", "logistic |a-b|", "distance threshold"):
        assert out.count(name) >= 4
    assert out.count("selected (nested)") >= 2                       # grouped protocol only, once per run
    assert out.count("chosen: ") == 2 and out.count("usable as a filter: ") == 2
    for row in ("similar", "dissimilar", "avg / total", "precision", "recall", "f1-score", "support"):
        assert row in out


def test_card_and_versions(trained, study_files):
    v1, v2 = trained["dir"] / "v1", trained["dir"] / "v2"
    assert (v1 / MODEL_FILE).is_file() and (v2 / CARD_FILE).is_file()
    card = json.loads((v1 / CARD_FILE).read_text())
    assert card["studies"] == ["spring"]
    assert card["counts"]["gaits"] == 25 and 90 <= card["counts"]["pairs"] <= 125
    assert card["counts"]["similar"] + card["counts"]["dissimilar"] == card["counts"]["pairs"]
    assert card["gaitwebs"][0]["sha256"] and len(card["gaits"]["motion_sha256"]) == 25
    assert card["descriptor_kind"] == "paper" and len(card["features"]["names"]) == 24
    assert set(card["cv"]) >= {"repeated", "grouped"}
    for name in ("MLP (paper)", "distance threshold", "logistic |a-b|", "majority class", "selected (nested)"):
        f1 = card["cv"]["grouped"][name]["macro avg"]
        assert 0 <= f1["f1_lo"] <= f1["f1"] <= f1["f1_hi"] <= 1
    selection = card["selection"]
    assert selection["nested"] is True and selection["requested"] == "auto"
    assert selection["chosen"] in card["cv"]["grouped"] and selection["chosen"] in selection["candidates"]
    model = load_model(v1)
    grouped = card["cv"]["grouped"]
    beats = (selection["chosen"] != "distance threshold"
             and grouped["selected (nested)"]["macro avg"]["f1"] > grouped["distance threshold"]["macro avg"]["f1"])
    assert model.usable_as_filter == (beats, selection["reason"]) and model.descriptor_kind == "paper"
    assert "changes" not in card
    rows = list_models(study_files["models"])
    assert [(r["name"], r["version"]) for r in rows] == [("narang", 1), ("narang", 2)]


def test_retraining_card_says_what_changed(trained):
    card = json.loads((trained["dir"] / "v2" / CARD_FILE).read_text())
    changes = card["changes"]
    assert changes["previous"] == "narang/v1"
    assert changes["studies_added"] == ["autumn"] and changes["studies_removed"] == []
    assert [Path(p).name for p in changes["gaitwebs_added"]] == ["autumn.csv"]
    assert changes["gaits_added"] == [] and changes["gaits_removed"] == []      # the same gaits, by content hash
    assert changes["counts"]["pairs"]["after"] > changes["counts"]["pairs"]["before"]
    assert changes["counts"]["vertices"] == {"before": 25, "after": 50}         # a vertex per study and code …
    assert card["counts"]["gaits"] == 25                                         # … one gait per content hash
    assert card["gaits"]["same_gait"]["autumn/P001"] == ["spring/P001"]
    assert changes["chosen_model"]["after"] == card["selection"]["chosen"]
    v1 = json.loads((trained["dir"] / "v1" / CARD_FILE).read_text())
    for name in ("MLP (paper)", "distance threshold", "logistic |a-b|", "selected (nested)"):
        assert changes["grouped_f1_macro"][name] == {"before": v1["cv"]["grouped"][name]["macro avg"]["f1"],
                                                     "after": card["cv"]["grouped"][name]["macro avg"]["f1"]}
    assert "changes against narang/v1" in trained["out"] and "studies_added" in trained["out"]


def test_load_round_trip_and_predict_similar(trained):
    model = load_model(trained["dir"])                       # NAME folder → latest version
    assert model.path.name == "v2" and len(model.gait_ids) == 25
    labels, probability = model.predict_similar(model.table[0], model.table)
    assert labels.shape == probability.shape == (25,)
    assert np.all((probability >= 0) & (probability <= 1))
    np.testing.assert_array_equal(labels == SIMILAR, probability >= 0.5)
    query = np.broadcast_to(model.table[3], model.table.shape)
    direct = model.classifier.predict_proba(np.hstack([query, model.table]))
    reverse = model.classifier.predict_proba(np.hstack([model.table, query]))
    similar = list(model.classifier.classes_).index(SIMILAR)
    np.testing.assert_allclose(model.predict_similar(model.table[3], model.table)[1],
                               (direct[:, similar] + reverse[:, similar]) / 2)
    with pytest.raises(ModelError, match=r"takes 24 features per gait \(paper descriptor\)"):
        model.predict_similar(np.zeros(19), model.table)


@pytest.mark.parametrize("edit, message", [
    (lambda c: c["versions"].__setitem__("scikit-learn", "0.24.2"), "trained with scikit-learn 0.24.2"),
    (lambda c: c["features"].__setitem__("version", 99), "descriptor version 99"),
    (lambda c: c["features"]["settings"].__setitem__("warp", 2), "unknown feature settings warp"),
    (lambda c: c.__setitem__("model_sha256", "0" * 64), "does not match its card"),
])
def test_incompatible_card_is_refused(trained, tmp_path, edit, message):
    copy = tmp_path / "v1"
    shutil.copytree(trained["dir"] / "v1", copy)
    card = json.loads((copy / CARD_FILE).read_text())
    edit(card)
    (copy / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(ModelError, match=message):
        load_model(copy)


def test_cli_errors_are_one_line(study_files, tmp_path, capsys):
    code, _, err = run_cli(["train", str(study_files["first"]), "--motions", str(tmp_path), "-o",
                            str(tmp_path / "m")], capsys)
    assert code == 2 and err.count("\n") == 1 and "no motion file for subject" in err
    assert not (tmp_path / "m").exists()
    code, _, err = run_cli(["models", "list", str(tmp_path / "nowhere")], capsys)
    assert code == 2 and "models folder not found" in err
    with pytest.raises(ModelError, match="no model here"):
        load_model(tmp_path)


def test_a_pilot_too_small_for_cross_validation_still_trains(tmp_path):
    from analysis.models import train

    pilot = simulate_study(6, 2, seed=5)
    pilot.write_motions(tmp_path / "motions")
    labels = {lab for _, _, lab in pilot.web().labelled_pairs()}
    assert len(labels) == 2, "the seed must give both labels for this test to mean anything"
    result = train([pilot.to_csv(tmp_path / "pilot.csv")], tmp_path / "motions", tmp_path / "models" / "pilot",
                   n_repeats=1, n_boot=10)
    assert "needs" in result.card["cv"]["skipped"]
    assert result.tables.startswith("cross-validation skipped")
    assert load_model(result.model_dir).card["counts"]["gaits"] <= 6


def test_a_pilot_with_one_label_only_is_refused_in_one_line(tmp_path, capsys):
    """Four participants who each judged one gait "own much better", i.e. dissimilar (the 4-participant demo's
    answers at seed 0 were all dissimilar): training
    says so in one line, exit 2, no model folder; `untrainable_reason` is what the demo checks first."""
    import pandas as pd

    from analysis.gaitweb import GaitWeb
    from analysis.models import untrainable_reason

    pilot = simulate_study(4, 1, seed=0)
    pilot.write_motions(tmp_path / "motions")
    answers = pd.read_csv(pilot.to_csv(tmp_path / "simulated.csv"))
    own_much_better = np.where(answers["own_side"] == "left", 1, 7)     # the screen's 1 is "Left much better"
    answers["response"] = np.where(answers["question"] == "Q2", own_much_better, answers["response"])
    answers.to_csv(tmp_path / "pilot.csv", index=False)
    labels = [lab for _, _, lab in GaitWeb.from_responses_csv(tmp_path / "pilot.csv").labelled_pairs()]
    assert len(labels) >= 3 and set(labels) == {-SIMILAR}
    code, _, err = run_cli(["train", str(tmp_path / "pilot.csv"), "--motions", str(tmp_path / "motions"),
                            "-o", str(tmp_path / "m")], capsys)
    assert code == 2 and err.count("\n") == 1 and "every labelled pair is dissimilar" in err, err
    assert not (tmp_path / "m").exists()
    assert untrainable_reason([]) == "no labelled pair"
    assert untrainable_reason([SIMILAR, SIMILAR]) == "every labelled pair is similar"
    assert untrainable_reason([SIMILAR, -SIMILAR]) is None


def test_two_studies_with_overlapping_codes_train_and_retrain(tmp_path):
    """Two simulated studies as the CLI makes them (codes P001… in both, different people), each study's
    walks in MOTIONS/STUDY/: v1 on s1, v2 on both, with the robust-weighted descriptor and the paper MLP."""
    for seed, name in ((1, "s1"), (2, "s2")):
        study = simulate_study(12, 3, seed=seed, study=name)
        study.to_csv(tmp_path / f"{name}.csv")
        study.write_motions(tmp_path / "motions" / name)
    runner, out = CliRunner(), tmp_path / "models" / "m"
    common = ["--motions", str(tmp_path / "motions"), "-o", str(out), "--repeats", "1", "--descriptor",
              "robust-weighted", "--model", "paper-mlp"]
    first = runner.invoke(gaitweb, ["train", str(tmp_path / "s1.csv"), *common])
    second = runner.invoke(gaitweb, ["train", str(tmp_path / "s1.csv"), str(tmp_path / "s2.csv"), *common])
    assert (first.exit_code, second.exit_code) == (0, 0), first.output + second.output + repr(second.exception)
    card = json.loads((out / "v2" / CARD_FILE).read_text())
    assert card["counts"]["gaits"] == 24 and card["studies"] == ["s1", "s2"]
    assert card["descriptor_kind"] == "robust-weighted" and card["selection"]["chosen"] == "MLP (paper)"
    assert card["selection"]["nested"] is False and "selected (nested)" not in card["cv"]["grouped"]
    assert sorted(card["changes"]["gaits_added"]) == [f"s2/P{i:03d}" for i in range(1, 13)]
    assert {"P001", "s1/P001"} & set(json.loads((out / "v1" / CARD_FILE).read_text())["gaits"]["ids"])
    model = load_model(out)
    assert model.descriptor_kind == "robust-weighted" and model.weighting is not None
    walk = load(tmp_path / "motions" / "s2" / "P003.bvh")
    row = model.gait_ids.index("s2/P003")
    np.testing.assert_allclose(model.features(walk), model.table[row], atol=1e-9)
    usable, reason = model.usable_as_filter
    assert reason.startswith("MLP (paper) ") and usable == ("does not beat" not in reason)
