"""Gait families (paper section 5.4): gaits that all stay near one query yet differ visibly from each other.

A random walk on the blend weights (the paper's way) moves the members by a few hundredths of the
database's spread: five copies of one walk. Here every member is the gaitweb method's output for the query
(``synthesis.pipeline``: fitted weights, cycle edited to the query's figures) with two changes:

* its edit targets are moved along its own direction in the space of the editable figures (hip, forearm
  and knee amplitude and offset, both sides together; step width; trunk lean; cycle duration), each
  figure in units of its spread over the database; the directions are orthogonal (as far as there are
  figures), so the members are about equally far apart;
* its blend weights are mixed with random weights over the fit's candidate walks (a share that grows
  with the step), so what the edit does not touch (the spine, the feet, the style of the blend) varies too.

The step is calibrated so that the family's spread, the median pairwise distance between members in the
gait features of the weight fit (``synthesis.fit``: hip, forearm and knee sinusoids, hands, speed,
cadence, stride, step width, trunk lean; each standardized by its spread over the database), is
``epsilon`` × the database's spread (the median pairwise distance between its walks in the same units):
two rounds, the second rescaled by the first's measured spread. The descriptor's per-quarter speed
deviations are left out of that yardstick: a few mm/s of planting jitter would pass for a different
gait. Members stay near the query because the spread is a share of the database's; the report gives
every member's distance to the query beside the database walks' distances to it, the model's
probability where there is a model, and the spread by the independent kinematic yardstick
(``analysis.kinematics``) beside the database's.
"""

from __future__ import annotations

import os
import weakref
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.distance import pdist, squareform

from motion import Motion, Skeleton
from motion.errors import GaitwebError

from .database import GaitDatabase
from .edit import edit_cycle
from .fit import fit_features
from .kinds import PAPER, replayed_walk
from .pipeline import (
    OUTPUT_FPS,
    FitTables,
    Gate,
    Query,
    SimilarityModel,
    blended_cycle,
    fit_selection,
    fitted_skeleton,
    looped_motion,
    on_skeleton,
    output_descriptor,
    output_features,
    read_query,
)
from .targets import ALL_NAMES, GaitTargets, estimate_targets

DEFAULT_EPSILON = 0.3
SPREAD_SAMPLE = 500
KINEMATIC_SAMPLE = 60
CALIBRATION_ROUNDS = 2
MIX_PER_STEP = 0.25      # share of random weights per unit of step (in database spreads), at most 0.5
STEPPED = (("hip", "amplitude"), ("hip", "offset"), ("forearm", "amplitude"), ("forearm", "offset"),
           ("knee", "amplitude"), ("knee", "offset"))
"""The figures a member's step moves (both sides together), beside step width, trunk lean and duration."""
N_DIRECTIONS = len(STEPPED) + 3
MIN_TRUST = 0.2

_KINEMATICS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@dataclass
class Member:
    """A synthesized walk, the walks it blends and their weights, its descriptor and fit features."""

    motion: Motion
    weights: np.ndarray
    descriptor: np.ndarray
    indices: np.ndarray
    features: np.ndarray


