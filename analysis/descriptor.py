"""The paper's 24-number gait descriptor (Narang et al. 2017, eq. 1–3).

Per gait cycle — from a toe-off of the reference foot (the left foot unless asked otherwise) to its next
toe-off — the descriptor holds:

* sinusoid fits ``y(t) = A sin(2π t / T + φ) + c`` of four segment angles, with the period T fixed to the
  cycle's duration and t = 0 at the cycle's starting toe-off: the left and right hip angle (thigh,
  hip → knee) and the left and right forearm angle (elbow → wrist; elbow → hand on skeletons without
  wrist joints, such as CMU BVH and the walker, whose "Hand" sits at the wrist); 4 × (A, φ, c) = 12 numbers. A and c
  are radians, φ is radians in (−π, π]; the fit is canonical (A ≥ 0), so equal gaits give equal numbers.
* per quarter of the cycle (time quarters [0, T/4), …), the maximum distance between the hands in metres
  (the wrists where a sensor has no hand joints): 4 numbers;
* per quarter, the mean and the standard deviation of the horizontal speed of the root (pelvis, or the
  midpoint of the hips where there is no pelvis joint) in m/s: 4 + 4 numbers.

Segment angle against the forward direction: with ``f`` the unit horizontal forward direction of the
cycle (the pelvis's horizontal displacement over the cycle; the facing direction from the hip line when
walking in place) and ``u`` = +Y, a segment vector ``v`` is projected on the sagittal plane spanned by
(f, u) and its angle is ``atan2(−v·u, v·f)``: π/2 when the segment hangs straight down, smaller when its
distal end swings forward, larger when it swings back. Only world joint positions are used, so rotational
motions and position-only sensor data give the same numbers for the same movement.

A walk's descriptor is the mean over its cycles (circular mean for the phases). A walk that shows no complete
left-foot cycle (a clip of about one stride) can still be described from its right-foot cycles, which hold a
full stride each: :func:`describe_on_left_clock` keeps the left and right roles, moves every phase to the left
foot's clock (t = 0 at the left toe-off inside the cycle) and rolls the quarters by half a cycle, so the
numbers are those of a left-foot cycle over the same stride (exact for the fits of a periodic stride; the
quarters are whole quarters, which assumes the left toe-off near mid-cycle, as in a symmetric walk). The fits sample each
cycle at ``SAMPLES_PER_CYCLE`` uniform phases (linear interpolation between frames, so sub-frame cycle
boundaries count) and solve one linear least-squares problem on [sin, cos, 1] for all cycles at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Protocol

import numpy as np

from motion.cycles import TOE_OFF
from motion.errors import NotEnoughDataError
from motion.motion import Motion

DESCRIPTOR_VERSION = 1
"""Bumped whenever a change alters the numbers; model cards record it."""

SAMPLES_PER_CYCLE = 200
ANGLES: tuple[str, ...] = ("left_hip", "right_hip", "left_forearm", "right_forearm")
FIT_PARTS: tuple[str, ...] = ("amplitude", "phase", "offset")
QUARTERS = 4

DESCRIPTOR_NAMES: tuple[str, ...] = (
    *(f"{angle}_{part}" for angle in ANGLES for part in FIT_PARTS),
    *(f"hand_distance_max_q{q + 1}" for q in range(QUARTERS)),
    *(f"root_speed_mean_q{q + 1}" for q in range(QUARTERS)),
    *(f"root_speed_std_q{q + 1}" for q in range(QUARTERS)),
)
"""The 24 names in descriptor order: 4 angles × (A [rad], φ [rad], c [rad]), then the hand distances
[m], root-speed means [m/s] and standard deviations [m/s] per quarter."""

PHASE_COLUMNS: np.ndarray = np.array([i for i, n in enumerate(DESCRIPTOR_NAMES) if n.endswith("_phase")])
"""Columns holding angles on the circle: compare and average them circularly."""

_SEGMENTS: dict[str, tuple[str, str]] = {
    "left_hip": ("left_hip", "left_knee"),
    "right_hip": ("right_hip", "right_knee"),
    "left_forearm": ("left_elbow", "left_wrist"),
    "right_forearm": ("right_elbow", "right_wrist"),
}
_UP = np.array([0.0, 1.0, 0.0])
_MIN_DISPLACEMENT_M = 0.1


class DescriptorError(NotEnoughDataError):
    """No gait cycle could be described (too short, standing, or no detectable toe-off)."""


class CycleLike(Protocol):
    """What the descriptor needs of a gait cycle (``motion.cycles.GaitCycle`` provides it)."""

    foot: str
    start_frame: float
    end_frame: float


@dataclass(frozen=True)
class SimpleCycle:
    """A cycle given by its frame bounds, for callers that know their cycles (e.g. generated gaits)."""

    foot: str
    start_frame: float
    end_frame: float


@dataclass(frozen=True)
class CycleSamples:
    """Series of one walk sampled at uniform phases of each cycle (cycles × SAMPLES_PER_CYCLE).

    ``angles`` maps each of ``ANGLES`` to radians; ``hand_distance`` is metres, ``root_speed`` m/s;
    ``phase`` is t/T in [0, 1); ``durations`` are seconds; ``forward`` (cycles × 3) unit vectors.
    """

    angles: dict[str, np.ndarray]
    hand_distance: np.ndarray
    root_speed: np.ndarray
    phase: np.ndarray
    durations: np.ndarray
    forward: np.ndarray
    cycles: tuple[CycleLike, ...]


def detect_cycles(motion: Motion, foot: str) -> list[CycleLike]:
    """Toe-off to toe-off cycles of ``foot`` found by the motion core's gait event detector."""
    from motion.cycles import cycles

    return list(cycles(motion, foot=foot))


