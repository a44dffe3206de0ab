"""On the real walks in ../shared/data, walks of one person are nearer in descriptor space than walks of
different people: rank-1 identification for the paper's descriptor, the robust variants and the CLI's best
gait descriptor, ``robust-curves`` (goals of issue 11: ≥ 0.80 on the Kinect v2 people, ≥ 0.70 on Kinect v1).

Threshold: a one-sided exact binomial test against chance at α = 0.05. Chance is the rate at which a
random other walk is the same person's (1/(n−1) for two walks per person); the test demands at least the
smallest number of hits k with P(X ≥ k | chance) < 0.05, e.g. 4 of 24 UCalgary queries (chance 4 %) or 4
of 16 Andersson queries (chance 7 %). α = 0.05 rather than 0.01 because the staged sets are small (8
Andersson people, 4 CMU subjects): at 0.01 a single query decides the outcome, and the numbers move by
that much whenever the Kinect reader's choice of segment changes.
Duplicated recordings (UCalgary sub10 is a byte copy of sub4) are dropped by content hash, or a query
would find its own copy. Walks without a complete cycle (UCalgary sub7 run 1 for the left foot) are
listed and left out.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom, mannwhitneyu
from sklearn.feature_selection import f_classif

from analysis.descriptor import PHASE_COLUMNS, DescriptorError
from analysis.descriptors import describe, descriptor_distances
from analysis.evaluation import feature_distances, rank1_chance, rank1_identification
from analysis.robust import RepeatabilityWeighting
from motion.cycles import recording_cycles
from motion.io import load_segments

ALPHA = 0.05
CMU_WALKS = {"S02": ["cmu_mb_bvh_01-09/02_01.bvh", "cmu_mb_bvh_01-09/02_02.bvh"],
             "S07": ["cmu_mb_bvh_01-09/07_01.bvh", "cmu_mb_bvh_01-09/07_02.bvh", "cmu_mb_bvh_01-09/07_04.bvh"],
             "S08": ["cmu_mb_bvh_01-09/08_01.bvh", "cmu_mb_bvh_01-09/08_02.bvh", "cmu_mb_bvh_01-09/08_04.bvh"],
             "S16": ["cmu_asfamc/S16/16_15.amc", "cmu_asfamc/S16/origin1.amc"]}


def _walks(data: Path) -> dict[str, list[tuple[str, Path]]]:
    andersson = sorted(data.glob("kinect/andersson_kinectgait/Person*/[12].txt"))
    ucalgary = sorted(data.glob("kinect/ucalgary_btlabs/sub*/Run*/*_N.csv"),
                      key=lambda p: (int(p.parts[-3].removeprefix("sub")), p.name))      # sub4 before its copy sub10
    return {
        "Andersson Kinect v1": [(p.parent.name, p) for p in andersson],
        "UCalgary Kinect v2": [(p.parts[-3], p) for p in ucalgary],
        "CMU mocap": [(s, data / "mocap" / f) for s, files in CMU_WALKS.items() for f in files],
        # S35 is listed in the brief but not staged in ../shared/data (SOURCES.md); S16's 16_15.bvh is the
        # same take as 16_15.amc, so only the AMC counts.
    }


@pytest.fixture(scope="module")
def identification(shared_data: Path) -> dict[str, dict]:
    results = {}
    for dataset, walks in _walks(shared_data).items():
        seen, subjects, paper, robust, body, curves, skipped = set(), [], [], [], [], [], []
        for subject, path in walks:
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
            if digest in seen:
                skipped.append(f"{path.name} (duplicate)")
                continue
            seen.add(digest)
            recording = recording_cycles(load_segments(path), source=str(path))      # every segment
            try:
                paper_row = describe(recording, "paper")
                robust_row = describe(recording, "robust")
                body_row = describe(recording, "robust-body")
                curves_row = describe(recording, "robust-curves")
            except DescriptorError:
                skipped.append(f"{subject}/{path.name} (no cycle)")
                continue
            subjects.append(subject)
            paper.append(paper_row)
            robust.append(robust_row)
            body.append(body_row)
            curves.append(curves_row)
        subjects, paper, robust, body = np.array(subjects), np.array(paper), np.array(robust), np.array(body)
        curves = np.array(curves)
        results[dataset] = {
            "subjects": subjects, "paper": paper, "robust": robust, "skipped": skipped,
            "paper_hits": rank1_identification(feature_distances(paper, PHASE_COLUMNS), subjects),
            "robust_hits": rank1_identification(feature_distances(robust), subjects),
            "weighted_hits": _leave_one_subject_out_weighted(robust, subjects),
            "body_hits": rank1_identification(feature_distances(body), subjects),
            "body_weighted_hits": _leave_one_subject_out_weighted(body, subjects),
            "curves_hits": rank1_identification(descriptor_distances(curves, "robust-curves"), subjects),
            "flat_curves_hits": rank1_identification(feature_distances(curves), subjects),
            "chance": rank1_chance(subjects),
        }
    _print_table(results)
    return results


def _leave_one_subject_out_weighted(features: np.ndarray, subjects: np.ndarray) -> np.ndarray:
    """Rank-1 hits with repeatability weights learned on every subject but the query's (no peeking)."""
    queries = (subjects[:, None] == subjects[None, :]).sum(axis=1) > 1
    hits = np.zeros(len(subjects), dtype=bool)
    for subject in np.unique(subjects[queries]):
        weighted = RepeatabilityWeighting().fit(features[subjects != subject], subjects[subjects != subject])
        z = weighted.transform(features)
        d = np.linalg.norm(z[:, None] - z[None, :], axis=-1)
        mine = subjects == subject
        hits[mine] = rank1_identification(d, subjects)[mine[queries]]
    return hits[queries]


