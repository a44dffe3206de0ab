"""Query → chosen walks → blended (and edited) cycle → personalized gait (paper sections 5.3, 6.3), with a report.

Stages, each timed in the report: read the capture (every segment), low-pass filter it, cut it into gait
cycles of both feet, describe it, choose and weight database walks, blend their phase-aligned cycles, edit
the blend (gaitweb method), close the loop, fit the skeleton to the person's proportions, plant the feet,
write N cycles. Two methods choose the blend:

* ``method="paper"``: classify the query against every database walk in one vectorized call and weight the
  ``max_blend`` nearest "similar" walks by inverse standardized descriptor distance (the ``k_fallback``
  nearest when none is similar, and the report says so);
* ``method="gaitweb"`` (default): weights fitted to the query's robust gait figures (``targets``, ``fit``)
  over blendable walks, then the blended cycle edited to those figures (``edit``).

A similarity model filters only when its card says it may (``Gate``); one trained on another descriptor
kind sees that kind (``kinds``). ``dissimilar=True`` gives the most dissimilar walk instead, through the
same fitting, planting and looping.
"""

from __future__ import annotations

import os
import time
import weakref
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from analysis.classifier import DISSIMILAR, SIMILAR
from analysis.descriptor import (
    ANGLES,
    DESCRIPTOR_NAMES,
    SimpleCycle,
    describe,
    describe_cycles,
    describe_on_left_clock,
    mean_descriptor,
    wrap_angle,
)
from motion import Motion, Skeleton
from motion.cycles import GaitCycle, cycles
from motion.errors import GaitwebError, NotEnoughDataError
from motion.filters import lowpass
from motion.io import load_segments, save_bvh
from motion.quaternions import normalize_quaternions, quat_apply, quat_multiply

from .blend import blend_arrays, inverse_distance_weights
from .cycle import PhaseCycle
from .database import GaitDatabase, descriptor_distances, descriptor_scale, nearest, pairwise_distances
from .edit import Envelope, edit_cycle
from .feet import HEIGHT_TOL, foot_skate, on_floor, plant_feet, stance_velocity_correction
from .fidelity import query_fidelity
from .figures import database_figures, motion_figures
from .fit import (
    FEATURE_NAMES,
    N_CANDIDATES,
    WeightFit,
    feature_mask,
    feature_scale,
    fit_features,
    fit_weights,
)
from .kinds import PAPER, content_key, derived_cache, descriptor_kind, predict
from .proportions import adopt_skeleton, fit_to_capture
from .targets import ALL_NAMES, GaitTargets, estimate_targets

OUTPUT_FPS = 60.0
MAX_BLEND = 5
K_FALLBACK = 5
QUERY_CUTOFF_HZ = 6.0
METHODS = ("gaitweb", "paper")
MAX_PLANTING_CHANGE = 0.35  # rad: leg IK that swings a thigh further than this is pinning a swinging foot
MIN_CANDIDATES = 2

