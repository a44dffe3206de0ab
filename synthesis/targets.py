"""What a query shows of its walker's gait, estimated robustly, for the weight fit and the cycle edit.

Every cycle of both feet counts (a short sensor clip has twice as many): a right-foot cycle's phases are
moved to the left foot's clock by the phase at which the left toe-off falls in it (0.5 where the cycle holds
no left toe-off), and its per-quarter figures are rolled by half a cycle. Each figure is then the median
over cycles (phases: the circular mean plus the median of the deviations from it), which a glitched cycle
does not move. A figure counts as *reliable* only when the cycles agree about it: amplitudes and offsets
whose spread (median absolute deviation) is small beside the database's spread, phases whose cycles
agree (mean resultant length ≥ ``MIN_PHASE_AGREEMENT``), and at least ``MIN_CYCLES`` cycles. Nor is a
figure measured from joints a sensor mostly guessed (tracking state inferred, as a side-viewed Kinect
reports the far hip and elbow) where a guess ``GUESSED_JOINT_ERROR_M`` off moves it by more than the
database's spread: cycles that agree on a guess still carry the guess's error. The edit matches only
reliable figures, the weight fit fits only them; the report lists which and why.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache, lru_cache

import numpy as np

from analysis.descriptor import (
    DESCRIPTOR_NAMES,
    PHASE_COLUMNS,
    CycleLike,
    describe_cycles,
    left_clock_phase,
    to_left_clock,
    wrap_angle,
)
from analysis.robust import leg_length
from motion import Motion, Skeleton
from motion.motion import TRACKED
from motion.signal import nanmedian

from .figures import FIGURE_NAMES, FIGURE_PHASES, motion_figures

MIN_CYCLES = 2
NOISE_FLOOR = 1.0
MIN_PHASE_AGREEMENT = 0.6
MAX_SPREAD_SHARE = 1.0
"""A figure whose within-query spread exceeds this share of the database's spread is not matched."""
MIN_TRACKED_SHARE = 0.5
GUESSED_JOINT_ERROR_M = 0.05
"""A figure whose joints the sensor tracked (rather than inferred or gap-filled) in less than
``MIN_TRACKED_SHARE`` of the cycles' frames is not matched where a joint guessed this far off (a Kinect's
inferred joints are centimetres off) would move it by more than the database's spread of it: the far
thigh of a side view (amplitude, offset, phase), not the forearms, whose spread is several times larger."""

ALL_NAMES = (*DESCRIPTOR_NAMES, *FIGURE_NAMES)
ALL_PHASES = np.concatenate([PHASE_COLUMNS, len(DESCRIPTOR_NAMES) + FIGURE_PHASES])
QUARTER_COLUMNS = np.arange(DESCRIPTOR_NAMES.index("hand_distance_max_q1"), len(DESCRIPTOR_NAMES))
"""Hand distances, root-speed means and standard deviations per quarter."""


@dataclass(frozen=True)
class GaitTargets:
    """Robust estimates from a query: ``descriptor`` (24, the paper's numbers, median over both feet's
    cycles on the left foot's clock), ``figures`` (8, ``synthesis.figures``), the per-figure ``spread``
    of both (32, MAD; 1 − resultant length for phases), the cycle duration (s) and stride (m, root travel per cycle), the leg length (m, hip → knee
    → ankle), the cycles used per foot, and which figures may be matched (``unreliable``: figure → why)."""

    descriptor: np.ndarray
    figures: np.ndarray
    spread: np.ndarray
    duration_s: float
    stride_m: float
    leg_m: float
    n_cycles: dict[str, int]
    unreliable: dict[str, str] = field(default_factory=dict)
    confidence: np.ndarray | None = None

    @property
    def stride_per_leg(self) -> float:
        return self.stride_m / self.leg_m

    def fit(self, angle: str) -> np.ndarray:
        """(A, φ, c) of one of the descriptor's four angles."""
        start = DESCRIPTOR_NAMES.index(f"{angle}_amplitude")
        return self.descriptor[start:start + 3].copy()

    def value(self, name: str) -> float:
        """One figure by name (of the descriptor or of ``synthesis.figures``)."""
        return float(np.concatenate([self.descriptor, self.figures])[ALL_NAMES.index(name)])

    def toward(self, name: str, current: float) -> float:
        """``current`` moved toward the query's figure by the confidence in it (phases on the circle)."""
        k = ALL_NAMES.index(name)
        weight = 1.0 if self.confidence is None else float(self.confidence[k])
        if k in ALL_PHASES:
            return float(wrap_angle(current + weight * wrap_angle(self.value(name) - current)))
        return current + weight * (self.value(name) - current)

    def reliable(self, name: str) -> bool:
        return name not in self.unreliable


