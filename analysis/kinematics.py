"""An independent kinematic gait signature, for judging synthesis with a yardstick it does not optimize.

The paper's 24-number descriptor (``analysis.descriptor``) is what synthesis selects and blends by, so a
synthesized walk can match it and still not walk like the person. This signature measures the walk the way a
gait lab would, from joint POSITIONS only (so Kinect v1/v2 captures, BVH and ASF/AMC all give comparable
numbers), and shares no computation with the paper's descriptor beyond the motion core's cycle detector.
(The ``robust-curves`` descriptor samples this module's per-frame series, :func:`frame_series`: a model of
that kind selects by part of what this signature measures, so for it the yardstick is not independent.)

* phase-normalized sagittal curves over the gait cycle (``N_PHASE`` samples from one toe-off of a foot to
  its next, averaged over that foot's cycles, then over both sides): hip flexion (thigh against the
  vertical, in the walking direction's sagittal plane), knee flexion (π minus the hip–knee–ankle angle) and
  ankle angle (shank–foot angle minus π/2, zero with the foot flat under a vertical shank; needs a toe or
  foot joint). The foot's line is its ankle → toe bone, whose pitch in a flat foot is the rig's own (10–20°
  on CMU's skeletons, 40° on Bandai's, 30° on the synthesis reference: where the rig puts its toe joint),
  so each walk's flat foot calibrates it, as a gait lab's static trial does: the bone's pitch when the foot
  stands at its flattest (``motion.contacts.stance_foot``) is subtracted. Without that, walks on two rigs
  differed by up to 30° all through the cycle, a synthesized walk's ankle by 19° from every CMU person's;
* arm swing: the fore-aft range of each wrist relative to the pelvis over the cycle, in leg lengths;
* cadence (steps per minute), stride length (the range of the left–right ankle separation along the walking
  direction, i.e. the two step lengths, in leg lengths), step width (median lateral ankle separation, in leg
  lengths) and trunk lean (median sagittal angle of pelvis → neck against the vertical; the chest or head
  where a skeleton has no neck).

Relative measures (ankle separations, wrist against pelvis) keep the signature valid when a sensor turns with
the walker (the Andersson Kinect v1 recordings) or the walker walks toward the sensor. :func:`kinematic_scale`
takes a database's spread per component group; :func:`kinematic_distance` is then a z-scored distance with
one term per group (a 51-sample curve weighs as much as cadence), computed over the groups both walks have.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from motion import Motion
from motion.contacts import stance_foot
from motion.cycles import GaitCycle, cycles
from motion.errors import NotEnoughDataError
from motion.filters import lowpass

N_PHASE = 51
CUTOFF_HZ = 6.0
FACING_WINDOW_S = 1.2
CURVES: tuple[str, ...] = ("hip", "knee", "ankle")
SCALARS: tuple[str, ...] = ("arm_swing", "cadence", "stride", "step_width", "trunk_lean")
GROUPS: tuple[str, ...] = (*CURVES, *SCALARS)
UNITS = {"hip": "rad", "knee": "rad", "ankle": "rad", "arm_swing": "leg lengths", "cadence": "steps/min",
         "stride": "leg lengths", "step_width": "leg lengths", "trunk_lean": "rad"}
SIDES = ("left", "right")


@dataclass(frozen=True)
class KinematicSignature:
    """One walk's signature: ``curves[name]`` (N_PHASE,) radians (NaN where the walk lacks the joints),
    ``scalars[name]`` (see :data:`UNITS`), and how many cycles per side it averages."""

    curves: dict[str, np.ndarray]
    scalars: dict[str, float]
    n_cycles: dict[str, int]

    def vector(self) -> np.ndarray:
        """All numbers in :data:`GROUPS` order: 3 × N_PHASE curve samples, then the scalars."""
        return np.concatenate([*(self.curves[c] for c in CURVES), [self.scalars[s] for s in SCALARS]])

    def as_dict(self) -> dict:
        return {"curves": {k: v.tolist() for k, v in self.curves.items()}, "scalars": dict(self.scalars),
                "n_cycles": dict(self.n_cycles), "units": UNITS}


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(norm > 1e-9, norm, np.nan)


def _included_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (F,) between vectors a and b (F, 3)."""
    return np.arccos(np.clip(np.einsum("fk,fk->f", _unit(a), _unit(b)), -1.0, 1.0))