_FIT_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class SimilarityModel(Protocol):
    """What synthesis needs of a trained pair classifier (``analysis.models.TrainedModel``)."""

    def predict_similar(self, x_query: np.ndarray, X_database: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(labels (N,) with −1 similar / +1 dissimilar, probabilities (N,) of "similar")."""


class DescriptorDistanceModel:
    """A stand-in for a trained classifier where none is given: a walk is "similar" when its standardized
    descriptor distance is within the ``quantile`` of the database's pairwise distances; the probability
    is the share of database pairs that are farther apart."""

    def __init__(self, database: GaitDatabase, quantile: float = 0.25):
        X = database.descriptors
        pairwise = pairwise_distances(X, database.scale) if len(X) > 1 else np.ones(1)
        self.scale = database.scale
        self.reference = np.sort(pairwise)
        self.threshold = float(np.quantile(pairwise, quantile))

    def predict_similar(self, x_query: np.ndarray, X_database: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = descriptor_distances(x_query, X_database, self.scale)
        probability = 1.0 - np.searchsorted(self.reference, d) / len(self.reference)
        return np.where(d <= self.threshold, SIMILAR, -SIMILAR), probability


@dataclass
class Timer:
    """Wall-clock and CPU seconds (this process) per named stage; on a busy shared machine the CPU time
    is the better estimate of the latency on an idle one."""

    stages: dict[str, float] = field(default_factory=dict)
    cpu_stages: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str):
        start, start_cpu = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            self.stages[name] = self.stages.get(name, 0.0) + time.perf_counter() - start
            self.cpu_stages[name] = self.cpu_stages.get(name, 0.0) + time.process_time() - start_cpu

    @property
    def total(self) -> float:
        return sum(self.stages.values())


@dataclass(frozen=True)
class Query:
    """A described capture: the (filtered) segment with the most cycles and its raw form, the paper's
    descriptor over the left-foot cycles of every segment (``reference`` "left"; "right" where the capture
    holds no complete left-foot cycle and its right-foot cycles were described on the left foot's clock,
    ``analysis.descriptor.describe_on_left_clock``), their number, and every usable segment as (filtered
    motion, cycles of both feet) for the robust estimates of the gaitweb method."""

    capture: Motion
    filtered: Motion
    descriptor: np.ndarray
    n_cycles: int
    segments: tuple[tuple[Motion, tuple[GaitCycle, ...]], ...] = ()
    reference: str = "left"


def _recording(query: Motion | str | os.PathLike) -> list[Motion]:
    """The segments of a capture: every one, where the motion core can split a recording."""
    return [query] if isinstance(query, Motion) else list(load_segments(query))


def read_query(query: Motion | str | os.PathLike, timer: Timer | None = None,
               cutoff_hz: float = QUERY_CUTOFF_HZ) -> Query:
    """Load (when given a path) every segment, low-pass filter it, cut it into cycles of both feet and
    describe the left-foot ones (the paper's descriptor); a capture with right-foot cycles only (a clip of
    about one stride) is described from those, on the left foot's clock. Cycles during which a joint of the
    descriptor is unknown (a wrist gap at a clip's end) are left out of it, never averaged in as NaN."""
    timer = timer or Timer()
    with timer.stage("read"):
        raw = _recording(query)
    with timer.stage("filter"):
        filtered = [lowpass(m, cutoff_hz=min(cutoff_hz, 0.45 * m.fps)) for m in raw]
    with timer.stage("cycles"):
        found = [tuple(cycles(f)) for f in filtered]
    reference = "left" if any(c.foot == "left" for cs in found for c in cs) else "right"
    chosen = [[c for c in cs if c.foot == reference] for cs in found]
    if not any(chosen):
        source = raw[0].source or "query"
        raise NotEnoughDataError(f"{source}: no complete gait cycle of either foot in the capture"
                                 + (f" ({len(raw)} segments)" if len(raw) > 1 else ""))
    with timer.stage("descriptor"):
        per_cycle = np.vstack([describe_cycles(f, cycles=[SimpleCycle(c.foot, c.start_frame, c.end_frame) for c in cs])
                               if reference == "left" else describe_on_left_clock(f, cs)
                               for f, cs in zip(filtered, chosen, strict=True) if cs])
        seen = np.isfinite(per_cycle).all(axis=1)     # a wrist gap left unfilled at a clip's end: NaN fits
        if not seen.any():
            missing = [n for n, ok in zip(DESCRIPTOR_NAMES, np.isfinite(per_cycle).any(axis=0), strict=True) if not ok]
            raise NotEnoughDataError(f"{raw[0].source or 'query'}: no {reference}-foot cycle in which every joint "
                                     f"of the descriptor is seen ({', '.join(missing)} unknown)")
        descriptor = mean_descriptor(per_cycle[seen])
    best = int(np.argmax([len(cs) for cs in found]))
    segments = tuple((f, cs) for f, cs in zip(filtered, found, strict=True) if cs)
    return Query(raw[best], filtered[best], descriptor, int(seen.sum()), segments, reference)


@dataclass(frozen=True)
class Gate:
    """Whether the model may filter the database (its card says it beat a distance threshold under
    grouped cross-validation), why, and which features it takes."""

    usable: bool
    reason: str
    kind: str

    @classmethod
    def of(cls, model: SimilarityModel | None) -> Gate:
        if model is None:
            return cls(False, "no similarity model given", PAPER)
        usable, reason = getattr(model, "usable_as_filter", (True, "the model's card records no model selection"))
        return cls(bool(usable), str(reason), descriptor_kind(model))

    def as_dict(self) -> dict:
        return {"used_as_filter": self.usable, "reason": self.reason, "descriptor_kind": self.kind}


@dataclass(frozen=True)
class Selection:
    """The database walks to blend, their weights and how they were chosen."""

    indices: np.ndarray
    weights: np.ndarray
    probabilities: np.ndarray
    distances: np.ndarray
    mode: str            # "similar", "fallback_nearest", "fit" or "most_dissimilar"
    n_similar: int


def classify(query: Query | np.ndarray, database: GaitDatabase, model: SimilarityModel | None,
             gate: Gate) -> tuple[np.ndarray, np.ndarray]:
    """(labels, P(similar)) of the query against every walk, by the model's own kind of features; every
    walk "dissimilar" with probability 0 when there is no model."""
    if model is None:
        return np.full(len(database), DISSIMILAR), np.zeros(len(database))
    if gate.kind == PAPER:
        x = query.descriptor if isinstance(query, Query) else query
        labels, probabilities = model.predict_similar(x, database.descriptors)
        return np.asarray(labels), np.asarray(probabilities, dtype=np.float64)
    if not isinstance(query, Query):
        raise GaitwebError(f"a model of descriptor kind {gate.kind!r} needs the query's motion, not a descriptor")
    return predict(model, np.asarray(model.features(query.capture), dtype=np.float64), database)


def select(query: Query | np.ndarray, database: GaitDatabase, model: SimilarityModel | None, *,
           dissimilar: bool = False, max_blend: int = MAX_BLEND, k_fallback: int = K_FALLBACK,
           x_query: np.ndarray | None = None) -> Selection:
    """The paper's choice (see the module docstring): the ``max_blend`` nearest walks the model calls
    similar, by inverse distance; the ``k_fallback`` nearest when it calls none similar or may not filter
    (``Gate``); the walk it is surest is dissimilar for ``dissimilar``."""
    gate = Gate.of(model)
    labels, probabilities = classify(query, database, model, gate)
    x = query.descriptor if isinstance(query, Query) else np.asarray(query if x_query is None else x_query)
    distances = database.distances(x)
    if not gate.usable:
        labels = np.full(len(database), DISSIMILAR)
    similar = np.flatnonzero(labels == SIMILAR)
    if dissimilar:
        return most_dissimilar(labels, probabilities, distances, gate, len(similar))
    if len(similar):
        chosen, mode = similar[nearest(distances[similar], max_blend)], "similar"
    else:
        chosen, mode = nearest(distances, k_fallback), "fallback_nearest"
    return Selection(chosen, inverse_distance_weights(distances[chosen]), probabilities, distances, mode,
                     len(similar))


def most_dissimilar(labels: np.ndarray, probabilities: np.ndarray, distances: np.ndarray, gate: Gate,
                    n_similar: int) -> Selection:
    """The walk the model is surest is dissimilar (ties: the farthest); the farthest by descriptor when
    the model may not filter."""
    if gate.usable:
        pool = np.flatnonzero(labels != SIMILAR)
        pool = pool if len(pool) else np.arange(len(distances))
        best = pool[np.lexsort((-distances[pool], probabilities[pool]))[0]]
    else:
        best = int(np.argmax(distances))
    return Selection(np.array([best]), np.ones(1), probabilities, distances, "most_dissimilar", n_similar)


def cached_figures(database: GaitDatabase) -> np.ndarray:
    """The extra figures (``synthesis.figures``) of every walk; for a database opened from a folder, kept in
    the user's cache keyed by the walks' content hashes, so a command pays for them once, not per call."""
    if database.folder is None:
        return database_figures(database.rotations, database.roots, database.skeleton)
    path = derived_cache() / f"figures-{content_key(database)}.npy"
    if path.exists():
        return np.load(path)
    figures = database_figures(database.rotations, database.roots, database.skeleton)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npy")
    np.save(tmp, figures)
    tmp.replace(path)
    return figures


@dataclass(frozen=True)
class FitTables:
    """What the gaitweb method needs of a database, computed once per database: the extra figures of
    every walk (N, 8), the spread of the descriptor and the figures (32,), the fit's feature rows and
    their spread, and the envelope the edit may ask for."""

    figures: np.ndarray
    figure_scale: np.ndarray
    features: np.ndarray
    feature_scale: np.ndarray
    envelope: Envelope

    @classmethod
    def of(cls, database: GaitDatabase) -> FitTables:
        if database not in _FIT_TABLES:
            legs = database.skeleton.leg_length()
            figures = cached_figures(database)
            strides = np.asarray(database.roots[:, -1, 2], dtype=np.float64) * legs
            features = fit_features(database.descriptors, figures, database.durations, strides, legs)
            _FIT_TABLES[database] = cls(figures, np.concatenate([database.scale, descriptor_scale(figures)]),
                                        features, feature_scale(features),
                                        Envelope.of(np.column_stack([database.descriptors, figures]),
                                                    database.durations))
        return _FIT_TABLES[database]


def fit_selection(query: Query, targets: GaitTargets, database: GaitDatabase, model: SimilarityModel | None,
                  gate: Gate, n_candidates: int = N_CANDIDATES) -> tuple[Selection, WeightFit, dict]:
    """The gaitweb method's choice: blend weights fitted to the query's features (``synthesis.fit``) over
    the walks the model calls similar (when it may filter and calls at least ``MIN_CANDIDATES`` similar;
    otherwise over every walk), and what the candidates were."""
    labels, probabilities = classify(query, database, model, gate) if gate.usable else (
        np.full(len(database), DISSIMILAR), np.zeros(len(database)))
    similar = np.flatnonzero(labels == SIMILAR)
    if gate.usable and len(similar) >= MIN_CANDIDATES:
        candidates, pool = similar, f"the {len(similar)} walks the model calls similar"
    else:
        candidates = np.arange(len(database))
        pool = ("every walk: " + (gate.reason if not gate.usable else
                                  f"the model calls only {len(similar)} walk(s) similar"))
    tables = FitTables.of(database)
    f_query = fit_features(targets.descriptor, targets.figures, targets.duration_s, targets.stride_m,
                           targets.leg_m)[0]
    mask = feature_mask(targets.unreliable)
    fitted = fit_weights(f_query, tables.features, tables.feature_scale, mask, candidates, database.rotations,
                         n_candidates)
    selection = Selection(fitted.indices, fitted.weights, probabilities, database.distances(query.descriptor),
                          "fit", len(similar))
    info = {"candidates": pool, "tried": len(fitted.candidates), "features_used": int(mask.sum()),
            "features_left_out": [n for n, m in zip(FEATURE_NAMES, mask, strict=True) if not m],
            "residual": fitted.residual, "nearest_candidate_residual": fitted.nearest_residual,
            "left_out_not_blendable": fitted.incompatible}
    return selection, fitted, info


def blended_cycle(database: GaitDatabase, indices: np.ndarray, weights: np.ndarray) -> PhaseCycle:
    """The closed (seamless) blend of database walks on the reference skeleton, root in metres."""
    order = np.argsort(indices)
    rows = np.asarray(indices)[order]
    rot, root, duration = blend_arrays(database.rotations[rows], database.roots[rows], database.durations[rows],
                                       np.asarray(weights)[order])
    return PhaseCycle(database.skeleton, rot, root * database.skeleton.leg_length(), duration).closed()


def fitted_skeleton(database: GaitDatabase, query: Query | None, skeleton: Skeleton | None) -> tuple[Skeleton, dict]:
    """The output skeleton: ``skeleton`` when given, else the reference fitted to the capture's bones."""
    if skeleton is not None:
        fitted, leg_ratio = adopt_skeleton(database.skeleton, skeleton)
        return fitted, {"source": "given skeleton", "leg_ratio": leg_ratio}
    if query is None:
        return database.skeleton, {"source": "reference skeleton", "leg_ratio": 1.0}
    fitted, summary = fit_to_capture(database.skeleton, query.filtered)
    return fitted, {"source": "capture bone lengths", **summary}


def on_skeleton(cycle: PhaseCycle, skeleton: Skeleton) -> PhaseCycle:
    """The cycle on another skeleton of the same topology, its root path scaled by the legs' ratio."""
    ratio = skeleton.leg_length() / cycle.skeleton.leg_length()
    return replace(cycle, skeleton=skeleton, root=cycle.root * ratio)


def _looped_frames(first: int, per_cycle: int, n_cycles: int) -> np.ndarray:
    """Frame indices of ``n_cycles`` copies of the cycle of ``per_cycle`` frames from ``first``, and its first
    frame once more at the end (the clip's closing frame)."""
    one = np.arange(first, first + per_cycle)
    return np.concatenate([np.tile(one, n_cycles), one[:1]])


def _tiled_root(root: np.ndarray, stride: float, n_cycles: int) -> np.ndarray:
    """The root path of :func:`_looped_frames` from one cycle's (Fc, 3), each copy one stride further."""
    pos = root[_looped_frames(0, len(root), n_cycles)]
    pos[:, 2] += (np.arange(len(pos)) // len(root)) * stride
    return pos


def looped_motion(cycle: PhaseCycle, n_cycles: int, fps: float = OUTPUT_FPS) -> Motion:
    """``n_cycles`` of a closed cycle with stance feet planted. The feet are put on the floor; the root's
    horizontal travel is corrected so that the stance feet stop (integrated over the cycle, the lateral drift
    removed so the walk stays straight); then the residual is pinned by leg IK. Both are done on three copies of the cycle, so
    every contact interval is whole, and the middle copy is tiled, which keeps the seam closed."""
    per_cycle = cycle.frames_per_cycle(fps)
    one = cycle.to_motion(1, fps)
    one.world_positions()  # the three copies are tiled from one cycle and take its kinematics, computed once
    three = on_floor(one.reposed(_looped_frames(0, per_cycle, 3), _tiled_root(one.root_positions[:-1], cycle.stride, 3)))
    middle = slice(per_cycle, 2 * per_cycle + 1)
    step = stance_velocity_correction(three)[middle] / fps
    shift = np.concatenate([np.zeros((1, 3)), np.cumsum((step[1:] + step[:-1]) / 2, axis=0)])
    shift[:, 0] -= np.linspace(0.0, 1.0, per_cycle + 1) * shift[-1, 0]
    root = three.root_positions[middle] + shift
    stride = float(root[-1, 2] - root[0, 2])
    root -= np.array([0.0, 0.0, root[0, 2]])
    unplanted = three.reposed(_looped_frames(per_cycle, per_cycle, 3), _tiled_root(root[:-1], stride, 3))
    planting = "planted"
    for height_tol in (HEIGHT_TOL, HEIGHT_TOL / 2):  # the first that keeps the thighs
        planted = plant_feet(unplanted, height_tol)
        if thigh_change(unplanted, planted, middle) <= MAX_PLANTING_CHANGE:
            break
    else:  # leg IK would walk another gait (a low-swinging foot taken for a stance): keep the corrected root only
        planted, planting = unplanted, "not pinned by IK: it would have changed the thighs' swing"
    motion = Motion(cycle.skeleton, fps, rotations=planted.rotations[_looped_frames(per_cycle, per_cycle, n_cycles)],
                    root_positions=_tiled_root(root[:-1], stride, n_cycles), format="synthesis")
    motion.meta.update({"cycle_frames": per_cycle, "cycle_duration_s": per_cycle / fps, "stride_m": stride,
                        "planting": planting})
    return motion


def thigh_change(before: Motion, after: Motion, frames: slice) -> float:
    """Largest change (rad) of either thigh's sagittal angle (hip → knee against +Z) over ``frames``, from
    ``before`` to ``after``, a planting of it (their rotations differ below the hips only): the planted
    thighs are the planted hip rotations under ``before``'s pelvis, so ``after`` needs no forward kinematics."""
    sk = before.skeleton
    hips, knees = np.array(sk.require("left_hip", "right_hip")), np.array(sk.require("left_knee", "right_knee"))
    pos = before.world_positions()[frames]
    g_hip = quat_multiply(before.global_quaternions()[frames][:, sk.parents[hips]],
                          normalize_quaternions(after.rotations[frames][:, hips]))
    offsets = sk.offsets[knees] if after.local_translations is None else after.local_translations[frames][:, knees]
    angles = [np.arctan2(-thigh[..., 1], thigh[..., 2]) for thigh in (pos[:, knees] - pos[:, hips],
                                                                       quat_apply(g_hip, offsets))]
    return float(np.abs(wrap_angle(angles[1] - angles[0])).max())


def gait_from_weights(database: GaitDatabase, indices: np.ndarray, weights: np.ndarray, skeleton: Skeleton,
                      n_cycles: int, fps: float = OUTPUT_FPS, timer: Timer | None = None) -> tuple[Motion, PhaseCycle]:
    """A looping, foot-planted walk on ``skeleton`` blended from database walks, and its blended cycle."""
    timer = timer or Timer()
    with timer.stage("blend"):
        cycle = on_skeleton(blended_cycle(database, indices, weights), skeleton)
    with timer.stage("plant_and_loop"):
        motion = looped_motion(cycle, n_cycles, fps)
    return motion, cycle


def seam_error(motion: Motion) -> dict:
    """How far the last frame is from the first pose carried forward by the walked distance: joint
    positions (m, largest) once the root's horizontal travel is removed."""
    pos = motion.world_positions()
    travel = (motion.root_positions[-1] - motion.root_positions[0]) * np.array([1.0, 0.0, 1.0])
    return {"position_m": float(np.linalg.norm(pos[-1] - travel - pos[0], axis=1).max())}


def jerk(motion: Motion) -> float:
    """Mean magnitude of the third time derivative of the joint positions (m/s³), tracked joints only."""
    pos = motion.world_positions()
    if len(pos) < 4:
        return float("nan")
    third = np.diff(pos, n=3, axis=0) * motion.fps ** 3
    return float(np.nanmean(np.linalg.norm(third, axis=-1)))


def output_figures(motion: Motion) -> np.ndarray:
    """The descriptor and the extra figures (32,) of a looped synthesized motion over its known cycles; of
    one cycle, its own rows as they are (a circular mean of one phase would only round it)."""
    per_cycle = motion.meta["cycle_frames"]
    known = [SimpleCycle("left", s, s + per_cycle) for s in range(0, motion.n_frames - per_cycle, per_cycle)]
    legs = motion.skeleton.leg_length()
    rows = describe_cycles(motion, cycles=known)
    descriptor = rows[0] if len(rows) == 1 else mean_descriptor(rows)
    figures = motion_figures(motion, known, legs)
    return np.concatenate([descriptor, figures[0] if len(figures) == 1 else np.median(figures, axis=0)])


def output_features(motion: Motion) -> np.ndarray:
    """The weight fit's features (``synthesis.fit``) of a looped synthesized motion."""
    x = output_figures(motion)
    n = len(DESCRIPTOR_NAMES)
    return fit_features(x[:n], x[n:], motion.meta["cycle_duration_s"], motion.meta["stride_m"],
                        motion.skeleton.leg_length())[0]


def output_descriptor(motion: Motion) -> np.ndarray:
    """Descriptor of a looped synthesized motion over its known cycles (each starts at a left toe-off)."""
    per_cycle = motion.meta["cycle_frames"]
    starts = range(0, motion.n_frames - per_cycle, per_cycle)
    return describe(motion, cycles=[SimpleCycle("left", s, s + per_cycle) for s in starts])


def synthesize(query: Motion | str | os.PathLike, database: GaitDatabase, model: SimilarityModel | None = None,
               *, method: str = "gaitweb", n_cycles: int = 4, dissimilar: bool = False,
               skeleton: Skeleton | None = None, fps: float = OUTPUT_FPS, max_blend: int = MAX_BLEND,
               k_fallback: int = K_FALLBACK, n_candidates: int = N_CANDIDATES,
               output: str | os.PathLike | None = None, quality: bool = True,
               cutoff_hz: float = QUERY_CUTOFF_HZ) -> tuple[Motion, dict]:
    """The personalized (or most dissimilar) gait for a capture, written to ``output`` as BVH when given,
    and the report (selection, weights, what was matched, timings, quality figures).

    ``method="gaitweb"`` (default) fits the blend weights to the query's features and edits the blended
    cycle to the query's robust figures; ``method="paper"`` is the paper's selection (the ``max_blend``
    nearest walks the model calls similar, inverse-distance weights), kept as the baseline."""
    if method not in METHODS:
        raise GaitwebError(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    if n_cycles < 1:
        raise GaitwebError(f"--cycles must be at least 1, got {n_cycles}")
    timer = Timer()
    q = read_query(query, timer, cutoff_hz)
    gate = Gate.of(model)
    fit_info, edit_info, targets = None, None, None
    with timer.stage("classify"):
        if method == "paper" or dissimilar:
            chosen = select(q, database, model, dissimilar=dissimilar, max_blend=max_blend, k_fallback=k_fallback)
        else:
            targets = estimate_targets(q.segments, FitTables.of(database).figure_scale)
            chosen, _, fit_info = fit_selection(q, targets, database, model, gate, n_candidates)
    with timer.stage("retarget"):
        target, proportions = fitted_skeleton(database, q, skeleton)
    with timer.stage("blend"):
        cycle = on_skeleton(blended_cycle(database, chosen.indices, chosen.weights), target)
    if targets is not None:
        with timer.stage("edit"):
            cycle, edit_info = edit_cycle(cycle, targets, FitTables.of(database).envelope)
    with timer.stage("plant_and_loop"):
        motion = looped_motion(cycle, n_cycles, fps)
    motion.source = f"synthesis({Path(str(q.capture.source or 'query')).name})"
    if output is not None:
        with timer.stage("write"):
            save_bvh(motion, output)
    report = {
        "method": method,
        "query": {"source": q.capture.source, "frames": q.capture.n_frames, "fps": q.capture.fps,
                  "cycles": q.n_cycles, "cycles_foot": q.reference, "segments": len(q.segments),
                  "warnings": list(q.capture.warnings),
                  "descriptor": q.descriptor.tolist()},
        "mode": chosen.mode,
        "fallback_used": chosen.mode == "fallback_nearest",
        "model": gate.as_dict(),
        "database": {"gaits": len(database), "similar": chosen.n_similar,
                     "folder": str(database.folder) if database.folder else None},
        "blend": [{"id": database.info[i]["id"], "weight": float(w), "probability_similar": float(chosen.probabilities[i]),
                   "distance": float(chosen.distances[i])} for i, w in zip(chosen.indices, chosen.weights, strict=True)],
        "similar_set": [{"id": database.info[i]["id"], "probability_similar": float(chosen.probabilities[i])}
                        for i in np.flatnonzero(chosen.probabilities >= 0.5)[:100]],
        "cycle": {"duration_s": cycle.duration_s, "stride_m": float(motion.meta["stride_m"]), "n_cycles": n_cycles,
                  "fps": fps},
        "proportions": proportions,
        "output": str(output) if output is not None else None,
        "timings_s": {**{k: round(v, 6) for k, v in timer.stages.items()}, "total": round(timer.total, 6)},
        "cpu_timings_s": {**{k: round(v, 6) for k, v in timer.cpu_stages.items()},
                          "total": round(sum(timer.cpu_stages.values()), 6)},
    }
    if targets is not None:
        report["fit"] = fit_info
        report["matched"] = matched_report(targets, edit_info, motion, target, measured=quality)
    if quality:
        report["quality"] = quality_report(motion, q, database)
    return motion, report


def matched_report(targets: GaitTargets, edit: dict, motion: Motion, skeleton: Skeleton, *,
                   measured: bool = True) -> dict:
    """What the output was made to match and how near it came: per figure the query's robust value, the
    blend's, the written output's (measured on the planted, looped motion when ``measured``, as the quality
    figures are; else None), whether it was matched (or why not: ``unreliable``, ``clipped``) and the
    confidence (0..1) with which the blend was moved to it. The output's cycles are tiled copies, so one is
    measured: every figure reported here is the same on each (only the root speed, not reported, differs at
    the clip's ends, where its gradient is one-sided)."""
    legs = skeleton.leg_length()
    written = output_figures(motion[:motion.meta["cycle_frames"] + 1]) if measured else None

    def output(name: str) -> float | None:
        return None if written is None else float(written[ALL_NAMES.index(name)])

    out = {"cycles_used": targets.n_cycles, "unreliable": dict(targets.unreliable), "clipped": edit["clipped"]}
    for angle in (*ANGLES, "left_knee", "right_knee"):
        out[angle] = {part: {"query": targets.value(f"{angle}_{part}"), "output": output(f"{angle}_{part}"),
                             "matched": targets.reliable(f"{angle}_{part}"),
                             "confidence": float(targets.confidence[ALL_NAMES.index(f"{angle}_{part}")])}
                      for part in ("amplitude", "phase", "offset")}
        if angle in edit:
            for k, part in enumerate(("amplitude", "phase", "offset")):
                out[angle][part]["blend"] = edit[angle]["before"][k]
    for name in ("step_width_per_leg", "trunk_lean"):
        out[name] = {"query": targets.value(name), "output": output(name),
                     "matched": targets.reliable(name)}
    out["cycle_duration_s"] = {"query": targets.duration_s, "blend": edit["duration_s"]["before"],
                               "output": float(motion.meta["cycle_duration_s"]), "matched": targets.reliable("duration")}
    out["stride_per_leg"] = {"query": targets.stride_per_leg, "output": float(motion.meta["stride_m"]) / legs,
                             "matched": False, "note": "follows from the edited legs once the feet are planted"}
    return out


def quality_report(motion: Motion, query: Query, database: GaitDatabase) -> dict:
    """Fidelity to the query (``synthesis.fidelity``: not nearness to the person, which takes the person's
    other walks), seam error, foot skate, jerk."""
    return {**query_fidelity(motion, query.capture, query.descriptor, output_descriptor(motion), database),
            "seam": seam_error(motion), "foot_skate": foot_skate(motion),
            "jerk_m_s3": {"output": jerk(motion), "query": jerk(query.capture)}}