def per_cycle_figures(motion: Motion, cycles: Sequence[CycleLike], leg_m: float) -> np.ndarray:
    """Paper descriptors and the extra figures (n, 24 + 8) of every cycle of both feet, all on the left
    foot's clock: the left-foot cycles first, then the right-foot ones, all described in one pass."""
    ordered = [c for side in ("left", "right") for c in cycles if c.foot == side]
    if not ordered:
        return np.empty((0, len(ALL_NAMES)))
    x = np.column_stack([describe_cycles(motion, cycles=ordered), motion_figures(motion, ordered, leg_m)])
    right = np.array([c.foot == "right" for c in ordered])
    if right.any():
        x[right] = to_left_clock(x[right], np.array([left_clock_phase(c) for c in ordered if c.foot == "right"]),
                                 ALL_PHASES, QUARTER_COLUMNS)
    return x


def figure_joints(name: str) -> tuple[str, ...]:
    """The canonical joints whose positions a figure (of ``ALL_NAMES``) is measured from."""
    for side in ("left", "right"):
        if name.startswith(f"{side}_hip_"):
            return f"{side}_hip", f"{side}_knee"
        if name.startswith(f"{side}_knee_"):
            return f"{side}_hip", f"{side}_knee", f"{side}_ankle"
        if name.startswith(f"{side}_forearm_"):
            return f"{side}_elbow", f"{side}_wrist", f"{side}_hand"
    if name.startswith("hand_distance"):
        return "left_wrist", "left_hand", "right_wrist", "right_hand"
    if name == "step_width_per_leg":
        return "left_ankle", "right_ankle"
    if name == "trunk_lean":
        return "pelvis", "neck"
    return ("pelvis",)


@lru_cache(maxsize=64)
def figure_joint_mask(skeleton: Skeleton) -> np.ndarray:
    """(32, J) which of the skeleton's joints each figure is measured from (``figure_joints``; a joint the
    skeleton lacks is left out), as integers for a matrix product; read-only, kept per skeleton."""
    mask = np.zeros((len(ALL_NAMES), skeleton.n_joints), dtype=np.int64)
    for k, name in enumerate(ALL_NAMES):
        mask[k, [skeleton.canonical[j] for j in figure_joints(name) if j in skeleton.canonical]] = 1
    mask.flags.writeable = False
    return mask


def tracked_shares(segments: Sequence[tuple[Motion, Sequence[CycleLike]]]) -> np.ndarray:
    """Per figure (32) the share of the cycles' frames in which the sensor tracked every joint the figure is
    measured from (1 for a capture without tracking states, e.g. mocap)."""
    tracked, frames = np.zeros(len(ALL_NAMES)), 0
    for motion, found in segments:
        span = np.unique(np.concatenate([np.arange(int(c.start_frame), int(np.ceil(c.end_frame)) + 1)
                                         for c in found]).clip(0, motion.n_frames - 1)) if found else np.arange(0)
        frames += len(span)
        if motion.tracking is None:
            tracked += len(span)
            continue
        lost = (motion.tracking[span] != TRACKED).astype(np.int64)            # (frames, J)
        tracked += (lost @ figure_joint_mask(motion.skeleton).T == 0).sum(axis=0)  # no needed joint lost
    return tracked / max(frames, 1)


def guess_errors(motion: Motion, figures: np.ndarray, leg_m: float) -> np.ndarray:
    """Per figure (32) how far a joint guessed ``GUESSED_JOINT_ERROR_M`` off can move it: the angle that
    turns its segment (thigh for hips and knees, forearm, pelvis → neck; over the amplitude for a phase),
    over the leg for the step width; 0 for the figures no such turn moves (hand distances, root speeds)."""
    sk, pos = motion.skeleton, motion.world_positions()
    wrist = "wrist" if sk.has("left_wrist", "right_wrist") else "hand"

    @cache  # each segment's length once, though several figures ask for it
    def length(a: str, b: str) -> float:
        if a not in sk.canonical or b not in sk.canonical:
            return float("nan")
        return float(nanmedian(np.linalg.norm(pos[:, sk.canonical[a]] - pos[:, sk.canonical[b]], axis=1)))

    out = np.zeros(len(ALL_NAMES))
    for k, name in enumerate(ALL_NAMES):
        side = name.split("_")[0]
        if "_hip_" in name or "_knee_" in name:
            segment = length(f"{side}_hip", f"{side}_knee")
        elif "_forearm_" in name:
            segment = length(f"{side}_elbow", f"{side}_{wrist}")
        elif name == "step_width_per_leg":
            segment = leg_m
        elif name == "trunk_lean":
            segment = length("pelvis", "neck")
        else:
            continue
        angle = GUESSED_JOINT_ERROR_M / segment if np.isfinite(segment) and segment > 0 else 0.0
        out[k] = angle / max(abs(figures[k - 1]), 1e-3) if k in ALL_PHASES else angle
    return out