def _needed(n: int, chance: float) -> int:
    return next(k for k in range(n + 1) if binom.sf(k - 1, n, chance) < ALPHA)


def _print_table(results: dict[str, dict]) -> None:
    print("\nrank-1 identification (nearest other walk is the same person's)")
    print(f"{'dataset':22}{'walks':>6}{'people':>7}{'chance':>8}{'needed':>8}{'paper':>8}{'robust':>8}{'weighted':>9}"
          f"{'body':>7}{'body+w':>8}{'curves':>8}{'flat':>6}")
    for dataset, r in results.items():
        n = len(r["paper_hits"])
        print(f"{dataset:22}{len(r['subjects']):>6}{len(set(r['subjects'])):>7}{r['chance']:>8.3f}"
              f"{_needed(n, r['chance']) / n:>8.3f}{r['paper_hits'].mean():>8.3f}{r['robust_hits'].mean():>8.3f}"
              f"{r['weighted_hits'].mean():>9.3f}{r['body_hits'].mean():>7.3f}{r['body_weighted_hits'].mean():>8.3f}"
              f"{r['curves_hits'].mean():>8.3f}{r['flat_curves_hits'].mean():>6.3f}"
              f"   skipped: {', '.join(r['skipped']) or '-'}")
    print("between/within-subject variance ratio F (one-way ANOVA; ~1 = no identity), median per group")
    for dataset, r in results.items():
        f_paper, _ = f_classif(r["paper"], r["subjects"])
        f_robust, _ = f_classif(r["robust"], r["subjects"])
        groups = {"speed std": f_paper[20:24], "speed mean": f_paper[16:20], "raw phases": f_paper[PHASE_COLUMNS],
                  "amplitudes+offsets": np.delete(f_paper[:12], PHASE_COLUMNS),
                  "relative phases (robust)": f_robust[[2, 3, 5, 6, 8, 9]]}
        print(f"  {dataset:22}" + "  ".join(f"{k} {np.median(v):.1f}" for k, v in groups.items()))


