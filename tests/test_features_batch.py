"""``gaitweb features`` over a batch: every segment of a recording is used (as ``motion info`` lists its
cycles), an unusable file is reported and the rest described (exit 2 at the end), ``--strict`` stops at the
first, and the descriptor kinds of the registry are selectable."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from analysis.descriptors import DESCRIPTOR_KINDS, describe, descriptor_names
from motion.cli import describe_file
from motion.cycles import recording_cycles
from motion.errors import MotionFormatError
from motion.io import load, load_segments
from study.cli import gaitweb, main

KINECT_SEGMENTED = "kinect/andersson_kinectgait/Person002/2.txt"     # 5 segments, cycles in two of them
WALKS = ["mocap/cmu_mb_bvh_01-09/07_01.bvh",
         "kinect/ucalgary_btlabs/sub1/Run1/subject1_Seq_1_Gen_F_GeometricPositions_N.csv"]


@pytest.fixture
def batch(shared_data, tmp_path) -> Path:
    """A folder with two real walks and one corrupt file between them (by name order)."""
    folder = tmp_path / "walks"
    folder.mkdir()
    shutil.copy(shared_data / WALKS[0], folder / "a_walk.bvh")
    (folder / "b_broken.csv").write_text("SpineBase_X,SpineBase_Y,SpineBase_Z\n0.1,0.2,oops\n")
    shutil.copy(shared_data / WALKS[1], folder / "c_walk.csv")
    return folder


def test_a_corrupt_file_is_reported_the_rest_described_and_the_exit_is_2(batch):
    result = CliRunner().invoke(gaitweb, ["features", str(batch), "--json"])
    assert result.exit_code == 2, result.output
    entries = json.loads(result.stdout)
    assert [Path(e["file"]).name for e in entries] == ["a_walk.bvh", "c_walk.csv", "b_broken.csv"]
    described, broken = entries[:2], entries[2]
    assert all(len(e["descriptor"]) == 24 and e["cycles"] >= 1 for e in described)
    assert "oops" in broken["error"] and "b_broken.csv:2:" in broken["error"]       # file and line named
    assert "b_broken.csv" in result.stderr and "1 of 3 files unusable" in result.stderr
    assert "Traceback" not in result.output


def test_csv_output_carries_the_failure_as_a_row(batch):
    result = CliRunner().invoke(gaitweb, ["features", str(batch), "--csv"])
    assert result.exit_code == 2
    rows = [line.split(",") for line in result.stdout.splitlines()]
    assert rows[0][-1] == "error" and len(rows) == 4
    assert rows[-1][0].endswith("b_broken.csv") and rows[-1][1] == "0" and "oops" in rows[-1][-1]
    assert all(len(r) == len(rows[0]) for r in rows[1:3])


def test_strict_stops_at_the_first_unusable_file(batch, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["features", str(batch), "--json", "--strict"])
    out, err = capsys.readouterr()
    assert exit_.value.code == 2 and out.strip() == ""              # nothing described after the failure
    assert err.count("\n") == 1 and "b_broken.csv:2:" in err and "c_walk" not in err


def test_every_segment_is_used_consistently_with_motion_info(shared_data):
    path = shared_data / KINECT_SEGMENTED
    info = describe_file(path)
    with_cycles = sorted({c["segment"] for c in info["cycles"]})
    assert info["segments"] > 2 and len(with_cycles) >= 2
    result = CliRunner().invoke(gaitweb, ["features", str(path), "--json", "--descriptor", "robust"])
    assert result.exit_code == 0, result.output
    entry = json.loads(result.stdout)[0]
    assert entry["segments"] == with_cycles and entry["n_segments"] == info["segments"]
    assert entry["cycles"] == len(info["cycles"])            # both feet: every cycle motion info lists
    paper = json.loads(CliRunner().invoke(gaitweb, ["features", str(path), "--json"]).stdout)[0]
    assert paper["cycles"] == sum(c["foot"] == "left" for c in info["cycles"])
    # the longest segment alone (what load() gives) has fewer cycles than the recording
    assert len(recording_cycles([load(path)]).segments[0].cycles("left")) < paper["cycles"]


def test_registry_kinds_match_their_names_and_the_direct_functions(shared_data):
    path = shared_data / WALKS[1]
    recording = recording_cycles(load_segments(path))
    from analysis.descriptor import describe as paper_describe
    from analysis.robust import robust_features

    np.testing.assert_allclose(describe(recording, "paper"), paper_describe(load(path)), rtol=1e-12)
    np.testing.assert_allclose(describe(recording, "robust"), robust_features(load(path)), rtol=1e-12)
    for kind in DESCRIPTOR_KINDS:
        assert describe(recording, kind).shape == (len(descriptor_names(kind)),)
    np.testing.assert_array_equal(describe(recording, "robust-weighted"), describe(recording, "robust"))  # raw
    body = describe(recording, "robust-body")
    np.testing.assert_allclose(body[:19], describe(recording, "robust"), rtol=1e-12)
    duration_froude, stride, width, leg_m = body[19:]
    assert 0.7 < leg_m < 1.0 and 0.5 < stride < 2.5 and 0 < width < 0.5      # a Kinect v2 adult's walk
    assert 2.0 < duration_froude < 6.0                                       # T·√(g/leg) of 1.0–1.6 s cycles


def test_robust_curves_are_the_robust_features_plus_a_plausible_walk_shape(shared_data):
    from analysis.robust import CURVE_NAMES, CURVE_SAMPLES

    recording = recording_cycles(load_segments(shared_data / WALKS[1]))
    curves = describe(recording, "robust-curves")
    np.testing.assert_allclose(curves[:19], describe(recording, "robust"), rtol=1e-12)
    shape = dict(zip(CURVE_NAMES, curves[19:], strict=True))
    knee = np.array([shape[f"knee_flexion_p{p:03d}"] for p in range(0, 101, 100 // (CURVE_SAMPLES - 1))])
    hip = np.array([shape[f"hip_flexion_p{p:03d}"] for p in range(0, 101, 100 // (CURVE_SAMPLES - 1))])
    assert 0.4 < np.ptp(knee) < 1.5 and 0.3 < np.ptp(hip) < 1.0          # radians over a Kinect v2 cycle
    assert abs(knee[0] - knee[-1]) < 0.25                                 # toe-off to toe-off: ends meet
    assert 0.5 < shape["ankle_stride_per_leg"] < 2.5 and 0 < shape["ankle_step_width_per_leg"] < 0.5
    assert abs(shape["trunk_lean"]) < 0.5


def test_robust_curves_groups_weigh_as_one_feature_each(shared_data):
    from analysis.descriptors import descriptor_distances, descriptor_kind

    spec = descriptor_kind("robust-curves")
    weights = spec.column_weights()
    for group in set(spec.groups):
        assert np.sum(weights[np.array(spec.groups) == group] ** 2) == pytest.approx(1.0)
    result = CliRunner().invoke(gaitweb, ["features", *(str(shared_data / w) for w in WALKS), "--json",
                                          "--descriptor", "robust-curves"])
    assert result.exit_code == 0, result.output
    entries = json.loads(result.stdout)
    assert [len(e["descriptor"]) for e in entries] == [len(spec.names)] * 2 and entries[0]["groups"] == list(spec.groups)
    X = np.array([e["descriptor"] for e in entries])
    # two walks: every z-scored difference is ±2 (the spread is half the difference), so each group adds 2²
    assert descriptor_distances(X, "robust-curves")[0, 1] == pytest.approx(2 * np.sqrt(len(set(spec.groups))))


def test_robust_curves_name_what_a_skeleton_without_a_trunk_top_lacks(shared_data):
    from analysis.descriptor import DescriptorError

    walk = load_segments(shared_data / WALKS[1])[0]
    keep = [j for j, name in enumerate(walk.skeleton.names) if name not in ("Neck", "Head")]
    headless = walk.copy(skeleton=walk.skeleton.subset(keep), positions=walk.positions[:, keep],
                         tracking=None if walk.tracking is None else walk.tracking[:, keep])
    describe(headless, "robust")                                    # the robust features do not need it
    with pytest.raises(DescriptorError, match=r"no trunk_lean \(they need .*a neck, chest or head\)"):
        describe(headless, "robust-curves")


def test_robust_weighted_needs_labelled_walks(shared_data):
    result = CliRunner().invoke(gaitweb, ["features", str(shared_data / WALKS[1]), "--descriptor", "robust-weighted"])
    assert result.exit_code == 2 and "--weights-from" in result.output


def test_weights_from_a_subjects_table_add_a_weighted_descriptor(shared_data, tmp_path):
    people = sorted(shared_data.glob("kinect/ucalgary_btlabs/sub[1-3]/Run[12]/*_N.csv"))
    table = tmp_path / "subjects.csv"
    table.write_text("subject,file\n" + "".join(f"{p.parts[-3]},{p}\n" for p in people))
    result = CliRunner().invoke(gaitweb, ["features", *map(str, people[:2]), "--json", "--descriptor",
                                          "robust-weighted", "--weights-from", str(table)])
    assert result.exit_code == 0, result.output
    entries = json.loads(result.stdout)
    assert all(len(e["weighted"]) == len(e["descriptor"]) for e in entries)
    assert not np.allclose(entries[0]["weighted"], entries[0]["descriptor"])


def test_describe_files_returns_the_usable_and_names_the_rest(batch):
    from analysis.batch import describe_files

    files = sorted(batch.iterdir())
    table, failed = describe_files(files, "robust")
    assert sorted(p.name for p in table) == ["a_walk.bvh", "c_walk.csv"]
    assert all(v.shape == (len(descriptor_names("robust")),) for v in table.values())
    assert [f.item.name for f in failed] == ["b_broken.csv"] and "b_broken.csv:2:" in failed[0].message
    with pytest.raises(MotionFormatError, match="b_broken.csv:2:"):
        describe_files(files, "robust", strict=True)
