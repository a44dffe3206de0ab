"""Foot contacts, written once for every wing: which frames a foot point is down, and how a foot stands.

A foot point (ankle or toe joint) is down when it is within ``height_tol`` of its own low height in the
clip (5th percentile, robust to a glitch) and its horizontal speed is below ``speed_tol``. A foot stands
where both its ankle and its toe are still; it is flat at the lowest pitch of those frames (mid-stance,
before the heel rises).

:func:`stance_foot` measures how a foot stands at its flattest: the pitch of the ankle → toe bone below
the horizontal and the ankle's height above the floor. These depend on the rig (where its ankle and toe
joints sit in the foot: CMU's toe joint is at the ball and the flat bone pitches 10–20°, Bandai's bone
pitches 40°), so the same walk on two rigs gives two pitches; :func:`rest_foot` gives the rig's own flat
foot from a rest pose that stands on the floor, for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d, label

from .motion import Motion
from .skeleton import Skeleton

HEIGHT_TOL = 0.03  # m above the point's low height
SPEED_TOL = 0.5  # m/s horizontal
SIDES = ("left", "right")
LOW_PERCENTILE = 5  # a foot point's own low height: robust to a glitch below the floor
FOOT_JOINTS = ("left_ankle", "left_toe", "right_ankle", "right_toe")  # canonical joints that can touch the floor
FLAT_SPEED = 0.3  # m/s: ankle and toe both slower than this: the foot stands
SMOOTH_S = 0.05  # s: Gaussian smoothing of foot paths before their speed is taken (sensor jitter)
QUARTILE = 25  # a standing foot is at its flattest in the lower quartile of its pitch and ankle height


@dataclass(frozen=True)
class Contact:
    """One contact interval of a foot point: frames ``start`` .. ``stop - 1``."""

    side: str
    point: str
    start: int
    stop: int


def horizontal_speed(points: np.ndarray, fps: float) -> np.ndarray:
    """Horizontal speed (F, ...) of trajectories (F, ..., 3), central differences (one-sided at the ends,
    as ``np.gradient``), written out: planting asks for it a few dozen times per clip."""
    if len(points) < 2:
        return np.zeros(points.shape[:-1])
    xz = np.asarray(points[..., [0, 2]], dtype=np.float64)
    step = np.empty_like(xz)
    step[1:-1] = (xz[2:] - xz[:-2]) / 2.0
    step[0], step[-1] = xz[1] - xz[0], xz[-1] - xz[-2]
    return np.sqrt(step[..., 0] ** 2 + step[..., 1] ** 2) * fps


def low_height(heights: np.ndarray) -> float | np.ndarray:
    """A foot point's own low height: the ``LOW_PERCENTILE``-th percentile of its heights (F,), NaNs left
    out (``np.nanpercentile``'s linear interpolation, without its general machinery); NaN when none. Given
    the heights of several points (F, ...), theirs (...), in one sort."""
    if len(heights) == 0:
        return float("nan") if np.ndim(heights) == 1 else np.full(np.shape(heights)[1:], np.nan)
    ordered = np.sort(heights, axis=0)  # NaNs sort last
    known = np.sum(~np.isnan(heights), axis=0)
    at = LOW_PERCENTILE / 100 * (np.maximum(known, 1) - 1)
    below = at.astype(np.int64)
    above = np.minimum(below + 1, np.maximum(known, 1) - 1)
    low, high = (np.take_along_axis(ordered, np.expand_dims(i, 0), axis=0)[0] for i in (below, above))
    value = np.where(known > 0, low + (high - low) * (at - below), np.nan)
    return float(value) if np.ndim(value) == 0 else value


def close_short_gaps(mask: np.ndarray, reach: int = 1) -> np.ndarray:
    """The mask (F, ...) with its gaps of up to ``2 * reach`` frames between set frames set: a binary closing
    over ``2 * reach + 1`` frames along the first axis, the border counting as unset
    (``scipy.ndimage.binary_closing(mask, np.ones(2 * reach + 1), border_value=0) | mask``), written with
    shifted copies, which costs less than scipy's general morphology on a clip's frames."""
    n = len(mask)
    shifts = range(1, min(reach, n - 1) + 1)
    dilated = mask.copy()
    for k in shifts:
        dilated[k:] |= mask[:n - k]
        dilated[:n - k] |= mask[k:]
    eroded = dilated.copy()
    for k in shifts:
        eroded[k:] &= dilated[:n - k]
        eroded[:n - k] &= dilated[k:]
    eroded[:reach] = False  # the border counts as unset
    eroded[max(n - reach, 0):] = False
    return eroded | mask


def low_and_speed(points: np.ndarray, fps: float, height_tol: float = HEIGHT_TOL) -> tuple[np.ndarray, np.ndarray]:
    """(frames (F, ...) where foot points (F, ..., 3) are within ``height_tol`` of their own low height,
    their horizontal speed (F, ...)): what contacts are made of, computed once for every point."""
    heights = points[..., 1]
    return heights < low_height(heights) + height_tol, horizontal_speed(points, fps)


def contact_mask(points: np.ndarray, fps: float, height_tol: float = HEIGHT_TOL,
                 speed_tol: float = SPEED_TOL) -> np.ndarray:
    """Frames (F, ...) where foot points (F, ..., 3) are down: low and slow; gaps of one or two frames are
    closed."""
    low, speed = low_and_speed(points, fps, height_tol)
    return close_short_gaps(low & (speed < speed_tol))


def foot_points(skeleton: Skeleton) -> dict[tuple[str, str], int]:
    """Joint indices of the foot points the skeleton has: (side, "ankle" | "toe") → joint."""
    return {(side, point): skeleton.canonical[f"{side}_{point}"]
            for side in SIDES for point in ("ankle", "toe") if f"{side}_{point}" in skeleton.canonical}


def contacts(motion: Motion, points: dict[tuple[str, str], int] | None = None, height_tol: float = HEIGHT_TOL,
             speed_tol: float = SPEED_TOL) -> list[Contact]:
    """Every contact interval of the given foot points (default: all of :func:`foot_points`)."""
    positions = motion.world_positions()
    found = []
    for (side, point), j in (points if points is not None else foot_points(motion.skeleton)).items():
        labels, n = label(contact_mask(positions[:, j], motion.fps, height_tol, speed_tol))
        for k in range(1, n + 1):
            frames = np.flatnonzero(labels == k)
            found.append(Contact(side, point, int(frames[0]), int(frames[-1]) + 1))
    return found


def flat_mask(motion: Motion, side: str, speed_tol: float = FLAT_SPEED, smooth_s: float = SMOOTH_S) -> np.ndarray:
    """Frames (F,) where the foot of ``side`` stands: its ankle and its toe both slower than ``speed_tol``
    (positions smoothed over ``smooth_s`` first, so a sensor's jitter does not hide the stance). Height is
    not asked: recorded floors are not level (a CMU take climbs 4 cm over its length), and a walking
    foot is never this slow in the air."""
    joints = motion.skeleton.require(f"{side}_ankle", f"{side}_toe")
    points = motion.world_positions()[:, joints]
    if smooth_s > 0 and len(points) > 1:
        points = gaussian_filter1d(points, sigma=smooth_s * motion.fps, axis=0, mode="nearest")
    return (horizontal_speed(points, motion.fps) < speed_tol).all(axis=1)


def toe_pitch(positions: np.ndarray, skeleton: Skeleton, side: str) -> np.ndarray:
    """Pitch (...,) in radians of the ankle → toe bone below the horizontal, from positions (..., J, 3)."""
    ankle, toe = skeleton.require(f"{side}_ankle", f"{side}_toe")
    bone = positions[..., toe, :] - positions[..., ankle, :]
    return np.arctan2(-bone[..., 1], np.linalg.norm(bone[..., [0, 2]], axis=-1))


@dataclass(frozen=True)
class FootStance:
    """How a foot stands at its flattest: toe pitch (rad, ankle → toe below the horizontal) and ankle height
    above the floor (m), the lower quartiles over its standing frames (the heel rises through the later
    ones), and how many frames that was."""

    pitch: float
    ankle_height: float
    frames: int

    @property
    def pitch_deg(self) -> float:
        return float(np.degrees(self.pitch))


def stance_foot(motion: Motion, side: str) -> FootStance | None:
    """The foot's stance (see :class:`FootStance`) over the frames it stands (:func:`flat_mask`); the floor
    of each stance is the lowest of that foot's joints during it. None when the foot never stands."""
    standing = flat_mask(motion, side)
    if not standing.any():
        return None
    ankle, toe = motion.skeleton.require(f"{side}_ankle", f"{side}_toe")
    positions = motion.world_positions()
    runs, n = label(standing)
    floor = np.full(len(positions), np.nan)
    for k in range(1, n + 1):
        frames = runs == k
        floor[frames] = np.nanmin(positions[frames][:, [ankle, toe], 1])
    pitch = toe_pitch(positions[standing], motion.skeleton, side)
    height = positions[standing, ankle, 1] - floor[standing]
    return FootStance(float(np.nanpercentile(pitch, QUARTILE)), float(np.nanpercentile(height, QUARTILE)),
                      int(standing.sum()))


def rest_foot(skeleton: Skeleton, side: str, sole: float | None = None) -> FootStance:
    """The foot of a rest pose that stands on the floor: its toe pitch, and the ankle's height above the
    ``sole`` (default: the lowest of the foot's joints and end sites)."""
    rest = skeleton.rest_positions()
    ankle, toe = skeleton.require(f"{side}_ankle", f"{side}_toe")
    if sole is None:
        ends = [rest[j, 1] + o[1] for j, o in skeleton.end_sites.items() if j in (ankle, toe)]
        sole = min([rest[ankle, 1], rest[toe, 1], *ends])
    return FootStance(float(toe_pitch(rest, skeleton, side)), float(rest[ankle, 1] - sole), 1)