@pytest.mark.parametrize("dataset", ["Andersson Kinect v1", "UCalgary Kinect v2", "CMU mocap"])
@pytest.mark.parametrize("variant", ["paper", "robust", "curves"])
def test_rank1_identification_beats_chance(identification, dataset, variant):
    r = identification[dataset]
    hits = r[f"{variant}_hits"]
    assert len(hits) >= 10, f"too few queries in {dataset}: {len(hits)}"
    assert hits.sum() >= _needed(len(hits), r["chance"]), (
        f"{dataset} {variant}: {hits.sum()}/{len(hits)} rank-1 hits, chance {r['chance']:.3f}")


@pytest.mark.parametrize("dataset", ["Andersson Kinect v1", "UCalgary Kinect v2", "CMU mocap"])
def test_same_person_walks_are_nearer_than_other_peoples(identification, dataset):
    """Within-person distances lie below between-person ones (Mann–Whitney at α: only 8 within-person pairs
    in Andersson and CMU, and pair distances share walks, so the p-value is indicative)."""
    r = identification[dataset]
    d = feature_distances(r["paper"], PHASE_COLUMNS)
    same = r["subjects"][:, None] == r["subjects"][None, :]
    upper = np.triu(np.ones_like(same), k=1)
    within, between = d[same & upper], d[~same & upper]
    assert np.median(within) < np.median(between)
    assert mannwhitneyu(within, between, alternative="less").pvalue < ALPHA


def test_duplicates_are_dropped(identification):
    kept = set(identification["UCalgary Kinect v2"]["subjects"])
    assert "sub4" in kept and "sub10" not in kept


# Floors measured on these walks (every segment, docs/identity.md), with a margin of about two queries:
# robust 0.56 (Andersson v1), robust-weighted 0.79 (UCalgary v2), robust-body 0.625 (v1) and robust-body with
# weights 0.83 (v2); they guard the older kinds against regressions.
BEST_CLI_FLOORS = [("Andersson Kinect v1", "robust_hits", 0.43), ("UCalgary Kinect v2", "weighted_hits", 0.70),
                   ("Andersson Kinect v1", "body_hits", 0.50), ("UCalgary Kinect v2", "body_weighted_hits", 0.75)]


@pytest.mark.parametrize(("dataset", "variant", "floor"), BEST_CLI_FLOORS)
def test_older_cli_descriptors_keep_their_measured_rank1(identification, dataset, variant, floor):
    hits = identification[dataset][variant]
    assert hits.mean() >= floor, f"{dataset} {variant}: rank-1 {hits.mean():.3f} below the measured floor {floor}"
    assert hits.mean() > identification[dataset]["chance"] * 5


# Issue 11's goals for the CLI's best gait descriptor (measured: 14 of 16 on v1, 21 of 24 on v2, 8 of 10 CMU).
GAIT_GOALS = [("Andersson Kinect v1", 0.70), ("UCalgary Kinect v2", 0.80)]


@pytest.mark.parametrize(("dataset", "goal"), GAIT_GOALS)
def test_best_gait_descriptor_reaches_the_identity_goal(identification, dataset, goal):
    """``gaitweb features --descriptor robust-curves``, compared by group (nothing learned, so no person's
    walks can leak into the comparison of its own), reaches issue 11's rank-1 goal."""
    r = identification[dataset]
    hits = r["curves_hits"]
    assert hits.mean() >= goal, f"{dataset} robust-curves: {hits.sum()}/{len(hits)} rank-1 hits, goal {goal}"
    assert hits.mean() > r["robust_hits"].mean(), "the curves must add to the robust features they extend"


def test_the_curve_groups_matter(identification):
    """Without the group weights (every curve sample a feature of its own) the curves drown the rest:
    the grouped distance identifies more walks on both Kinect sets."""
    for dataset, _ in GAIT_GOALS:
        r = identification[dataset]
        assert r["curves_hits"].sum() > r["flat_curves_hits"].sum(), dataset
