"""The synthesis pipeline end to end: query → similar set → blended, looping, planted, personalized BVH."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import sklearn

from analysis.classifier import DISSIMILAR, SIMILAR
from analysis.models import CARD_FORMAT, load_model, save_model
from motion import Motion
from motion.errors import GaitwebError
from motion.io import load, save_bvh
from motion.walker import WalkerParams, generate_walker, with_changes
from synthesis.database import GaitDatabase, default_cache
from synthesis.evaluate import train_pair_model, walker_walks
from synthesis.feet import describe_skate, foot_skate
from synthesis.pipeline import K_FALLBACK, output_descriptor, synthesize


@pytest.fixture(scope="module")
def population():
    """A database of 20 walkers, a pair classifier trained on their perceptual labels, and 4 held-out walkers."""
    walks, distance_fn = walker_walks(24, seed=11)
    database = GaitDatabase.from_motions([m for _, m in walks[:20]], ids=[s for s, _ in walks[:20]])
    distance = distance_fn(database)[:20, :20]
    model = train_pair_model(database.descriptors, distance, database.ids)
    # A hand-built proxy model has no grouped-CV selection record, so synthesis would not filter by it; these
    # tests exercise the filtering branch, so the card says so deliberately.
    model.card["selection"] = {"beats_threshold": True, "reason": "test: the proxy model filters deliberately"}
    return database, model, [m for _, m in walks[20:]]


class Says:
    """A stand-in classifier with a fixed answer, to reach the fallback and dissimilar branches."""

    def __init__(self, label: int):
        self.label = label

    def predict_similar(self, x, X):
        n = len(X)
        return np.full(n, self.label), np.linspace(0.1, 0.4, n) if self.label == DISSIMILAR else np.full(n, 0.9)


def test_planting_run_bookkeeping_matches_the_per_run_loops():
    """The vectorized nearest-frame search and held-while-low extension give what a distance table and a
    loop over labelled runs give, on random masks (ties to the earlier frame, runs at both ends)."""
    from scipy.ndimage import label

    from motion.contacts import low_and_speed
    from synthesis.feet import _nearest, held_while_low

    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(2, 80))
        down = rng.random(n) < rng.choice([0.0, 0.2])
        points = np.column_stack([np.cumsum(rng.normal(0, 0.01, n)), rng.random(n) * 0.06, np.zeros(n)])
        on = np.flatnonzero(rng.random(n) < 0.3)
        if len(on):
            assert np.array_equal(_nearest(on, n), on[np.abs(np.arange(n)[:, None] - on[None]).argmin(axis=1)])
        low = (points[:, 1] < np.percentile(points[:, 1], 5) + 0.03) & (np.abs(np.gradient(points[:, 0])) * 60 < 1.0)
        low_slow, speed = low_and_speed(points, 60.0)
        assert np.array_equal(low_slow & (speed < 1.0), low)
        runs, k = label(low | down)
        expected = down.copy()
        for run in range(1, k + 1):
            frames = np.flatnonzero(runs == run)
            started = frames[down[frames]]
            if len(started):
                expected[started[0]:frames[-1] + 1] = True
        assert np.array_equal(held_while_low(down, low), expected)


@pytest.mark.parametrize(("method", "skate_m"), [("paper", 0.01), ("gaitweb", 0.02)])
def test_synthesized_bvh_rereads_loops_and_keeps_feet_planted(population, tmp_path, method, skate_m):
    """The edited blend of the gaitweb method skates a little more than the paper's plain blend (its legs no
    longer match the blend's root path exactly; IK pins what it can)."""
    database, model, held_out = population
    query_path = tmp_path / "query.bvh"
    save_bvh(held_out[0], query_path)
    out = tmp_path / "out.bvh"
    motion, report = synthesize(query_path, database, model, method=method, n_cycles=4, output=out)
    back = load(out)
    assert back.is_rotational and back.n_frames == motion.n_frames
    np.testing.assert_allclose(back.world_positions(), motion.world_positions(), atol=1e-5)
    # loops: the last pose is the first one carried forward by the walked distance
    pos = back.world_positions()
    travel = (pos[-1, 0] - pos[0, 0]) * np.array([1.0, 0.0, 1.0])
    assert np.linalg.norm(pos[-1] - travel - pos[0], axis=1).max() < 1e-3
    assert report["quality"]["seam"]["position_m"] < 1e-3
    # walks straight along +Z
    pelvis = back.pelvis_trajectory()
    assert pelvis[-1, 2] - pelvis[0, 2] > 4 * 0.9 and abs(pelvis[-1, 0] - pelvis[0, 0]) < 0.02
    assert foot_skate(back)["max_m"] < skate_m
    assert report["quality"]["foot_skate"]["contacts"] >= 6