def robust_median(per_cycle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(median, spread) over cycles of per-cycle figures (n, 32): MAD for linear figures; for phases the
    circular mean plus the median deviation from it, and 1 − the mean resultant length as the spread."""
    median = nanmedian(per_cycle)
    spread = nanmedian(np.abs(per_cycle - median))
    phases = per_cycle[:, ALL_PHASES]
    resultant = np.exp(1j * phases).mean(axis=0)
    centre = np.angle(resultant)
    median[ALL_PHASES] = wrap_angle(centre + np.median(wrap_angle(phases - centre), axis=0))
    spread[ALL_PHASES] = 1.0 - np.abs(resultant)
    return median, spread


def estimate_targets(segments: Sequence[tuple[Motion, Sequence[CycleLike]]],
                     database_scale: np.ndarray) -> GaitTargets:
    """Robust gait figures of a capture from the cycles of both feet of each of its (filtered) segments
    (motion, cycles); ``database_scale`` (32,) is the database's per-figure spread (descriptor, then
    extra figures), against which a figure's within-query spread is judged."""
    per_cycle, strides, durations, legs, weights = [], [], [], [], []
    for motion, found in segments:
        legs.append(leg_length(motion))
        per_cycle.append(per_cycle_figures(motion, found, legs[-1]))
        pos = motion.world_positions()
        sk = motion.skeleton
        pelvis = pos[:, sk.index("pelvis")] if sk.has("pelvis") else pos[:, sk.require("left_hip", "right_hip")].mean(1)
        frames = np.arange(len(pelvis))
        for c in found:
            travel = [np.interp(c.end_frame, frames, pelvis[:, k]) - np.interp(c.start_frame, frames, pelvis[:, k])
                      for k in (0, 2)]
            strides.append(float(np.hypot(*travel)))
            durations.append((c.end_frame - c.start_frame) / motion.fps)
        weights.append(len(found))
    cycles = [c for _, found in segments for c in found]
    figures, spread = robust_median(np.vstack(per_cycle))
    n_cycles = {side: sum(c.foot == side for c in cycles) for side in ("left", "right")}
    unreliable: dict[str, str] = {}
    shares = tracked_shares(segments)
    guessed = (guess_errors(segments[int(np.argmax(weights))][0], figures, float(np.average(legs, weights=weights)))
               if (shares < MIN_TRACKED_SHARE).any() else np.zeros(len(ALL_NAMES)))
    if len(cycles) < MIN_CYCLES:
        unreliable.update({name: f"only {len(cycles)} cycle" for name in (*ALL_NAMES, "duration", "stride")})
    else:
        for k, name in enumerate(ALL_NAMES):
            if not np.isfinite(figures[k]):
                unreliable[name] = "not measurable on this skeleton"
            elif shares[k] < MIN_TRACKED_SHARE and guessed[k] > database_scale[k]:
                unreliable[name] = (f"the sensor tracked its joints in only {shares[k]:.0%} of the frames and a "
                                    f"guessed joint can move it {guessed[k]:.3f} > database spread "
                                    f"{database_scale[k]:.3f}")
            elif k in ALL_PHASES:
                if 1.0 - spread[k] < MIN_PHASE_AGREEMENT:
                    unreliable[name] = f"cycles disagree (resultant length {1 - spread[k]:.2f})"
            elif spread[k] > MAX_SPREAD_SHARE * database_scale[k]:
                unreliable[name] = (f"cycles disagree (spread {spread[k]:.3f} > database spread "
                                    f"{database_scale[k]:.3f})")
    n = len(DESCRIPTOR_NAMES)
    return GaitTargets(figures[:n], figures[n:], spread, float(np.median(durations)), float(np.median(strides)),
                       float(np.average(legs, weights=weights)), n_cycles, unreliable,
                       confidence(spread, database_scale, len(cycles)))


def confidence(spread: np.ndarray, database_scale: np.ndarray, n_cycles: int) -> np.ndarray:
    """How far (0..1) to trust each figure over the blend's: 1 / (1 + (se / σ)²), with σ the database's
    spread and se the standard error of the query's median, from its cycles' spread (MAD × 1.48; for
    phases the circular standard deviation) but never below ``NOISE_FLOOR`` × σ per cycle, since two or
    three cycles cannot show their own noise. Many agreeing cycles: near 1; a two-cycle clip: about 2/3."""
    per_cycle = 1.4826 * spread
    resultant = np.clip(1.0 - spread[ALL_PHASES], 1e-6, 1.0)
    per_cycle[ALL_PHASES] = np.sqrt(-2.0 * np.log(resultant))
    se = np.maximum(per_cycle, NOISE_FLOOR * database_scale) / np.sqrt(max(n_cycles, 1))
    return 1.0 / (1.0 + (se / database_scale) ** 2)
