"""Foot skate and foot planting of synthesized walks, vectorized over frames.

Contacts come from :mod:`motion.contacts` (a foot point is down when low and slow) and the leg IK from
:mod:`motion.ik`. Foot skate is
measured at each foot's ball (the toe joint; the ankle where there is none, since the ankle legitimately
moves while the heel rolls and rises): the horizontal extent it covers during one contact interval (the
largest distance between two of its positions in the interval).
Planting pins, on every contact frame, the toe (or, while only the heel is down, the ankle) at the mean
position of its contact interval, by rotating hip and knee analytically; the foot keeps its world
orientation, and the correction fades in and out over a few frames around each interval.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_closing, gaussian_filter1d, label

from motion import Motion
from motion.contacts import (
    HEIGHT_TOL,
    SIDES,
    SPEED_TOL,
    contact_mask,
    contacts,
    foot_points,
    horizontal_speed,
    low_height,
)
from motion.ik import two_bone_ik

FADE_S = 0.1
PLANT_PASSES = 2
MAX_PIN_OFFSET = 0.08  # m: larger corrections are not skate clean-up but a wrong contact; left alone


def skate_points(motion: Motion) -> dict[tuple[str, str], int]:
    """The point of each foot at which skate is measured: the toe, or the ankle where there is no toe."""
    points = foot_points(motion.skeleton)
    return {(side, point): j for (side, point), j in points.items()
            if point == "toe" or (side, "toe") not in points}


def horizontal_extent(points: np.ndarray) -> float:
    """Largest horizontal distance between two of the points (n, 3)."""
    xz = points[:, [0, 2]]
    return float(np.max(np.linalg.norm(xz[:, None] - xz[None], axis=-1))) if len(xz) > 1 else 0.0


def foot_skate(motion: Motion, height_tol: float = HEIGHT_TOL, speed_tol: float = SPEED_TOL) -> dict:
    """Foot skate figures in metres: the largest and mean horizontal extent over contact intervals, or
    None for both (``"no contact found"`` in :func:`describe_skate`) when no foot was ever down: a skate
    of 0 would then mean nothing."""
    positions = motion.world_positions()
    index = skate_points(motion)
    extents = [horizontal_extent(positions[c.start:c.stop, index[(c.side, c.point)]])
               for c in contacts(motion, index, height_tol, speed_tol)]
    if not extents:
        return {"max_m": None, "mean_m": None, "contacts": 0}
    return {"max_m": max(extents), "mean_m": float(np.mean(extents)), "contacts": len(extents)}


def describe_skate(skate: dict) -> str:
    """One line for a report: the largest skate in cm over the contacts, or "no contact found"."""
    if not skate["contacts"]:
        return "no contact found"
    return f"{100 * skate['max_m']:.2f} cm (largest of {skate['contacts']} contacts)"


def _fade(mask: np.ndarray, n_fade: int) -> np.ndarray:
    """1 on the mask, falling linearly to 0 over ``n_fade`` frames on each side of it."""
    if not mask.any():
        return np.zeros(len(mask))
    frames = np.arange(len(mask))
    on = np.flatnonzero(mask)
    nearest = np.abs(frames[:, None] - on[None]).min(axis=1)
    return np.clip(1.0 - nearest / (n_fade + 1), 0.0, 1.0)


def held_while_low(down: np.ndarray, points: np.ndarray, fps: float, height_tol: float = HEIGHT_TOL,
                   speed_tol: float = SPEED_TOL) -> np.ndarray:
    """A contact mask extended over the low, not yet swinging frames that follow it: once down, a foot
    point stays down until it rises or clearly swings (twice ``speed_tol``), so a blended foot that slides
    before lift-off is held rather than released at floor level."""
    lingering = (points[:, 1] < low_height(points[:, 1]) + height_tol) & \
        (horizontal_speed(points, fps) < 2 * speed_tol)
    runs, n = label(lingering | down)
    held = down.copy()
    for k in range(1, n + 1):
        frames = np.flatnonzero(runs == k)
        started = frames[down[frames]]
        if len(started):
            held[started[0]:frames[-1] + 1] = True
    return held


def _pin_targets(positions: np.ndarray, motion: Motion, side: str, index: dict,
                 height_tol: float, speed_tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Ankle targets (F, 3) and their weights (F,) for one leg.

    A stance is the union of the ankle's and the toe's contact frames (short gaps closed). While only the
    heel is down the ankle is held where it touched down; from the first frame the toe is down the toe is
    held where it lands (given the held heel) until it rises or swings. Around a stance the correction offset fades out while the
    foot keeps its own velocity, so lift-off and touch-down are not dragged. The vertical stays as blended."""
    F = motion.n_frames
    n_fade = max(1, int(round(FADE_S * motion.fps)))
    ankle = index[(side, "ankle")]
    toe = index.get((side, "toe"))
    down = {point: contact_mask(positions[:, j], motion.fps, height_tol, speed_tol)
            for point, j in (("ankle", ankle), ("toe", toe)) if j is not None}
    toe_down = held_while_low(down["toe"], positions[:, toe], motion.fps, height_tol, speed_tol) if toe is not None else np.zeros(F, dtype=bool)
    stance = binary_closing(down["ankle"] | toe_down, structure=np.ones(2 * n_fade + 1), border_value=0)
    stance |= down["ankle"] | toe_down
    anchor = np.full((F, 3), np.nan)
    stances, n = label(stance)
    for k in range(1, n + 1):
        frames = np.flatnonzero(stances == k)
        on_toe = frames[toe_down[frames]]
        heel_end = on_toe[0] if len(on_toe) else frames[-1] + 1
        heel = frames[frames < heel_end]
        held_ankle = positions[heel[0], ankle] if len(heel) else None
        anchor[heel] = held_ankle
        if len(on_toe):
            first = on_toe[0]
            lever = positions[first, toe] - positions[first, ankle]
            held_toe = held_ankle + lever if held_ankle is not None else positions[first, toe]
            toe_frames = frames[frames >= first]
            anchor[toe_frames] = held_toe + positions[toe_frames, ankle] - positions[toe_frames, toe]
    pinned = ~np.isnan(anchor[:, 0])
    weights = _fade(pinned, n_fade)
    if not pinned.any():
        return positions[:, ankle].copy(), weights
    held = np.flatnonzero(pinned)
    offset = (anchor - positions[:, ankle])[held[np.abs(np.arange(F)[:, None] - held[None]).argmin(axis=1)]]
    offset[:, 1] = 0.0
    norm = np.linalg.norm(offset, axis=1, keepdims=True)
    offset *= np.minimum(1.0, MAX_PIN_OFFSET / np.maximum(norm, 1e-12))
    return positions[:, ankle] + weights[:, None] * offset, weights