def describe(motion: Motion, *, cycles: Sequence[CycleLike] | None = None, foot: str = "left") -> np.ndarray:
    """The walk's 24 numbers: the mean of its per-cycle descriptors, phases averaged circularly."""
    return mean_descriptor(describe_cycles(motion, cycles=cycles, foot=foot))


def describe_cycles(motion: Motion, *, cycles: Sequence[CycleLike] | None = None,
                    foot: str = "left") -> np.ndarray:
    """Per-cycle descriptors (n_cycles, 24); ``cycles`` defaults to the detected cycles of ``foot``."""
    samples = sample_cycles(motion, cycles=cycles, foot=foot)
    fits = [fit_sinusoids(samples.angles[a], samples.phase) for a in ANGLES]
    quarter = np.minimum((samples.phase * QUARTERS).astype(int), QUARTERS - 1)
    masks = quarter[None, :] == np.arange(QUARTERS)[:, None]                      # (4, S)
    hands = np.where(masks[None], samples.hand_distance[:, None, :], -np.inf).max(axis=2)
    speed = samples.root_speed[:, None, :]
    counts = masks.sum(axis=1)
    speed_mean = np.where(masks[None], speed, 0.0).sum(axis=2) / counts
    speed_std = np.sqrt(np.where(masks[None], (speed - speed_mean[..., None]) ** 2, 0.0).sum(axis=2) / counts)
    return np.column_stack([*fits, hands, speed_mean, speed_std])


def left_clock_phase(cycle: CycleLike) -> float:
    """Phase (0..1) of the first left toe-off within a right-foot cycle (its ``events``, as
    ``motion.cycles.GaitCycle`` holds them); 0.5 when it holds none."""
    span = cycle.end_frame - cycle.start_frame
    for event in getattr(cycle, "events", ()):
        if event.foot == "left" and event.kind == TOE_OFF and cycle.start_frame < event.frame < cycle.end_frame:
            return (event.frame - cycle.start_frame) / span
    return 0.5