def _moving_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Centered moving mean along axis 0, ignoring NaN rows (window in frames, at least 1)."""
    valid = np.isfinite(values).all(axis=-1, keepdims=True)
    filled = np.where(valid, values, 0.0)
    kernel = np.ones(max(window, 1))
    sums = np.apply_along_axis(lambda x: np.convolve(x, kernel, mode="same"), 0, filled)
    counts = np.convolve(valid[:, 0].astype(float), kernel, mode="same")[:, None]
    return sums / np.where(counts > 0, counts, np.nan)


def _joint(pos: np.ndarray, motion: Motion, *names: str) -> np.ndarray | None:
    """Positions (F, 3) of the first canonical joint of ``names`` the skeleton has, else None."""
    for name in names:
        if name in motion.skeleton.canonical:
            return pos[:, motion.skeleton.canonical[name]]
    return None


def walking_axis(pos: np.ndarray, motion: Motion) -> np.ndarray:
    """Per-frame unit forward direction (F, 3) in the floor plane: the principal axis of the left–right
    ankle separation over a moving window (feet part along the walking direction, whatever the sensor's
    view; a side-viewed hip line is too short to trust), signed by the pelvis's travel and the feet's
    ankle → toe direction."""
    window = round(FACING_WINDOW_S * motion.fps)
    sep = (_joint(pos, motion, "left_ankle") - _joint(pos, motion, "right_ankle"))[:, [0, 2]]
    products = np.stack([sep[:, 0] ** 2, sep[:, 1] ** 2, sep[:, 0] * sep[:, 1]], axis=1)
    cxx, czz, cxz = _moving_mean(products, window).T
    angle = 0.5 * np.arctan2(2 * cxz, cxx - czz)
    axis = np.stack([np.cos(angle), np.zeros_like(angle), np.sin(angle)], axis=1)
    pelvis = _joint(pos, motion, "pelvis")
    travel = np.gradient(_moving_mean(pelvis, window), axis=0) * [1.0, 0.0, 1.0]
    reference = np.nan_to_num(_unit(travel))
    for side in SIDES:
        toe, ankle = _joint(pos, motion, f"{side}_toe"), _joint(pos, motion, f"{side}_ankle")
        if toe is not None:
            pointing = _moving_mean(np.nan_to_num(_unit((toe - ankle) * [1.0, 0.0, 1.0])), window)
            reference = reference + np.nan_to_num(_unit(pointing))
    sign = np.where(np.einsum("fk,fk->f", axis, reference) < 0, -1.0, 1.0)
    return axis * sign[:, None]


def frame_series(motion: Motion) -> dict[str, np.ndarray]:
    """Per-frame series (F,) the signature samples: angles, ankle separations, wrist excursions."""
    pos = motion.world_positions()
    sk = motion.skeleton
    sk.require("pelvis", *(f"{s}_{j}" for s in SIDES for j in ("hip", "knee", "ankle")), context="kinematic signature")
    up = np.array([0.0, 1.0, 0.0])
    hip = {s: _joint(pos, motion, f"{s}_hip") for s in SIDES}
    forward = walking_axis(pos, motion)
    lateral = np.cross(up, forward)
    pelvis = _joint(pos, motion, "pelvis")
    out: dict[str, np.ndarray] = {}
    for s in SIDES:
        knee, ankle = _joint(pos, motion, f"{s}_knee"), _joint(pos, motion, f"{s}_ankle")
        toe = _joint(pos, motion, f"{s}_toe")
        thigh, shank = knee - hip[s], ankle - knee
        out[f"hip_{s}"] = np.arctan2(np.einsum("fk,fk->f", thigh, forward), -thigh @ up)
        out[f"knee_{s}"] = np.pi - _included_angle(-thigh, shank)
        out[f"ankle_{s}"] = (_included_angle(-shank, toe - ankle) - np.pi / 2 - flat_pitch(motion, s)
                             if toe is not None else np.full(len(pos), np.nan))
        wrist = _joint(pos, motion, f"{s}_wrist", f"{s}_hand", f"{s}_elbow")
        out[f"arm_{s}"] = (np.einsum("fk,fk->f", wrist - pelvis, forward) if wrist is not None
                           else np.full(len(pos), np.nan))
    separation = _joint(pos, motion, "left_ankle") - _joint(pos, motion, "right_ankle")
    out["ankles_forward"] = np.einsum("fk,fk->f", separation, forward)
    out["ankles_lateral"] = np.abs(np.einsum("fk,fk->f", separation, lateral))
    top = _joint(pos, motion, "neck", "chest", "head")
    if top is None:
        out["trunk"] = np.full(len(pos), np.nan)
    else:
        trunk = top - pelvis
        out["trunk"] = np.arctan2(np.einsum("fk,fk->f", trunk, forward), trunk @ up)
    return out


def flat_pitch(motion: Motion, side: str) -> float:
    """The pitch (rad) of the foot's ankle → toe bone when it stands flat in this walk (the zero of its
    ankle angle); NaN where the skeleton has no toe joint or the foot never stands."""
    if f"{side}_toe" not in motion.skeleton.canonical:
        return float("nan")
    stance = stance_foot(motion, side)
    return stance.pitch if stance is not None else float("nan")


def leg_length(motion: Motion) -> float:
    """Median hip–knee plus knee–ankle length over frames and sides (m), from positions."""
    pos = motion.world_positions()
    lengths = [np.linalg.norm(pos[:, motion.skeleton.canonical[f"{s}_{a}"]] - pos[:, motion.skeleton.canonical[f"{s}_{b}"]],
                              axis=1) for s in SIDES for a, b in (("hip", "knee"), ("knee", "ankle"))]
    return float(np.nanmedian(np.stack(lengths), axis=1).reshape(2, 2).sum(axis=1).mean())


def phase_samples(series: np.ndarray, found: Sequence[GaitCycle], n_phase: int = N_PHASE) -> np.ndarray:
    """(cycles, n_phase) samples of a per-frame series at uniform phases of each cycle (linear in frames)."""
    phase = np.linspace(0.0, 1.0, n_phase)
    at = np.array([c.start_frame + phase * (c.end_frame - c.start_frame) for c in found])
    frames = np.arange(len(series))
    good = np.isfinite(series)
    if good.sum() < 2:
        return np.full(at.shape, np.nan)
    return np.interp(at, frames[good], series[good])


def _finite_median(values: np.ndarray) -> float:
    finite = np.asarray(values)[np.isfinite(values)]
    return float(np.median(finite)) if len(finite) else float("nan")


def kinematic_signature(motion: Motion, *, cutoff_hz: float = CUTOFF_HZ) -> KinematicSignature:
    """The signature of a walk (see the module notes); raises ``NotEnoughDataError`` without a gait cycle."""
    filtered = lowpass(motion, cutoff_hz=min(cutoff_hz, 0.45 * motion.fps))
    found = {s: [c for c in cycles(filtered) if c.foot == s] for s in SIDES}
    if not any(found.values()):
        raise NotEnoughDataError(f"{motion.source or 'motion'}: no complete gait cycle for the kinematic signature")
    series = frame_series(filtered)
    legs = leg_length(filtered)
    curves = {}
    for name in CURVES:
        per_side = np.stack([phase_samples(series[f"{name}_{s}"], found[s]).mean(axis=0) for s in SIDES if found[s]])
        curves[name] = (np.nanmean(per_side, axis=0) if np.isfinite(per_side).all(axis=1).any()
                        else np.full(N_PHASE, np.nan))
    every = [c for s in SIDES for c in found[s]]
    arm = [np.ptp(phase_samples(series[f"arm_{s}"], every), axis=1) for s in SIDES]
    scalars = {
        "arm_swing": _finite_median(np.concatenate(arm)) / legs,
        "cadence": 120.0 / float(np.median([c.duration_s for c in every])),
        "stride": _finite_median(np.ptp(phase_samples(series["ankles_forward"], every), axis=1)) / legs,
        "step_width": _finite_median(phase_samples(series["ankles_lateral"], every)) / legs,
        "trunk_lean": _finite_median(phase_samples(series["trunk"], every)),
    }
    return KinematicSignature(curves, scalars, {s: len(found[s]) for s in SIDES})


@dataclass(frozen=True)
class KinematicScale:
    """Spread of each component group over a set of walks (curves: root-mean-square of the per-sample
    standard deviation; scalars: standard deviation), floored so a constant group does not divide by 0."""

    spread: dict[str, float]
    n_walks: int

    def as_dict(self) -> dict:
        return {"spread": dict(self.spread), "n_walks": self.n_walks, "units": UNITS}


def _group_differences(a: KinematicSignature, b: KinematicSignature) -> dict[str, float]:
    """Root-mean-square difference per group (NaN where either walk lacks it)."""
    out = {c: float(np.sqrt(np.mean((a.curves[c] - b.curves[c]) ** 2))) for c in CURVES}
    out.update({s: abs(a.scalars[s] - b.scalars[s]) for s in SCALARS})
    return out


def kinematic_scale(signatures: Sequence[KinematicSignature]) -> KinematicScale:
    """The database's spread per group (at least two walks)."""
    if len(signatures) < 2:
        raise NotEnoughDataError("a kinematic scale needs at least two walks")
    spread = {}
    for c in CURVES:
        stack = np.stack([s.curves[c] for s in signatures])
        spread[c] = float(np.sqrt(np.nanmean(np.nanvar(stack, axis=0)))) if np.isfinite(stack).any() else np.nan
    for name in SCALARS:
        spread[name] = float(np.nanstd([s.scalars[name] for s in signatures]))
    finite = [v for v in spread.values() if np.isfinite(v) and v > 0]
    floor = 1e-3 * (float(np.median(finite)) if finite else 1.0)
    return KinematicScale({k: max(v, floor) if np.isfinite(v) else np.nan for k, v in spread.items()},
                          len(signatures))


def kinematic_terms(a: KinematicSignature, b: KinematicSignature, scale: KinematicScale) -> dict[str, float]:
    """Per-group z-scored differences (NaN where a walk or the scale lacks the group)."""
    return {g: d / scale.spread[g] for g, d in _group_differences(a, b).items()}


def kinematic_distance(a: KinematicSignature, b: KinematicSignature, scale: KinematicScale) -> float:
    """Z-scored distance: root of the mean squared per-group term over the groups both walks have, times
    √(number of groups), so it reads like a standardized Euclidean distance over :data:`GROUPS`."""
    terms = np.array(list(kinematic_terms(a, b, scale).values()))
    terms = terms[np.isfinite(terms)]
    if not len(terms):
        return float("nan")
    return float(np.sqrt(np.mean(terms ** 2) * len(GROUPS)))


def medoid(distance: np.ndarray) -> int:
    """Index of the walk with the least summed distance to the others in a square distance matrix."""
    return int(np.argmin(np.nansum(distance, axis=1)))