def stance_velocity_correction(motion: Motion, height_tol: float = HEIGHT_TOL,
                               speed_tol: float = SPEED_TOL) -> np.ndarray:
    """Horizontal root velocity change (F, 3), m/s, that would stop the feet that are down: minus the mean
    velocity of the down foot points, smoothed over ``FADE_S``, zero on frames with no foot down. Adding
    it makes the body travel as far as its stance legs carry it, so IK only has residuals to fix."""
    positions = motion.world_positions()
    velocity = np.gradient(positions, axis=0) * motion.fps
    total = np.zeros((motion.n_frames, 3))
    count = np.zeros(motion.n_frames)
    for (_, _), j in foot_points(motion.skeleton).items():
        down = contact_mask(positions[:, j], motion.fps, height_tol, speed_tol)
        total[down] -= velocity[down, j]
        count += down
    correction = np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], 0.0)
    correction[:, 1] = 0.0
    return gaussian_filter1d(correction, sigma=FADE_S * motion.fps / 2, axis=0, mode="nearest")


def on_floor(motion: Motion) -> Motion:
    """The motion moved vertically so that its lowest foot point rests on the floor (y = 0): the 5th
    percentile over frames of the per-frame lowest foot point is put at the height that point has above
    the sole in the rest pose (0 for a toe joint at the sole)."""
    points = list(foot_points(motion.skeleton).values())
    if not points:
        return motion
    lowest = motion.world_positions()[:, points, 1].min(axis=1)
    rest = motion.skeleton.rest_positions()
    ends = [rest[j, 1] + o[1] for j, o in motion.skeleton.end_sites.items() if j in points]
    clearance = float(rest[points, 1].min() - min([rest[points, 1].min(), *ends]))
    return motion.moved(np.array([0.0, clearance - float(np.percentile(lowest, 5)), 0.0]))


def plant_feet(motion: Motion, height_tol: float = HEIGHT_TOL, speed_tol: float = SPEED_TOL,
               passes: int = PLANT_PASSES) -> Motion:
    """The motion with its stance feet pinned by leg IK (rotational motions with hips, knees, ankles).
    Each pass detects contacts on the previous pass's result, so the second also holds the frames that the
    first slowed into contact around lift-off (where a blend of unlike walks would otherwise slip)."""
    for _ in range(passes):
        motion = _plant_once(motion, height_tol, speed_tol)
    return motion


def _plant_once(motion: Motion, height_tol: float, speed_tol: float) -> Motion:
    """One planting pass; the legs are independent chains below the pelvis, so both are solved from one
    forward kinematics pass."""
    sk = motion.skeleton
    index = foot_points(motion.skeleton)
    positions = motion.world_positions()
    rotations = motion.rotations.copy()
    for side in SIDES:
        if not sk.has(f"{side}_hip", f"{side}_knee", f"{side}_ankle"):
            continue
        leg = sk.require(f"{side}_hip", f"{side}_knee", f"{side}_ankle")
        targets, weights = _pin_targets(positions, motion, side, index, height_tol, speed_tol)
        active = np.flatnonzero(weights > 0)
        if len(active):
            solved = two_bone_ik(motion, *leg, targets)
            rotations[np.ix_(active, leg)] = solved[np.ix_(active, leg)]
    return motion.copy(rotations=rotations)