def to_left_clock(per_cycle: np.ndarray, shifts: np.ndarray, phase_columns: np.ndarray = PHASE_COLUMNS,
                  quarter_columns: np.ndarray | None = None) -> np.ndarray:
    """Per-cycle figures (n, k) of right-foot cycles moved to the left foot's clock: each phase advanced by
    2π × its cycle's ``shifts`` (the left toe-off's phase in it, :func:`left_clock_phase`) and the per-quarter
    figures (``quarter_columns``, groups of ``QUARTERS``; default the descriptor's 12) rolled by half a cycle."""
    out = np.array(per_cycle, dtype=np.float64, copy=True)
    out[:, phase_columns] = wrap_angle(out[:, phase_columns] + 2 * np.pi * np.asarray(shifts)[:, None])
    quarters = np.arange(3 * len(ANGLES), len(DESCRIPTOR_NAMES)) if quarter_columns is None else quarter_columns
    grouped = out[:, quarters].reshape(len(out), -1, QUARTERS)
    out[:, quarters] = np.roll(grouped, QUARTERS // 2, axis=2).reshape(len(out), -1)
    return out


def describe_on_left_clock(motion: Motion, cycles: Sequence[CycleLike]) -> np.ndarray:
    """Per-cycle descriptors (n, 24) of right-foot ``cycles`` (with their events) on the left foot's clock
    (see the module notes): for walks without a complete left-foot cycle."""
    cycles = [c for c in cycles if c.foot == "right"]
    per_cycle = describe_cycles(motion, cycles=cycles, foot="right")
    return to_left_clock(per_cycle, np.array([left_clock_phase(c) for c in cycles]))


def mean_descriptor(per_cycle: np.ndarray) -> np.ndarray:
    """Mean over cycles (axis 0), with the circular mean for the phase columns, wrapped to (−π, π]."""
    per_cycle = np.atleast_2d(per_cycle)
    out = per_cycle.mean(axis=0)
    out[PHASE_COLUMNS] = wrap_angle(circular_mean(per_cycle[:, PHASE_COLUMNS], axis=0))
    return out


def mean_fit(fits: np.ndarray) -> np.ndarray:
    """Mean (A, φ, c) of per-cycle fits (n, 3): arithmetic for A and c, circular for φ."""
    fits = np.atleast_2d(fits)
    return np.array([fits[:, 0].mean(), wrap_angle(circular_mean(fits[:, 1])), fits[:, 2].mean()])


def circular_mean(angles: np.ndarray, axis: int | None = None) -> np.ndarray:
    """Circular mean of angles (radians) along ``axis`` (None: all), in [−π, π): the numbers
    ``scipy.stats.circmean(angles, high=π, low=−π, axis=axis)`` gives, by the same operations (the axis
    moved last and contiguous, so the sums add in the same order), without the NaN-policy wrapper that
    costs about a millisecond a call (a query's descriptor takes one)."""
    angles = np.asarray(angles, dtype=np.float64)
    if angles.size == 0:
        return np.mean(angles, axis=axis)
    angles = np.ascontiguousarray(angles.ravel() if axis is None else np.moveaxis(angles, axis, -1))
    mean = np.arctan2(np.sin(angles).sum(axis=-1), np.cos(angles).sum(axis=-1))
    return (mean + np.pi) % (2 * np.pi) - np.pi


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (−π, π]."""
    wrapped = np.mod(np.asarray(angle, dtype=np.float64) + np.pi, 2 * np.pi) - np.pi
    return np.where(wrapped <= -np.pi, np.pi, wrapped)


@lru_cache(maxsize=64)
def _sinusoid_solver(phase: bytes) -> np.ndarray:
    """The least-squares solver (3, samples) of [sin, cos, 1] at the phases (float64 bytes): its
    pseudo-inverse, made once per phase grid (a synthesis asks for the same grid some thirty times)."""
    omega = 2 * np.pi * np.frombuffer(phase)
    return np.linalg.pinv(np.column_stack([np.sin(omega), np.cos(omega), np.ones_like(omega)]))


def fit_sinusoids(series: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Canonical (A ≥ 0, φ in (−π, π], c) fits of ``y = A sin(2π phase + φ) + c`` for each row of
    ``series`` (cycles × samples): the linear least-squares solution on [sin, cos, 1] (a row with a NaN
    fits NaN)."""
    solver = _sinusoid_solver(np.ascontiguousarray(phase, dtype=np.float64).tobytes())
    a, b, c = solver @ np.atleast_2d(series).T   # (3, cycles)
    return np.column_stack([np.hypot(a, b), wrap_angle(np.arctan2(b, a)), c])


def sinusoid(params: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Evaluate fitted (A, φ, c) rows at the phases t/T: (rows, len(phase))."""
    params = np.atleast_2d(params)
    amp, ph, off = params[:, 0:1], params[:, 1:2], params[:, 2:3]
    return amp * np.sin(2 * np.pi * np.asarray(phase)[None, :] + ph) + off


def sample_cycles(motion: Motion, *, cycles: Sequence[CycleLike] | None = None,
                  foot: str = "left") -> CycleSamples:
    """Angle, hand-distance and root-speed series of every cycle at uniform phases (see CycleSamples)."""
    sk = motion.skeleton
    label = motion.source or "motion"
    wrist = "wrist" if sk.has("left_wrist", "right_wrist") else "hand"  # CMU/walker "Hand" sits at the wrist
    segments = {name: (proximal, distal.replace("wrist", wrist)) for name, (proximal, distal) in _SEGMENTS.items()}
    sk.require(*dict.fromkeys(j for pair in segments.values() for j in pair), context=f"gait descriptor of {label}")
    cycles = tuple(detect_cycles(motion, foot) if cycles is None else cycles)
    n = motion.n_frames
    cycles = tuple(c for c in cycles if 0 <= c.start_frame < c.end_frame <= n - 1)
    if not cycles:
        raise DescriptorError(f"{label}: no complete {foot}-foot gait cycle (toe-off to toe-off) found")
    pos = motion.world_positions()
    root = pos[:, sk.index("pelvis")] if sk.has("pelvis") else (pos[:, sk.index("left_hip")] + pos[:, sk.index("right_hip")]) / 2
    hand = "hand" if sk.has("left_hand", "right_hand") else "wrist"
    hands = np.linalg.norm(pos[:, sk.index(f"left_{hand}")] - pos[:, sk.index(f"right_{hand}")], axis=1)
    speed = np.linalg.norm(np.gradient(root[:, [0, 2]], axis=0), axis=1) * motion.fps

    phase = np.arange(SAMPLES_PER_CYCLE) / SAMPLES_PER_CYCLE
    starts = np.array([c.start_frame for c in cycles], dtype=np.float64)
    ends = np.array([c.end_frame for c in cycles], dtype=np.float64)
    at = starts[:, None] + phase[None, :] * (ends - starts)[:, None]            # (cycles, S) frame times
    hip_line = _lerp(pos[:, sk.index("left_hip")] - pos[:, sk.index("right_hip")], starts)
    forward = _cycle_forward(_lerp(root, ends) - _lerp(root, starts), hip_line)
    # every per-frame series sampled at once: the segment vectors, the hand distance and the root speed
    vectors = [pos[:, sk.index(distal)] - pos[:, sk.index(proximal)] for proximal, distal in segments.values()]
    sampled = _lerp(np.column_stack([*vectors, hands, speed]), at)                # (cycles, S, 3 × segments + 2)
    v = sampled[..., :-2].reshape(*at.shape, len(segments), 3)                 # (cycles, S, segments, 3)
    unwrapped = np.unwrap(np.arctan2(-(v @ _UP), np.einsum("cspk,ck->csp", v, forward)), axis=1)
    angles = {name: np.ascontiguousarray(unwrapped[..., i]) for i, name in enumerate(segments)}
    return CycleSamples(angles=angles, hand_distance=sampled[..., -2], root_speed=sampled[..., -1], phase=phase,
                        durations=(ends - starts) / motion.fps, forward=forward, cycles=cycles)


def _lerp(series: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``series`` (frames first, any trailing shape) at fractional frames ``at``."""
    below = np.clip(np.floor(at).astype(int), 0, len(series) - 2)
    w = (at - below).reshape(at.shape + (1,) * (series.ndim - 1))
    return series[below] * (1 - w) + series[below + 1] * w


def _cycle_forward(displacement: np.ndarray, hip_line: np.ndarray) -> np.ndarray:
    """Unit horizontal forward direction per cycle from the root's displacement over the cycle; the
    facing direction ((left hip − right hip) × up) where the root moved less than ``_MIN_DISPLACEMENT_M``."""
    move = displacement * np.array([1.0, 0.0, 1.0])
    facing = np.cross(hip_line, _UP) * np.array([1.0, 0.0, 1.0])
    use_move = np.linalg.norm(move, axis=1) >= _MIN_DISPLACEMENT_M
    forward = np.where(use_move[:, None], move, facing)
    return forward / np.linalg.norm(forward, axis=1, keepdims=True)