def directions(count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` unit directions (count, N_DIRECTIONS): orthonormal as far as the dimensions allow."""
    draws = rng.standard_normal((max(count, N_DIRECTIONS), N_DIRECTIONS))
    basis, _ = np.linalg.qr(draws[:N_DIRECTIONS].T)
    extra = draws[N_DIRECTIONS:count]
    out = np.vstack([basis.T, extra / np.linalg.norm(extra, axis=1, keepdims=True)]) if count > N_DIRECTIONS else basis.T
    return out[:count]


def stepped_targets(targets: GaitTargets, step: np.ndarray, scale: np.ndarray, duration_scale: float) -> GaitTargets:
    """The targets moved by ``step`` (N_DIRECTIONS,) figure spreads, so that the edit's goal moves by that
    much (a figure trusted with confidence c moves the goal by c × its change, so it is changed by step / c);
    figures the query does not show reliably are not stepped."""
    values = np.concatenate([targets.descriptor, targets.figures])
    trust = np.ones_like(values) if targets.confidence is None else targets.confidence
    moved = [(f"{side}_{segment}_{part}", step[k]) for k, (segment, part) in enumerate(STEPPED)
             for side in ("left", "right")]
    moved += [("step_width_per_leg", step[len(STEPPED)]), ("trunk_lean", step[len(STEPPED) + 1])]
    for name, z in moved:
        if targets.reliable(name):
            i = ALL_NAMES.index(name)
            values[i] += z * scale[i] / max(float(trust[i]), MIN_TRUST)
    n = len(targets.descriptor)
    duration = targets.duration_s
    if targets.reliable("duration"):
        duration = max(0.3, duration + step[len(STEPPED) + 2] * duration_scale)
    return replace(targets, descriptor=values[:n], figures=values[n:], duration_s=duration)


def mixed_weights(indices: np.ndarray, weights: np.ndarray, pool: np.ndarray, share: float,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(indices, weights): the fitted weights with ``share`` of random (Dirichlet) weights over ``pool``."""
    union = np.union1d(indices, pool)
    w = np.zeros(len(union))
    w[np.searchsorted(union, indices)] += (1 - share) * weights
    w[np.searchsorted(union, pool)] += share * rng.dirichlet(np.ones(len(pool)))
    keep = w > 1e-6
    return union[keep], w[keep] / w[keep].sum()


def make_member(database: GaitDatabase, targets: GaitTargets, indices: np.ndarray, weights: np.ndarray,
                skeleton: Skeleton, n_cycles: int, fps: float) -> Member:
    """One walk: the blend of ``indices`` by ``weights`` on ``skeleton``, edited to ``targets``, planted."""
    cycle = on_skeleton(blended_cycle(database, indices, weights), skeleton)
    cycle, _ = edit_cycle(cycle, targets, FitTables.of(database).envelope)
    motion = looped_motion(cycle, n_cycles, fps)
    return Member(motion, weights, output_descriptor(motion), indices, output_features(motion))


def feature_distances(database: GaitDatabase, rows: np.ndarray) -> np.ndarray:
    """Condensed pairwise distances between feature rows (N, F), standardized by the database's spread."""
    return pdist(np.asarray(rows) / FitTables.of(database).feature_scale)


def database_spread(database: GaitDatabase, max_walks: int = SPREAD_SAMPLE) -> float:
    """The database's spread: the median pairwise standardized feature distance between its walks (over a
    random sample of ``max_walks`` in a large database)."""
    rows = FitTables.of(database).features
    if len(rows) > max_walks:
        rows = rows[np.random.default_rng(0).choice(len(rows), max_walks, replace=False)]
    pairwise = feature_distances(database, rows)
    return float(np.median(pairwise)) if pairwise.size else 1.0


def spread_of(members: list[Member], database: GaitDatabase) -> np.ndarray:
    """Pairwise standardized feature distances between members (condensed)."""
    return feature_distances(database, np.stack([m.features for m in members]))


def kinematic_spread(motions: list[Motion], database: GaitDatabase, max_walks: int = KINEMATIC_SAMPLE) -> dict:
    """The independent yardstick (``analysis.kinematics``): the members' median and smallest pairwise
    kinematic distance beside the database's median, z-scored by the database's spread (its walks
    re-played from their cycles; a sample of ``max_walks`` in a large database)."""
    from analysis.kinematics import kinematic_distance, kinematic_scale, kinematic_signature

    if database not in _KINEMATICS:
        picks = range(len(database)) if len(database) <= max_walks else \
            np.random.default_rng(0).choice(len(database), max_walks, replace=False)
        signatures = []
        for i in picks:
            try:
                signatures.append(kinematic_signature(replayed_walk(database, int(i))))
            except GaitwebError:
                continue
        _KINEMATICS[database] = signatures
    walks = _KINEMATICS[database]
    ours = []
    for motion in motions:
        try:
            ours.append(kinematic_signature(motion))
        except GaitwebError:
            continue
    if len(walks) < 2 or len(ours) < 2:
        return {"unavailable": f"fewer than two walks with a gait cycle to compare ({len(ours)} of {len(motions)})"}
    scale = kinematic_scale(walks)
    def pairs(group: list) -> list[float]:
        return [kinematic_distance(a, b, scale) for i, a in enumerate(group) for b in group[i + 1:]]

    among = pairs(ours)
    return {"median_pairwise": float(np.median(among)), "min_pairwise": float(np.min(among)),
            "measured": f"{len(ours)} of {len(motions)}",
            "database_median_pairwise": float(np.median(pairs(walks))),
            "units": "analysis.kinematics distance, z-scored by the database's spread"}


def grow(database: GaitDatabase, targets: GaitTargets, indices: np.ndarray, weights: np.ndarray, pool: np.ndarray,
         skeleton: Skeleton, *, count: int, spread: float, seed: int, n_cycles: int,
         fps: float) -> tuple[list[Member], float]:
    """``count`` members around (targets, weights) whose median pairwise distance is about ``spread``
    (standardized descriptor units), and the step size used (in figure spreads)."""
    tables = FitTables.of(database)
    duration_scale = float(np.std(database.durations)) if len(database) > 1 else 0.1
    step, members = 1.0, []
    for _ in range(CALIBRATION_ROUNDS):
        rng = np.random.default_rng(seed)
        dirs = directions(count, rng)
        members = []
        for k in range(count):
            share = min(0.5, MIX_PER_STEP * step) if count > 1 else 0.0
            idx, w = mixed_weights(indices, weights, pool, share, rng)
            member_targets = stepped_targets(targets, step * dirs[k], tables.figure_scale, duration_scale)
            members.append(make_member(database, member_targets, idx, w, skeleton, n_cycles, fps))
        if count < 2:
            break
        measured = float(np.median(spread_of(members, database)))
        step *= spread / max(measured, 1e-6)
    return members, step


def family(query: Motion | str | os.PathLike, database: GaitDatabase, model: SimilarityModel | None = None, *,
           count: int = 8, epsilon: float = DEFAULT_EPSILON, seed: int = 0, n_cycles: int = 4,
           skeleton: Skeleton | None = None, fps: float = OUTPUT_FPS) -> tuple[list[Motion], dict]:
    """A family of ``count`` gaits around the capture ``query`` whose pairwise spread is ``epsilon`` × the
    database's spread, with its report."""
    if count < 1:
        raise GaitwebError(f"--count must be at least 1, got {count}")
    if not 0 < epsilon <= 2:
        raise GaitwebError(f"--epsilon must be in (0, 2] (a share of the database's spread), got {epsilon}")
    q = read_query(query)
    gate = Gate.of(model)
    targets = estimate_targets(q.segments, FitTables.of(database).figure_scale)
    chosen, fitted, fit_info = fit_selection(q, targets, database, model, gate)
    target, proportions = fitted_skeleton(database, q, skeleton)
    db_spread = database_spread(database)
    members, step = grow(database, targets, chosen.indices, chosen.weights, fitted.candidates, target, count=count,
                         spread=epsilon * db_spread, seed=seed, n_cycles=n_cycles, fps=fps)
    f_query = fit_features(targets.descriptor, targets.figures, targets.duration_s, targets.stride_m, targets.leg_m)[0]
    report = family_report(members, f_query, database, probabilities(q, members, model, gate), gate, epsilon,
                           db_spread, step)
    report.update({"query": q.capture.source, "mode": chosen.mode, "fit": fit_info, "proportions": proportions})
    return [m.motion for m in members], report


def probabilities(query: Query, members: list[Member], model: SimilarityModel | None, gate: Gate) -> np.ndarray:
    """The model's P(similar) of each member against the query, by the model's own kind of features (NaN
    where there is no model)."""
    if model is None:
        return np.full(len(members), np.nan)
    if gate.kind == PAPER:
        x, X = query.descriptor, np.stack([m.descriptor for m in members])
    else:
        x, X = model.features(query.capture), np.stack([model.features(m.motion) for m in members])
    return np.asarray(model.predict_similar(x, X)[1], dtype=np.float64)


def family_report(members: list[Member], f_query: np.ndarray, database: GaitDatabase, probability: np.ndarray,
                  gate: Gate, epsilon: float, db_spread: float, step: float) -> dict:
    """Each member's weights, distance to the query (fit features, standardized) and the model's
    probability; the family's pairwise spread against the database's, in those features and by the
    independent kinematic yardstick."""
    tables = FitTables.of(database)
    condensed = spread_of(members, database)
    to_query = np.linalg.norm((np.stack([m.features for m in members]) - f_query) / tables.feature_scale, axis=1)
    d_db = np.linalg.norm((tables.features - f_query) / tables.feature_scale, axis=1)
    spread = float(np.median(condensed)) if condensed.size else 0.0
    return {
        "epsilon": epsilon,
        "spread": {"family_median_pairwise": spread, "family_min_pairwise": float(condensed.min()) if condensed.size else None,
                   "database_median_pairwise": db_spread, "share_of_database": spread / db_spread,
                   "units": "gait features (synthesis.fit) standardized by the database's spread"},
        "kinematic_spread": kinematic_spread([m.motion for m in members], database),
        "step_in_figure_spreads": step,
        "members": [{"blended_walks": [database.info[i]["id"] for i in m.indices], "weights": m.weights.round(6).tolist(),
                     "distance_to_query": float(d), "probability_similar": None if np.isnan(p) else float(p)}
                    for m, d, p in zip(members, to_query, probability, strict=True)],
        "query_to_nearest_database_walk": float(d_db.min()),
        "query_to_median_database_walk": float(np.median(d_db)),
        "distance_units": "gait features (synthesis.fit) standardized by the database's spread",
        "all_nearer_query_than_median_walk": bool(np.all(to_query < np.median(d_db))),
        "model": gate.as_dict(),
        "pairwise_distances": squareform(condensed).round(6).tolist() if condensed.size else [[0.0]],
        "min_pairwise_distance": float(condensed.min()) if condensed.size else None,
        "all_distinct": bool(condensed.size == 0 or condensed.min() > 1e-6),
    }
