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
    for name in ("MLP (paper)", "majority class", "logistic regression", "distance threshold"):
        assert out.count(name) == 4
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
    assert card["features"]["settings"]["robust"] is False and len(card["features"]["names"]) == 24
    assert set(card["cv"]) >= {"repeated", "grouped"}
    f1 = card["cv"]["grouped"]["MLP (paper)"]["macro avg"]
    assert 0 <= f1["f1_lo"] <= f1["f1"] <= f1["f1_hi"] <= 1
    assert "changes" not in card
    rows = list_models(study_files["models"])
    assert [(r["name"], r["version"]) for r in rows] == [("narang", 1), ("narang", 2)]


def test_retraining_card_says_what_changed(trained):
    card = json.loads((trained["dir"] / "v2" / CARD_FILE).read_text())
    changes = card["changes"]
    assert changes["previous"] == "narang/v1"
    assert changes["studies_added"] == ["autumn"] and changes["studies_removed"] == []
    assert [Path(p).name for p in changes["gaitwebs_added"]] == ["autumn.csv"]
    assert changes["gaits_added"] == [] and changes["gaits_removed"] == []
    assert changes["counts"]["pairs"]["after"] > changes["counts"]["pairs"]["before"]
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
    with pytest.raises(ModelError, match="takes 24 features"):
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
