"""Editing a blended cycle so that it carries the query's own gait figures, within joint limits.

A blend reproduces the query's figures only approximately. The edit changes the blended cycle (a
:class:`~synthesis.cycle.PhaseCycle`, in its heading frame: +Z forward, +X lateral) so that the sinusoids
fitted to its hip and forearm segment angles (the paper's descriptor angles: the thigh hip → knee and the
forearm elbow → wrist against the forward direction in the sagittal plane) take the query's amplitude,
phase and offset, and its duration the query's cadence:

* hips: the difference between the query's sinusoid and the cycle's fitted one is added, sample by sample,
  as a rotation about the lateral axis at the hip joint, so the cycle keeps its own non-sinusoidal detail
  (the blend's residual from its fit); a few passes absorb the projection's non-linearity;
* forearms: the change of swing (the sinusoid without its offset) is made at the shoulder, so the whole
  arm swings; the change of offset at the elbow (how bent the arm is carried);
* knees: each knee's flexion sinusoid (π − the hip–knee–ankle angle) likewise, at the knee, flexion kept
  within [0, ``KNEE_FLEXION_MAX``];
* trunk: one constant tilt at the lowest spine joint, so the trunk leans as the query's does;
* step width: both thighs turned out (or in) by one constant angle about the forward axis, so the feet
  are set as far apart as the query's;
* feet: while a foot stands flat in the blend (its ankle and toe slower than ``motion.contacts.SPEED_TOL``),
  it keeps the blend's sagittal pitch (ankle → toe against the floor), turned back at the ankle (within
  ±``MAX_ANKLE_TURN``, fading out over ``FOOT_FADE`` samples into the swing): the thigh and knee edits turn
  the shank, and a standing foot carried along with it stands on tiptoe or on its heel (a Bandai blend
  edited to a CMU query's thighs and knees stood at 36–43° where the flat foot of the reference is at
  30°). A swinging foot follows its shank as blended: kept level in the air, its toe scraped the floor.
  The body is then raised or lowered so that the feet that are down (ankle or toe that slow) are as high
  as in the blend: with a thigh's swing widened and the root's height as blended, a Bandai blend's right
  foot stood 4 cm above the floor (planting pins feet horizontally only);
* knee timing: a knee's phase moves at most ``MAX_KNEE_LAG_CHANGE`` against its own hip's (see
  :func:`keep_knee_timing`);
* limits: each figure is first clipped to the database's envelope widened by half its range, at least
  ``ENVELOPE_FLOOR`` (a sensor's bias or a glitch cannot ask for a gait nobody walks), then every sample to the joint's range (thigh
  from ``HIP_FLEXION_MAX`` forward to ``HIP_EXTENSION_MAX`` back of vertical; the elbow from straight to
  ``ELBOW_FLEXION_MAX``, never hyperextended).

Only what the query shows reliably is matched (``GaitTargets.unreliable``); the rest keeps the blend's.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from analysis.descriptor import ANGLES, fit_sinusoids, sinusoid, wrap_angle
from motion import Skeleton
from motion.contacts import SPEED_TOL
from motion.quaternions import quat_conjugate, quat_multiply

from .cycle import PhaseCycle
from .targets import ALL_NAMES, GaitTargets

HIP_FLEXION_MAX = 1.0      # rad of thigh forward of vertical
HIP_EXTENSION_MAX = 0.55   # rad of thigh behind vertical
ELBOW_FLEXION_MAX = 2.4    # rad
ENVELOPE_MARGIN = 0.5      # of the database's range, on either side
ENVELOPE_FLOOR = 0.1       # rad (or leg lengths): the least margin, for a database of one or two walks
DURATION_FLOOR_S = 0.15
PASSES = 2          # hip–arm then forearm–knee turns; a third changed no evaluation count (docs/synthesis.md)
MAX_ABDUCTION = 0.15      # rad per pass of the step-width edit
MIN_STEP_WIDTH = 0.02      # leg lengths: the feet never cross
MAX_TRUNK_TILT = 0.25      # rad
KNEE_FLEXION_MAX = 2.0     # rad
MAX_ANKLE_TURN = 0.4       # rad: the most the ankle turns to keep a standing foot's pitch
FOOT_FADE = 3              # phase samples over which the kept pitch fades into the swing
MAX_KNEE_LAG_CHANGE = 0.3  # rad: how far a knee's phase may move against its own hip's
LATERAL, FORWARD = 0, 2    # the world axes (X, Z) that segments are turned about


@dataclass(frozen=True)
class Envelope:
    """Per figure (the 24 of the descriptor, then the 8 of ``synthesis.figures``) the lowest and highest
    value a target may take, and the range of cycle durations (s)."""

    low: np.ndarray
    high: np.ndarray
    duration_s: tuple[float, float]

    @classmethod
    def of(cls, figures: np.ndarray, durations_s: np.ndarray, margin: float = ENVELOPE_MARGIN) -> Envelope:
        lo, hi = np.nanmin(figures, axis=0), np.nanmax(figures, axis=0)
        pad = np.maximum(margin * (hi - lo), ENVELOPE_FLOOR)
        d_lo, d_hi = float(np.min(durations_s)), float(np.max(durations_s))
        d_pad = max(margin * (d_hi - d_lo), DURATION_FLOOR_S)
        return cls(lo - pad, hi + pad, (d_lo - d_pad, d_hi + d_pad))

    def clip(self, name: str, value: float, clipped: list[str]) -> float:
        """``value`` of figure ``name`` within the envelope; the name is added to ``clipped`` if it was cut."""
        k = ALL_NAMES.index(name)
        out = float(np.clip(value, self.low[k], self.high[k]))
        if out != value:
            clipped.append(name)
        return out


def _segments(skeleton: Skeleton) -> dict[str, tuple[int, int]]:
    """(proximal, distal) joint of each descriptor angle, and of the upper arms (shoulder → elbow)."""
    wrist = "wrist" if skeleton.has("left_wrist", "right_wrist") else "hand"
    out = {}
    for side in ("left", "right"):
        out[f"{side}_hip"] = tuple(skeleton.require(f"{side}_hip", f"{side}_knee"))
        out[f"{side}_forearm"] = tuple(skeleton.require(f"{side}_elbow", f"{side}_{wrist}"))
        out[f"{side}_upper_arm"] = tuple(skeleton.require(f"{side}_shoulder", f"{side}_elbow"))
    return out


def _angles(pos: np.ndarray, skeleton: Skeleton) -> dict[str, np.ndarray]:
    """Sagittal angle (S+1,) of every segment of :func:`_segments`: π/2 hanging down, smaller when the
    distal end is forward."""
    segments = _segments(skeleton)
    proximal, distal = np.array(list(segments.values())).T
    return dict(zip(segments, _sagittal(pos[:, distal] - pos[:, proximal]).T, strict=True))


def _sagittal(v: np.ndarray) -> np.ndarray:
    """Sagittal angles (S+1, K) of vectors (S+1, K, 3) as in :func:`_angles`, unwrapped along the phase."""
    return np.unwrap(np.arctan2(-v[..., 1], v[..., 2]), axis=0)


def _fits(curves: dict[str, np.ndarray], names) -> dict[str, np.ndarray]:
    """(A, φ, c) of periodic curves (S+1,), fitted over one period of phase samples."""
    n = len(next(iter(curves.values()))) - 1
    phase = np.arange(n) / n
    names = list(names)
    fits = fit_sinusoids(np.stack([curves[name][:-1] for name in names]), phase)
    return dict(zip(names, fits, strict=True))


def cycle_fits(cycle: PhaseCycle) -> dict[str, np.ndarray]:
    """(A, φ, c) of the cycle's four descriptor angles and two knee flexions."""
    pos = cycle.kinematics[1]
    curves = {**_angles(pos, cycle.skeleton), **_knees(pos, cycle.skeleton)}
    return _fits(curves, (*ANGLES, "left_knee", "right_knee"))


