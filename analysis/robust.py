"""A robust variant of the gait descriptor for noisy sensor captures, beside the paper's exact form.

Measured on the real walks (``tests/test_real_identity.py``; F = between/within-subject variance ratio
of one-way ANOVA, ~1 = no identity): on the UCalgary Kinect v2 walks the per-quarter root-speed standard
deviations have F = 1.3–3.6 against 7.5–22 for the speed means, and a procedural walk re-captured with
2 cm of Kinect jitter shows them inflated 2–3× (``tests/test_descriptor.py``); raw phases against the
toe-off (found to within a frame, 3 % of a cycle at 30 Hz) reach F = 1.1–3.2 where amplitudes and
offsets reach 14–26, while the right hip's phase relative to the left hip's reaches F = 25.
So the robust features

* low-pass the joint positions first (zero-phase Butterworth, ``cutoff_hz``), then describe each cycle;
* express every phase relative to the left hip's phase, as (A cos Δφ, A sin Δφ) — smooth in the phase
  and free of the toe-off's timing error; the left hip keeps its amplitude only;
* divide the hand distances by the leg length (hip → knee → ankle, from the positions) and turn the
  root speed into the Froude-scaled speed v / √(g·leg) — so body size does not masquerade as gait;
* drop the root-speed standard deviations.

``body_cycles`` adds, per cycle, what the 19 leave out on purpose: the Froude-scaled cycle duration
T·√(g/leg), the stride length and the step width per leg length, and the leg length itself in metres — body
size, which identifies a person on one sensor (F = 57–134 on the Kinect walks, the strongest feature) but is
not gait; the ``robust-body`` descriptor kind says so in its name.

``curve_cycles`` adds, per cycle, the shape of the walk from the kinematic signature's per-frame series
(:mod:`analysis.kinematics`, positions only, so Kinect and mocap agree): the cycling leg's hip and knee
flexion and its side's wrist fore-aft excursion (per leg length) at ``CURVE_SAMPLES`` phases from toe-off
to toe-off, the stride (range of the ankle separation along the walking direction) and step width per leg
length, and the trunk lean. These are gait, not body size: the leg length only divides.
:data:`CURVE_GROUPS` splits them into groups that each weigh as much as the 19 robust features together in a
distance (``analysis.descriptors``: the ``robust-curves`` descriptor).

``RepeatabilityWeighting`` then learns, on a training set of several walks per person, how much each
feature tells people apart (one-way ANOVA F = between / within-subject variance) and weights the
standardized features by √max(F − 1, 0): a feature that varies as much within a person as between
people gets weight 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.feature_selection import f_classif
from sklearn.preprocessing import StandardScaler

from motion.filters import lowpass
from motion.motion import Motion

from . import kinematics
from .descriptor import (
    ANGLES,
    DESCRIPTOR_NAMES,
    QUARTERS,
    CycleLike,
    DescriptorError,
    describe_cycles,
    detect_cycles,
)

ROBUST_VERSION = 1
GRAVITY = 9.81
DEFAULT_CUTOFF_HZ = 6.0

ROBUST_NAMES: tuple[str, ...] = (
    "left_hip_amplitude", "left_hip_offset",
    *(f"{angle}_{part}" for angle in ANGLES[1:] for part in ("rel_cos", "rel_sin", "offset")),
    *(f"hand_distance_max_per_leg_q{q + 1}" for q in range(QUARTERS)),
    *(f"root_froude_mean_q{q + 1}" for q in range(QUARTERS)),
)
"""19 names: left hip (A [rad], c [rad]); right hip and both forearms (A cos Δφ, A sin Δφ, c) [rad] with Δφ
the phase after the left hip's; hand distance / leg length per quarter; v / √(g·leg) per quarter."""
BODY_NAMES: tuple[str, ...] = ("cycle_duration_froude", "stride_length_per_leg", "step_width_per_leg", "leg_length_m")
"""4 names: T·√(g/leg) [1], stride / leg [1], median step width / leg [1], leg length [m]."""
CURVE_SAMPLES = 11
CURVE_SERIES = {"hip_flexion": "hip", "knee_flexion": "knee", "wrist_forward_per_leg": "arm"}
CURVE_NAMES: tuple[str, ...] = (
    *(f"{curve}_p{round(100 * phase):03d}" for curve in CURVE_SERIES for phase in np.linspace(0, 1, CURVE_SAMPLES)),
    "ankle_stride_per_leg", "ankle_step_width_per_leg", "trunk_lean",
)
"""36 names: the cycling leg's hip and knee flexion [rad] and its wrist's fore-aft position from the pelvis [leg
lengths] at phases 0, 0.1, …, 1 of the cycle; stride and step width from the ankles [leg lengths]; trunk lean
[rad]."""
CURVE_GROUPS: tuple[str, ...] = (*(g for g in CURVE_SERIES for _ in range(CURVE_SAMPLES)),
                                 "stride", "step_width", "trunk_lean")