def test_report_holds_selection_weights_timings_and_quality(population, tmp_path):
    database, model, held_out = population
    reports = [synthesize(q, database, model, method="paper", output=tmp_path / "o.bvh")[1] for q in held_out]
    modes = [r["mode"] for r in reports]
    assert set(modes) <= {"similar", "fallback_nearest"} and "similar" in modes
    report = reports[modes.index("similar")]
    assert not report["fallback_used"] and report["database"]["similar"] >= len(report["blend"])
    weights = [b["weight"] for b in report["blend"]]
    assert sum(weights) == pytest.approx(1.0)
    distances = [b["distance"] for b in report["blend"]]
    assert distances == sorted(distances) and weights == sorted(weights, reverse=True)
    assert all(b["probability_similar"] >= 0.5 for b in report["blend"])
    for stage in ("read", "filter", "cycles", "descriptor", "classify", "blend", "retarget", "plant_and_loop", "write"):
        assert report["timings_s"][stage] >= 0
    q = report["quality"]
    assert q["descriptor_distance_to_query"] < q["query_to_median_database_walk"]
    assert q["jerk_m_s3"]["output"] > 0 and q["jerk_m_s3"]["query"] > 0
    json.dumps(report)


@pytest.mark.parametrize("method", ["paper", "gaitweb"])
def test_output_descriptor_is_nearer_the_query_than_the_median_gait(population, method):
    database, model, held_out = population
    for query in held_out:
        motion, report = synthesize(query, database, model, method=method, quality=False)
        x = output_descriptor(motion)
        from synthesis.database import descriptor_distances

        d_out = descriptor_distances(np.asarray(report["query"]["descriptor"]), x[None], database.scale)[0]
        assert d_out < np.median(database.distances(np.asarray(report["query"]["descriptor"])))


def test_fallback_to_nearest_when_nothing_is_similar(population):
    database, _, held_out = population
    _, report = synthesize(held_out[0], database, Says(DISSIMILAR), method="paper", quality=False)
    assert report["mode"] == "fallback_nearest" and report["fallback_used"]
    assert len(report["blend"]) == K_FALLBACK
    nearest = np.sort(database.distances(np.asarray(report["query"]["descriptor"])))[:K_FALLBACK]
    np.testing.assert_allclose([b["distance"] for b in report["blend"]], nearest)


def test_dissimilar_gives_the_walk_the_classifier_is_surest_about(population):
    database, model, held_out = population
    _, report = synthesize(held_out[0], database, model, dissimilar=True)
    assert report["mode"] == "most_dissimilar" and len(report["blend"]) == 1
    chosen = report["blend"][0]
    _, probabilities = model.predict_similar(np.asarray(report["query"]["descriptor"]), database.descriptors)
    assert chosen["probability_similar"] == pytest.approx(probabilities.min())
    q = report["quality"]
    assert q["descriptor_distance_to_query"] > q["query_to_nearest_database_walk"]


def test_output_takes_the_capture_proportions(population):
    database, model, _ = population
    tall = with_changes(WalkerParams.random(501), height_m=1.98)
    query = generate_walker(tall, duration_s=5.0)
    motion, report = synthesize(query, database, model, quality=False)
    assert motion.skeleton.leg_length() == pytest.approx(query.skeleton.leg_length(), rel=0.03)
    assert report["proportions"]["source"] == "capture bone lengths"


def test_given_skeleton_is_used(population, tmp_path):
    database, model, held_out = population
    small = generate_walker(with_changes(WalkerParams.random(77), height_m=1.5), duration_s=1.0)
    motion, report = synthesize(held_out[0], database, model, skeleton=small.skeleton, quality=False)
    np.testing.assert_allclose(motion.skeleton.offsets[1:], small.skeleton.offsets[1:])
    assert report["proportions"]["source"] == "given skeleton"