@lru_cache(maxsize=256)
def _subtrees(skeleton: Skeleton, joints: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The joints of the turned joints' subtrees and, for each, which turned joint (index into ``joints``)
    it hangs from; the same few sets are turned a dozen times per edit."""
    members = [skeleton.subtree(j) for j in joints]
    moved = np.concatenate(members)
    if len(np.unique(moved)) != len(moved):
        raise ValueError(f"turned joints {list(joints)}: one is an ancestor of another")
    return moved, np.repeat(np.arange(len(joints)), [len(m) for m in members])


def rotate_about(cycle: PhaseCycle, turns: dict[int, np.ndarray], axis: int = LATERAL) -> PhaseCycle:
    """The cycle with each joint's segment turned by its angles (scalar or (S+1,)) rad about a world
    coordinate axis (0, 1, 2: X, Y, Z; by default the lateral one: positive swings the distal end back),
    through its local rotation; no joint may be an ancestor of another. A turn about a world axis through a
    joint moves the joint's subtree rigidly, so the new cycle's kinematics are the old ones turned (global
    quaternions premultiplied by the turn, positions rotated in the plane across the axis about the joint's)
    instead of a new forward-kinematics pass; with the axis a coordinate one, both are a few products of
    components."""
    skeleton = cycle.skeleton
    joints = np.fromiter(turns, dtype=np.int64, count=len(turns))
    glob, pos = cycle.kinematics
    angle = np.empty((len(glob), len(turns)))                                     # (S+1, K)
    for column, turn in enumerate(turns.values()):
        angle[:, column] = turn
    moved, owner = _subtrees(skeleton, tuple(turns))
    angle = angle[:, owner]                                                        # (S+1, moved)
    k, i, j = axis, (axis + 1) % 3, (axis + 2) % 3     # e_k × v has −v_j at i and v_i at j
    c, s = np.cos(angle / 2), np.sin(angle / 2)
    q = glob[:, moved]
    turned = np.empty_like(q)                          # (s e_k, c) ⊗ (v, w)
    turned[..., k] = c * q[..., k] + s * q[..., 3]
    turned[..., i] = c * q[..., i] - s * q[..., j]
    turned[..., j] = c * q[..., j] + s * q[..., i]
    turned[..., 3] = c * q[..., 3] - s * q[..., k]
    arm = pos[:, moved] - pos[:, joints[owner]]
    cos, sin = np.cos(angle), np.sin(angle)
    swung = pos[:, moved].copy()
    swung[..., i] += cos * arm[..., i] - sin * arm[..., j] - arm[..., i]
    swung[..., j] += sin * arm[..., i] + cos * arm[..., j] - arm[..., j]
    glob, pos = glob.copy(), pos.copy()
    glob[:, moved], pos[:, moved] = turned, swung
    rotations = cycle.rotations.copy()   # local = parent⁻¹ ⊗ global, the parents unturned
    rotations[:, joints] = quat_multiply(quat_conjugate(glob[:, skeleton.parents[joints]]), glob[:, joints])
    return cycle.with_kinematics(rotations, cycle.root, glob, pos)


def wanted_fit(current: np.ndarray, targets: GaitTargets, angle: str, envelope: Envelope,
               clipped: list[str]) -> np.ndarray:
    """The (A, φ, c) to reach for a sinusoid-fitted angle (a descriptor angle or a knee): where the query's
    figure is reliable, the cycle's moved toward it by the confidence in it, amplitude and offset within the
    envelope; the cycle's own otherwise."""
    out = current.copy()
    for k, part in enumerate(("amplitude", "phase", "offset")):
        name = f"{angle}_{part}"
        if targets.reliable(name):
            value = targets.toward(name, float(current[k]))
            out[k] = value if part == "phase" else envelope.clip(name, value, clipped)
    out[0] = max(out[0], 0.0)
    return out


def keep_knee_timing(goals: dict[str, np.ndarray], before: dict[str, np.ndarray], side: str,
                     clipped: list[str]) -> None:
    """Limit (in place) how far the goal phase of a knee moves against its hip's: the blend's foot contacts
    are timed to its own knee–hip coordination, so a knee whose flexion peak moves later than its thigh's
    swing by more than ``MAX_KNEE_LAG_CHANGE`` drags the swinging toe through the floor (a Bandai blend
    asked for a CMU walker's 0.43 rad later right knee scraped its toe, and its stance was left unplanted)."""
    hip, knee = f"{side}_hip", f"{side}_knee"
    hip_shift = wrap_angle(goals[hip][1] - before[hip][1])
    lag_change = wrap_angle(goals[knee][1] - before[knee][1] - hip_shift)
    if abs(lag_change) > MAX_KNEE_LAG_CHANGE:
        goals[knee][1] = wrap_angle(before[knee][1] + hip_shift + np.sign(lag_change) * MAX_KNEE_LAG_CHANGE)
        clipped.append(f"{knee}_phase")


def _hip_limits(curve: np.ndarray) -> np.ndarray:
    return np.clip(curve, np.pi / 2 - HIP_FLEXION_MAX, np.pi / 2 + HIP_EXTENSION_MAX)


def step_width(cycle: PhaseCycle) -> float:
    """Median lateral distance between the ankles over the cycle (m)."""
    pos = cycle.kinematics[1]
    left, right = cycle.skeleton.require("left_ankle", "right_ankle")
    return float(np.median(np.abs(pos[:, left, 0] - pos[:, right, 0])))


def match_step_width(cycle: PhaseCycle, width_m: float) -> PhaseCycle:
    """The cycle with both thighs turned out (or in) by one constant angle about the forward axis so that
    the feet are set ``width_m`` apart, the angle within ±``MAX_ABDUCTION``."""
    left_hip, right_hip = cycle.skeleton.require("left_hip", "right_hip")
    rest = cycle.skeleton.rest_positions()
    outward = np.sign(rest[left_hip, 0] - rest[right_hip, 0]) or 1.0
    legs = cycle.skeleton.leg_length()
    width = max(width_m, MIN_STEP_WIDTH * legs)
    for _ in range(2):
        turn = float(np.clip((width - step_width(cycle)) / (2 * legs), -MAX_ABDUCTION, MAX_ABDUCTION))
        cycle = rotate_about(cycle, {left_hip: outward * turn, right_hip: -outward * turn}, FORWARD)
    return cycle


def trunk_lean(cycle: PhaseCycle) -> float:
    """Mean sagittal angle of pelvis → neck against the vertical over the cycle (rad, positive forward)."""
    pos = cycle.kinematics[1]
    pelvis, neck = cycle.skeleton.require("pelvis", "neck")
    v = pos[:, neck] - pos[:, pelvis]
    return float(np.mean(np.arctan2(v[:, 2], v[:, 1])))


def match_trunk_lean(cycle: PhaseCycle, lean: float) -> PhaseCycle:
    """The cycle with its trunk tilted by one constant angle at the lowest spine joint about the lateral
    axis, so that it leans like the query (the tilt within ±``MAX_TRUNK_TILT``)."""
    if not cycle.skeleton.has("pelvis", "neck", "spine"):
        return cycle
    spine = cycle.skeleton.require("spine")[0]
    for _ in range(2):
        tilt = float(np.clip(lean - trunk_lean(cycle), -MAX_TRUNK_TILT, MAX_TRUNK_TILT))
        cycle = rotate_about(cycle, {spine: tilt})
    return cycle


def _knees(pos: np.ndarray, skeleton: Skeleton) -> dict[str, np.ndarray]:
    """Knee flexion (S+1,) of each side: π − the hip–knee–ankle angle, rad."""
    out = {}
    for side in ("left", "right"):
        hip, knee, ankle = skeleton.require(f"{side}_hip", f"{side}_knee", f"{side}_ankle")
        thigh, shank = pos[:, knee] - pos[:, hip], pos[:, ankle] - pos[:, knee]
        cosine = np.einsum("sk,sk->s", -thigh, shank) / (np.linalg.norm(thigh, axis=1) * np.linalg.norm(shank, axis=1))
        out[f"{side}_knee"] = np.pi - np.arccos(np.clip(cosine, -1.0, 1.0))
    return out


def _foot_pitches(pos: np.ndarray, skeleton: Skeleton) -> dict[int, np.ndarray]:
    """Sagittal angle (S+1,) of each foot's ankle → toe bone, keyed by the ankle joint (π/2 pointing down,
    0 level and forward), as in :func:`_angles`."""
    ankles, toes = np.array([skeleton.require(f"{side}_ankle", f"{side}_toe") for side in ("left", "right")]).T
    return dict(zip(ankles.tolist(), _sagittal(pos[:, toes] - pos[:, ankles]).T, strict=True))


def standing_weights(cycle: PhaseCycle, pos: np.ndarray, flat: bool = False) -> dict[int, np.ndarray]:
    """Per foot (keyed by the ankle joint), 1 on the phase samples (S+1,) where the foot is down in the
    cycle (its ankle or its toe horizontally slower than ``SPEED_TOL``) or, with ``flat``, where it stands
    flat (both that slow), falling linearly to 0 over ``FOOT_FADE``
    samples on either side, around the loop."""
    n = cycle.n_samples
    dt = cycle.duration_s / n
    out = {}
    for side in ("left", "right"):
        ankle, toe = cycle.skeleton.require(f"{side}_ankle", f"{side}_toe")
        step = np.diff(pos[:, [ankle, toe]][:, :, [0, 2]], axis=0)  # (S, 2, 2): sample k → k + 1
        speed = np.linalg.norm(step, axis=-1) / dt
        slow = speed < SPEED_TOL
        standing = slow.all(axis=1) if flat else slow.any(axis=1)
        if not standing.any():
            out[ankle] = np.zeros(n + 1)
            continue
        on = np.flatnonzero(standing)
        gap = np.abs(np.arange(n)[:, None] - on[None])
        nearest = np.minimum(gap, n - gap).min(axis=1)
        weight = np.clip(1.0 - nearest / (FOOT_FADE + 1), 0.0, 1.0)
        out[ankle] = np.append(weight, weight[0])
    return out


def keep_foot_pitch(cycle: PhaseCycle, pitches: dict[int, np.ndarray],
                    weights: dict[int, np.ndarray]) -> tuple[PhaseCycle, float]:
    """The cycle with each foot turned at its ankle back toward the given sagittal pitches (of
    :func:`_foot_pitches`, before an edit turned the legs above it) by the weights (S+1,) per sample, and the
    largest turn made (rad); each turn within ±``MAX_ANKLE_TURN``. Two passes absorb the projection's
    non-linearity (a thigh turned out for the step width tilts the foot out of the sagittal plane)."""
    largest = 0.0
    for _ in range(2):
        now = _foot_pitches(cycle.kinematics[1], cycle.skeleton)
        turns = {ankle: weights[ankle] * np.clip(pitches[ankle] - now[ankle], -MAX_ANKLE_TURN, MAX_ANKLE_TURN)
                 for ankle in now}
        largest = max(largest, *(float(np.abs(t).max()) for t in turns.values()))
        cycle = rotate_about(cycle, turns)
    return cycle, largest


def _lowest_foot_points(pos: np.ndarray, skeleton: Skeleton) -> dict[int, np.ndarray]:
    """Height (S+1,) of each foot's lower point (ankle or toe), keyed by the ankle joint."""
    out = {}
    for side in ("left", "right"):
        ankle, toe = skeleton.require(f"{side}_ankle", f"{side}_toe")
        out[ankle] = np.minimum(pos[:, ankle, 1], pos[:, toe, 1])
    return out


def keep_stance_height(cycle: PhaseCycle, heights: dict[int, np.ndarray],
                       weights: dict[int, np.ndarray]) -> PhaseCycle:
    """The cycle's root moved vertically so that its standing feet are at the given heights (of
    :func:`_lowest_foot_points`, before the edit): per sample the standing-weighted mean of the feet's
    height changes (both feet in double support), interpolated around the loop where no foot stands."""
    now = _lowest_foot_points(cycle.kinematics[1], cycle.skeleton)
    total = sum(weights[a] * (heights[a] - now[a]) for a in now)
    weight = sum(weights[a] for a in now)
    n = cycle.n_samples
    known = np.flatnonzero(weight[:n] > 0)
    if not len(known):
        return cycle
    lift = np.interp(np.arange(n), known, (total[:n] / np.maximum(weight[:n], 1e-12))[known], period=n)
    lift = np.append(lift, lift[0])
    root = cycle.root.copy()
    root[:, 1] += lift
    glob, pos = cycle.kinematics
    raised = pos.copy()
    raised[..., 1] += lift[:, None]
    return cycle.with_kinematics(cycle.rotations, root, glob, raised)


def _towards(now: np.ndarray, goal: np.ndarray, fit: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """The periodic curve ``now`` (S+1,) given the first harmonic ``goal`` instead of its fitted ``fit``
    while keeping its shape: shifted in phase by the phase difference and scaled about its offset by the
    amplitude ratio (a stance that is a ramp stays a ramp, so the planted feet do not make the body surge)."""
    shift = wrap_angle(fit[1] - goal[1]) / (2 * np.pi)
    shifted = np.interp(np.mod(phase - shift, 1.0), phase, now)
    scale = goal[0] / fit[0] if fit[0] > 1e-6 else 1.0
    return goal[2] + scale * (shifted - fit[2])


def edit_cycle(cycle: PhaseCycle, targets: GaitTargets, envelope: Envelope) -> tuple[PhaseCycle, dict]:
    """The cycle edited towards the query's hip, forearm and knee sinusoids, step width, trunk lean and
    cadence, its feet kept at the blend's pitch (see the module docstring), and a report: per figure the
    target and the blend's value, the largest ankle turn that kept a foot's pitch, and what was clipped
    (what the output reaches is measured on the planted, looped walk: ``pipeline.matched_report``)."""
    joints = _segments(cycle.skeleton)
    phase = np.linspace(0.0, 1.0, cycle.n_samples + 1)
    before = cycle_fits(cycle)
    feet = None
    if cycle.skeleton.has("left_toe", "right_toe"):
        blended = cycle.kinematics[1]
        feet = _foot_pitches(blended, cycle.skeleton), standing_weights(cycle, blended, flat=True)
        heights = _lowest_foot_points(blended, cycle.skeleton), standing_weights(cycle, blended)
    clipped: list[str] = []
    goals = {angle: wanted_fit(before[angle], targets, angle, envelope, clipped) for angle in ANGLES}
    sk = cycle.skeleton
    knee_joint = {side: sk.require(f"{side}_knee")[0] for side in ("left", "right")}
    goals.update({f"{side}_knee": wanted_fit(before[f"{side}_knee"], targets, f"{side}_knee", envelope, clipped)
                  for side in ("left", "right")})
    for side in ("left", "right"):
        keep_knee_timing(goals, before, side, clipped)
    edited = cycle
    for _ in range(PASSES):
        angles = _angles(edited.kinematics[1], sk)
        fits = _fits(angles, ANGLES)
        turns = {}
        for side in ("left", "right"):
            hip, arm = f"{side}_hip", f"{side}_forearm"
            turns[joints[hip][0]] = _hip_limits(_towards(angles[hip], goals[hip], fits[hip], phase)) - angles[hip]
            goal, fit = goals[arm], fits[arm]
            turns[joints[f"{side}_upper_arm"][0]] = sinusoid(goal, phase)[0] - goal[2] - (sinusoid(fit, phase)[0] - fit[2])
        edited = rotate_about(edited, turns)
        pos = edited.kinematics[1]
        angles, knees = _angles(pos, sk), _knees(pos, sk)
        knee_fits = _fits(knees, knees)
        turns = {}
        for side in ("left", "right"):
            arm = f"{side}_forearm"
            upper, forearm = angles[f"{side}_upper_arm"], angles[arm]
            want = np.clip(forearm + goals[arm][2] - fits[arm][2], upper - ELBOW_FLEXION_MAX, upper)
            turns[joints[arm][0]] = want - forearm
            knee = f"{side}_knee"
            want = np.clip(_towards(knees[knee], goals[knee], knee_fits[knee], phase), 0.0, KNEE_FLEXION_MAX)
            turns[knee_joint[side]] = want - knees[knee]
        edited = rotate_about(edited, turns)
    legs = edited.skeleton.leg_length()
    if targets.reliable("step_width_per_leg"):
        width = targets.toward("step_width_per_leg", step_width(edited) / legs)
        edited = match_step_width(edited, envelope.clip("step_width_per_leg", width, clipped) * legs)
    if targets.reliable("trunk_lean"):
        lean = targets.toward("trunk_lean", trunk_lean(edited))
        edited = match_trunk_lean(edited, envelope.clip("trunk_lean", lean, clipped))
    ankle_turn = 0.0
    if feet is not None:
        edited, ankle_turn = keep_foot_pitch(edited, *feet)
        edited = keep_stance_height(edited, *heights)
    duration = cycle.duration_s
    if targets.reliable("duration"):
        duration = float(np.clip(targets.duration_s, *envelope.duration_s))
        if duration != targets.duration_s:
            clipped.append("duration")
    edited = replace(edited, duration_s=duration).closed()
    report = {name: {"target": goals[name].round(4).tolist(), "before": before[name].round(4).tolist()}
              for name in goals}
    report["step_width_m"] = {"target": targets.value("step_width_per_leg") * cycle.skeleton.leg_length(),
                              "before": step_width(cycle)}
    report["duration_s"] = {"target": targets.duration_s, "before": cycle.duration_s, "after": duration}
    report["ankle_turn_max_rad"] = round(ankle_turn, 4)
    report["clipped"] = clipped
    return edited, report