"""The group of each of :data:`CURVE_NAMES` (a curve is one group, each scalar its own)."""
QUARTER_COLUMNS = np.arange(len(ROBUST_NAMES) - 2 * QUARTERS, len(ROBUST_NAMES))


def _col(name: str) -> int:
    return DESCRIPTOR_NAMES.index(name)


def leg_length(motion: Motion) -> float:
    """Median hip → knee → ankle length over frames and both legs, in metres (works on sensor data)."""
    pos = motion.world_positions()
    sk = motion.skeleton
    lengths = []
    for side in ("left", "right"):
        hip, knee, ankle = sk.require(f"{side}_hip", f"{side}_knee", f"{side}_ankle", context="leg length")
        lengths.append(np.linalg.norm(pos[:, knee] - pos[:, hip], axis=1)
                       + np.linalg.norm(pos[:, ankle] - pos[:, knee], axis=1))
    return float(np.nanmedian(np.concatenate(lengths)))


def robust_cycles(motion: Motion, *, cycles: Sequence[CycleLike] | None = None, foot: str = "both",
                  cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> np.ndarray:
    """Per-cycle robust features (n_cycles, 19), cycles found on the unfiltered motion by default.

    With ``foot="both"`` the right foot's cycles count too: relative phases, amplitudes and offsets do not
    depend on the reference toe-off, and a right-foot cycle's quarters are the left-foot quarters shifted
    by half a cycle (two quarters), so they are rolled back into left-foot order — twice the cycles of a
    short sensor clip.
    """
    feet = ("left", "right") if foot == "both" else (foot,)
    smooth = lowpass(motion.as_positions(), cutoff_hz=cutoff_hz) if cutoff_hz else motion
    leg_m = leg_length(smooth)
    rows = []
    for side in feet:
        side_cycles = detect_cycles(motion, side) if cycles is None else [c for c in cycles if c.foot == side]
        if not side_cycles:
            continue
        features = robust_from_paper(describe_cycles(smooth, cycles=side_cycles, foot=side), leg_m)
        if side == "right" and foot == "both":
            features[:, QUARTER_COLUMNS] = np.roll(features[:, QUARTER_COLUMNS].reshape(-1, 2, QUARTERS),
                                                   QUARTERS // 2, axis=2).reshape(-1, 2 * QUARTERS)
        rows.append(features)
    if not rows:
        raise DescriptorError(f"{motion.source or 'motion'}: no complete gait cycle (toe-off to toe-off) found")
    return np.vstack(rows)


def robust_from_paper(paper: np.ndarray, leg_m: float) -> np.ndarray:
    """Robust features from per-cycle paper descriptors (n, 24) and the leg length in metres."""
    paper = np.atleast_2d(paper)
    reference = paper[:, _col("left_hip_phase")]
    columns = [paper[:, _col("left_hip_amplitude")], paper[:, _col("left_hip_offset")]]
    for angle in ANGLES[1:]:
        amp, rel = paper[:, _col(f"{angle}_amplitude")], paper[:, _col(f"{angle}_phase")] - reference
        columns += [amp * np.cos(rel), amp * np.sin(rel), paper[:, _col(f"{angle}_offset")]]
    hands = paper[:, _col("hand_distance_max_q1"):_col("hand_distance_max_q1") + QUARTERS] / leg_m
    speed = paper[:, _col("root_speed_mean_q1"):_col("root_speed_mean_q1") + QUARTERS] / np.sqrt(GRAVITY * leg_m)
    return np.column_stack([*columns, hands, speed])


def robust_features(motion: Motion, *, cycles: Sequence[CycleLike] | None = None, foot: str = "both",
                    cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> np.ndarray:
    """The walk's 19 robust features: the mean over its cycles (all features are linear, no circular mean)."""
    return robust_cycles(motion, cycles=cycles, foot=foot, cutoff_hz=cutoff_hz).mean(axis=0)


class RepeatabilityWeighting(TransformerMixin, BaseEstimator):
    """Standardize, then weight each feature by √max(F − 1, 0), F the between/within-subject variance
    ratio learned from walks labelled by person (``fit(X, subjects)``); weights are scaled to mean 1. A
    feature without any within-person spread (infinite F) gets the largest finite F's weight."""

    def fit(self, X: np.ndarray, y: np.ndarray) -> RepeatabilityWeighting:
        self.scaler_ = StandardScaler().fit(X)
        with np.errstate(divide="ignore", invalid="ignore"):    # a feature constant within every person
            self.f_ratio_, _ = f_classif(self.scaler_.transform(X), np.asarray(y))
        finite = self.f_ratio_[np.isfinite(self.f_ratio_)]
        ceiling = float(finite.max()) if len(finite) else 1.0      # … counts as the most repeatable one seen
        raw = np.sqrt(np.clip(np.nan_to_num(self.f_ratio_, nan=0.0, posinf=ceiling) - 1.0, 0.0, None))
        self.weights_ = raw / raw.mean() if raw.sum() > 0 else np.ones_like(raw)
        return self

    def transform(self, X: np.ndarray) -> np.ndarray:
        return self.scaler_.transform(X) * self.weights_


def body_cycles(motion: Motion, cycles: Sequence[CycleLike]) -> np.ndarray:
    """Per-cycle (n, 4) :data:`BODY_NAMES`: Froude-scaled duration, stride and step width per leg length (step
    width: median distance between the ankles across the cycle's walking direction) and the leg length."""
    pos = motion.world_positions()
    sk = motion.skeleton
    leg_m = leg_length(motion)
    pelvis = pos[:, sk.index("pelvis")] if sk.has("pelvis") else (pos[:, sk.index("left_hip")] + pos[:, sk.index("right_hip")]) / 2
    across_ankles = pos[:, sk.index("left_ankle")] - pos[:, sk.index("right_ankle")]
    rows = []
    for c in cycles:
        a, b = int(np.floor(c.start_frame)), min(int(np.ceil(c.end_frame)), motion.n_frames - 1)
        travel = (pelvis[b] - pelvis[a]) * np.array([1.0, 0.0, 1.0])
        stride = float(np.linalg.norm(travel))
        forward = travel / stride if stride > 1e-6 else np.array([0.0, 0.0, 1.0])
        side = np.cross([0.0, 1.0, 0.0], forward)
        width = float(np.nanmedian(np.abs(across_ankles[a:b + 1] @ side)))
        duration = (c.end_frame - c.start_frame) / motion.fps
        rows.append([duration * np.sqrt(GRAVITY / leg_m), stride / leg_m, width / leg_m, leg_m])
    return np.array(rows, dtype=np.float64).reshape(-1, len(BODY_NAMES))


def curve_cycles(motion: Motion, cycles: Sequence[CycleLike]) -> np.ndarray:
    """Per-cycle (n, 36) :data:`CURVE_NAMES` of ``cycles`` (either foot; each row follows its own foot's leg
    and arm), from the low-passed positions; a DescriptorError when the skeleton lacks a joint they need."""
    smooth = lowpass(motion, cutoff_hz=min(kinematics.CUTOFF_HZ, 0.45 * motion.fps))
    series = kinematics.frame_series(smooth)
    optional = {"wrist_forward_per_leg": ("arm_left", "arm_right"), "trunk_lean": ("trunk",)}
    lacking = [group for group, keys in optional.items() if not all(np.isfinite(series[k]).sum() >= 2 for k in keys)]
    if lacking:
        raise DescriptorError(f"{motion.source or 'motion'}: no {', '.join(lacking)} (they need a wrist, hand or "
                              "elbow and a neck, chest or head)")
    leg_m = kinematics.leg_length(smooth)
    rows = []
    for side in ("left", "right"):
        side_cycles = [c for c in cycles if c.foot == side]
        if not side_cycles:
            continue
        curves = [kinematics.phase_samples(series[f"{key}_{side}"], side_cycles, CURVE_SAMPLES)
                  / (leg_m if key == "arm" else 1.0) for key in CURVE_SERIES.values()]
        stride = np.ptp(kinematics.phase_samples(series["ankles_forward"], side_cycles), axis=1) / leg_m
        width = np.nanmedian(kinematics.phase_samples(series["ankles_lateral"], side_cycles), axis=1) / leg_m
        trunk = np.nanmedian(kinematics.phase_samples(series["trunk"], side_cycles), axis=1)
        rows.append(np.column_stack([*curves, stride, width, trunk]))
    return np.vstack(rows) if rows else np.empty((0, len(CURVE_NAMES)))