def test_bad_input_raises_gaitweb_errors(population, tmp_path):
    database, model, held_out = population
    with pytest.raises(GaitwebError, match="cycles"):
        synthesize(held_out[0], database, model, n_cycles=0)
    standing = generate_walker(3, duration_s=4.0)
    still = standing.copy(root_positions=np.repeat(standing.root_positions[:1], standing.n_frames, axis=0),
                          rotations=np.repeat(standing.rotations[:1], standing.n_frames, axis=0))
    with pytest.raises(GaitwebError):
        synthesize(still, database, model)


def test_database_cache_is_reused_and_rebuilt_when_a_file_changes(tmp_path):
    folder = tmp_path / "walks"
    folder.mkdir()
    for seed in (1, 2, 3):
        save_bvh(generate_walker(seed, duration_s=4.0), folder / f"w{seed}.bvh")
    (folder / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    seen: list[str] = []
    first = GaitDatabase.open(folder, progress=seen.append)
    assert sorted(seen) == ["broken.bvh", "w1.bvh", "w2.bvh", "w3.bvh"]
    assert len(first) == 3 and "broken.bvh" in first.skipped
    seen.clear()
    again = GaitDatabase.open(folder, progress=seen.append)
    assert seen == []
    np.testing.assert_array_equal(again.descriptors, first.descriptors)
    save_bvh(generate_walker(9, duration_s=4.0), folder / "w2.bvh")
    changed = GaitDatabase.open(folder, progress=seen.append)
    assert seen == ["w2.bvh"]
    k = changed.ids.index("w2.bvh")
    assert not np.allclose(changed.descriptors[k], first.descriptors[k])
    np.testing.assert_array_equal(changed.descriptors[changed.ids.index("w1.bvh")],
                                  first.descriptors[first.ids.index("w1.bvh")])


def test_database_of_real_mocap_is_cached_outside_a_read_only_folder(shared_data, tmp_path, monkeypatch):
    """No ``cache=``: the fallback decides. A folder without write bits (../shared/data; root may still write
    there) gets its cache in the user's cache folder, keyed by the folder's path."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    folder = tmp_path / "walks"
    folder.mkdir()
    for name in ("07_01.bvh", "08_01.bvh", "02_01.bvh"):
        shutil.copy(shared_data / "mocap" / "cmu_mb_bvh_01-09" / name, folder / name)
    folder.chmod(0o555)
    try:
        database = GaitDatabase.open(folder)
        expected = default_cache(folder)
    finally:
        folder.chmod(0o755)
    assert len(database) == 3 and database.rotations.shape[2] == database.skeleton.n_joints
    assert not (folder / ".gaitweb-cache").exists()
    assert list((tmp_path / "xdg" / "gaitweb").iterdir()) == [expected]
    assert default_cache(tmp_path) == tmp_path / ".gaitweb-cache"  # a writable folder keeps its own


def test_empty_database_folder_is_an_error(tmp_path):
    with pytest.raises(GaitwebError, match="no usable walk"):
        GaitDatabase.open(tmp_path)


def gaitweb(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from study.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=300)


def test_cli_synthesize_writes_bvh_and_report(population, tmp_path):
    database, model, held_out = population
    walks = tmp_path / "db"
    walks.mkdir()
    for k, seed in enumerate(range(40, 52)):
        save_bvh(generate_walker(seed, duration_s=4.0), walks / f"w{k:02d}.bvh")
    model_dir = save_model(tmp_path / "model", model.classifier, model.settings, model.gait_ids, model.table,
                           {"card_format": CARD_FORMAT, "versions": {"scikit-learn": sklearn.__version__}})
    assert load_model(model_dir).predict_similar(database.descriptors[0], database.descriptors)[0][0] == SIMILAR
    query = tmp_path / "q.bvh"
    save_bvh(held_out[0], query)
    out, report = tmp_path / "out.bvh", tmp_path / "r.json"
    done = gaitweb("synthesize", str(query), "--database", str(walks), "--model", str(model_dir), "-o", str(out),
                   "--cycles", "3", "--report", str(report))
    assert done.returncode == 0, done.stderr
    assert load(out).n_frames > 100
    written = json.loads(report.read_text())
    assert written["cycle"]["n_cycles"] == 3
    skate = written["quality"]["foot_skate"]  # the line names the contacts it measured over, never a bare 0
    assert done.stdout.strip().endswith(f"foot skate {describe_skate(skate)}")
    assert skate["contacts"] > 0 and "contacts)" in done.stdout
    bad = tmp_path / "bad.bvh"
    bad.write_text("not a motion file\n")
    failed = gaitweb("synthesize", str(bad), "--database", str(walks), "--model", str(model_dir), "-o",
                     str(tmp_path / "x.bvh"))
    assert failed.returncode == 2
    assert failed.stderr.startswith("gaitweb: error:") and len(failed.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.bvh").exists()


def test_real_capture_against_a_real_mocap_database(shared_data, tmp_path):
    """CMU S12, seen only through the Kinect-like noise model, against the CMU walks of S02–S08, by the paper's
    method on the paper's descriptor (the gaitweb method is judged on held-out people below)."""
    from scipy.spatial.distance import pdist, squareform

    from motion.noise import kinect_capture
    from synthesis.database import descriptor_distances, make_entry, reference_skeleton

    database = GaitDatabase.open(shared_data / "mocap" / "cmu_mb_bvh_01-09", cache=tmp_path / "cache")
    subjects = [i["id"].split("_")[0] for i in database.info]
    distance = squareform(pdist(database.descriptors,
                                lambda a, b: descriptor_distances(a, b[None], database.scale)[0]))
    model = train_pair_model(database.descriptors, distance, subjects)
    clean = load(shared_data / "mocap" / "cmu_bvh_misc" / "cmu_12_01_walk.bvh")
    query = kinect_capture(clean, seed=3)
    out = tmp_path / "s12.bvh"
    motion, report = synthesize(query, database, model, method="paper", n_cycles=3, output=out)
    back = load(out)
    assert back.n_frames == motion.n_frames and report["query"]["fps"] == pytest.approx(30.0)
    assert report["quality"]["seam"]["position_m"] < 1e-3
    assert foot_skate(back)["max_m"] < 0.01
    # nearer the subject's clean gait than the median database walk is
    x_clean = make_entry(clean, reference_skeleton()).descriptor
    d_out = descriptor_distances(x_clean, output_descriptor(motion)[None], database.scale)[0]
    assert d_out < np.median(database.distances(x_clean))


# ------------------------------------------------------------------ the gaitweb method on held-out people
class Gated:
    """A stand-in trained model that calls every walk similar, and says whether it may filter, and of which
    descriptor kind its features are (as ``analysis.models.TrainedModel`` does)."""

    def __init__(self, usable: bool, kind: str = "paper"):
        self.usable_as_filter = (usable, "stand-in: " + ("beats" if usable else "does not beat") + " the threshold")
        self.descriptor_kind = kind
        self.widths: list[int] = []

    def features(self, motion):
        from analysis.robust import robust_features

        return robust_features(motion)

    def predict_similar(self, x, X):
        self.widths.append(np.asarray(X).shape[1])
        return np.full(len(X), SIMILAR), np.full(len(X), 0.9)


def test_gaitweb_weights_are_a_distribution_and_the_report_says_what_was_matched(population):
    database, model, held_out = population
    motion, report = synthesize(held_out[1], database, model)
    assert report["method"] == "gaitweb" and report["mode"] == "fit"
    weights = np.array([b["weight"] for b in report["blend"]])
    assert weights.min() > 0 and weights.sum() == pytest.approx(1.0)
    matched = report["matched"]
    assert matched["cycles_used"]["left"] >= 1 and matched["cycles_used"]["right"] >= 1
    for angle in ("left_hip", "right_hip", "left_forearm", "right_forearm"):
        for part in ("amplitude", "offset"):
            figure = matched[angle][part]
            if figure["matched"]:
                assert figure["output"] == pytest.approx(figure["query"], abs=0.05), (angle, part)
    assert matched["cycle_duration_s"]["output"] == pytest.approx(matched["cycle_duration_s"]["query"], rel=0.02)
    unmeasured = synthesize(held_out[1], database, model, quality=False)[1]["matched"]  # measured with the quality
    assert unmeasured["left_hip"]["amplitude"]["output"] is None
    assert unmeasured["left_hip"]["amplitude"]["query"] == matched["left_hip"]["amplitude"]["query"]


def test_a_model_that_may_not_filter_is_not_used_and_the_report_says_why(population):
    database, _, held_out = population
    gated = Gated(usable=False)
    _, report = synthesize(held_out[0], database, gated, quality=False)
    assert report["model"] == {"used_as_filter": False, "reason": gated.usable_as_filter[1], "descriptor_kind": "paper"}
    assert report["fit"]["candidates"].startswith("every walk") and gated.widths == []
    _, unfiltered = synthesize(held_out[0], database, None, quality=False)
    assert [b["id"] for b in report["blend"]] == [b["id"] for b in unfiltered["blend"]]
    _, paper = synthesize(held_out[0], database, Gated(usable=False), method="paper", quality=False)
    assert paper["mode"] == "fallback_nearest" and not paper["model"]["used_as_filter"]


def test_a_model_of_another_descriptor_kind_sees_that_kind(population):
    database, _, held_out = population
    robust = Gated(usable=True, kind="robust")
    _, report = synthesize(held_out[0], database, robust, quality=False)
    assert robust.widths == [19]  # the robust features of every database walk, not the paper's 24
    assert report["model"]["descriptor_kind"] == "robust" and report["database"]["similar"] == len(database)


@pytest.fixture(scope="module")
def shared_walks(shared_data, tmp_path_factory):
    """The shared mocap walks as a database, and each walk's kinematic signature from its recording."""
    from analysis.kinematics import kinematic_signature

    database = GaitDatabase.open(shared_data / "mocap", cache=tmp_path_factory.mktemp("mocap-cache"))
    signatures = {}
    for info in database.info:
        try:
            signatures[info["id"]] = kinematic_signature(load(info["source"]))
        except GaitwebError:
            continue
    return database, signatures


def _held_out_distances(database, signatures, query, target, leave_out: str):
    """Kinematic distances to the target walk of: the gaitweb output, the paper's output, the database walk
    nearest the query, the median database walk (database without ``leave_out``, scale from its walks)."""
    from analysis.kinematics import kinematic_distance, kinematic_scale, kinematic_signature

    keep = np.array([leave_out not in i for i in database.ids])
    reduced = database.subset(keep)
    walks = [signatures[i] for i in reduced.ids if i in signatures]
    scale = kinematic_scale(walks)
    person = kinematic_signature(load(target))
    asked = kinematic_signature(query if isinstance(query, Motion) else load(query))
    out = {m: kinematic_distance(kinematic_signature(synthesize(query, reduced, None, method=m, quality=False)[0]),
                                 person, scale) for m in ("gaitweb", "paper")}
    nearest = min(walks, key=lambda w: kinematic_distance(asked, w, scale))
    out["nearest"] = kinematic_distance(nearest, person, scale)
    out["median"] = float(np.median([kinematic_distance(w, person, scale) for w in walks]))
    return out


@pytest.mark.parametrize(("query", "target", "leave_out"), [
    ("mocap/cmu_mb_bvh_01-09/08_01.bvh", "mocap/cmu_mb_bvh_01-09/08_02.bvh", "/08_"),
    ("kinect/ucalgary_btlabs/sub4/Run1/subject4_Seq_1_Gen_M_GeometricPositions_N.csv",
     "kinect/ucalgary_btlabs/sub4/Run2/subject4_Seq_2_Gen_M_GeometricPositions_N.csv", "no walk of this person"),
    ("kinect/andersson_kinectgait/Person002/1.txt", "kinect/andersson_kinectgait/Person002/2.txt", "no walk"),
])
def test_gaitweb_output_is_nearer_the_persons_other_walk(shared_data, shared_walks, query, target, leave_out):
    """Held out: the database holds no walk of the person; the target is the person's other walk."""
    d = _held_out_distances(*shared_walks, shared_data / query, shared_data / target, leave_out)
    assert d["gaitweb"] < d["paper"] and d["gaitweb"] < d["nearest"] and d["gaitweb"] < d["median"], d


def test_gaitweb_output_from_a_kinect_file_read_back(shared_data, shared_walks, tmp_path):
    """CMU S07 seen through the Kinect noise model from the side, written as the sensor's CSV and read back.
    The far (right) hip is hidden behind the torso and only inferred in most frames: its thigh and knee
    figures are not matched (``synthesis.targets``), or the output copied the guessed hip (2.39 from the
    other walk against the paper's 1.93)."""
    from synthesis.evaluate import kinect_like_query

    capture = kinect_like_query(load(shared_data / "mocap/cmu_mb_bvh_01-09/07_01.bvh"), tmp_path, "q", seed=0,
                                camera="side")
    d = _held_out_distances(*shared_walks, capture, shared_data / "mocap/cmu_mb_bvh_01-09/07_02.bvh", "/07_")
    assert d["gaitweb"] < d["paper"] and d["gaitweb"] < d["nearest"] and d["gaitweb"] < d["median"], d


@pytest.mark.parametrize("query", ["kinect/andersson_kinectgait/Person006/1.txt",
                                   "kinect/ucalgary_btlabs/sub5/Run1/subject5_Seq_1_Gen_F_GeometricPositions_N.csv"])
def test_gaitweb_output_of_a_real_capture_stands_planted(shared_data, shared_walks, query):
    """The edited blend's stances need the leg IK to turn a thigh by up to about 0.3 rad (its feet were
    edited apart from the blend's root path); the IK is kept, not dropped for a skating output."""
    motion, _ = synthesize(shared_data / query, shared_walks[0], None, quality=False)
    skate = foot_skate(motion)
    assert motion.meta["planting"] == "planted"
    assert skate["contacts"] >= 6 and skate["max_m"] < 0.01, skate


def test_gaitweb_output_keeps_the_query_cadence_and_stride(shared_data, shared_walks):
    from analysis.kinematics import kinematic_signature

    database, _ = shared_walks
    query = shared_data / "mocap/cmu_mb_bvh_01-09/08_01.bvh"
    motion, _ = synthesize(query, database.subset(np.array(["/08_" not in i for i in database.ids])), None,
                           quality=False)
    asked, got = kinematic_signature(load(query)).scalars, kinematic_signature(motion).scalars
    assert got["cadence"] == pytest.approx(asked["cadence"], rel=0.03)
    assert got["stride"] == pytest.approx(asked["stride"], rel=0.1)


def test_a_trained_robust_curves_model_is_taken_by_synthesis(population, tmp_path, monkeypatch):
    """``gaitweb train --descriptor robust-curves`` makes a model synthesis accepts as its descriptor: every
    database walk, replayed from its mean cycle, is described by that kind (55 finite numbers)."""
    from click.testing import CliRunner

    from analysis.descriptors import descriptor_names
    from analysis.simulate import simulate_study
    from study.cli import gaitweb
    from synthesis.kinds import database_features

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    study = simulate_study(10, 2, seed=3)
    study.write_motions(tmp_path / "motions")
    result = CliRunner().invoke(gaitweb, ["train", str(study.to_csv(tmp_path / "study.csv")), "--motions",
                                          str(tmp_path / "motions"), "-o", str(tmp_path / "models" / "m"),
                                          "--repeats", "1", "--descriptor", "robust-curves", "--model", "paper-mlp"])
    assert result.exit_code == 0, result.output + repr(result.exception)
    model = load_model(tmp_path / "models" / "m")
    assert model.descriptor_kind == "robust-curves" and model.card["features"]["names"] == list(
        descriptor_names("robust-curves"))
    database, _, held_out = population
    X = database_features(database, model)
    assert X.shape == (len(database), 55) and np.isfinite(X).all()
    _, report = synthesize(held_out[0], database, model, quality=False)
    assert report["model"]["descriptor_kind"] == "robust-curves"


def test_planting_hands_the_next_pass_the_kinematics_of_its_result():
    """A planting pass's result gets its kinematics by redoing the legs only: bit for bit what a whole
    forward kinematics pass gives; two passes plant as two passes on fresh motions do."""
    from synthesis.feet import _legs_moved, _plant_once, plant_feet

    walk = generate_walker(7, duration_s=2.0)
    walk = walk.copy(root_positions=walk.root_positions + np.array([0.0, 0.0, 0.3]) * walk.times[:, None])  # skating

    def fresh_pass(motion, height_tol):
        return _plant_once(motion, height_tol, 0.5, (motion.global_quaternions(), motion.world_positions()))

    planted = fresh_pass(walk, 0.03)
    assert not np.array_equal(planted.rotations, walk.rotations)
    glob, positions = _legs_moved(planted, (walk.global_quaternions(), walk.world_positions()))
    assert np.array_equal(glob, planted.global_quaternions())
    assert np.array_equal(positions, planted.world_positions())
    plantings = []
    for height_tol in (0.03, 0.015):
        twice = fresh_pass(fresh_pass(walk, height_tol), height_tol)
        plantings.append(plant_feet(walk, height_tol, 0.5, passes=2).rotations)
        assert np.array_equal(plantings[-1], twice.rotations)
    assert not np.array_equal(*plantings)
