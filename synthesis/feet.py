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

from functools import lru_cache

import numpy as np
from scipy.ndimage import gaussian_filter1d

from motion import Motion, Skeleton
from motion.contacts import (
    HEIGHT_TOL,
    SIDES,
    SPEED_TOL,
    close_short_gaps,
    contact_mask,
    contacts,
    foot_points,
    low_and_speed,
)
from motion.ik import two_bone_ik
from motion.quaternions import forward_chain, normalize_quaternions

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


def _nearest(on: np.ndarray, n: int) -> np.ndarray:
    """For each of ``n`` frames, the nearest of the sorted frames ``on`` (the earlier one on a tie), by one
    binary search instead of an (n, len(on)) table of distances."""
    frames = np.arange(n)
    after = np.minimum(np.searchsorted(on, frames), len(on) - 1)
    before = np.maximum(after - 1, 0)
    return np.where(np.abs(frames - on[before]) <= np.abs(on[after] - frames), on[before], on[after])


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the first frame of each run of set frames, each frame's run: −1 where unset) of a mask (F,)."""
    begins = mask & ~np.concatenate([[False], mask[:-1]])
    return np.flatnonzero(begins), np.where(mask, np.cumsum(begins) - 1, -1)


def held_while_low(down: np.ndarray, lingering: np.ndarray) -> np.ndarray:
    """A contact mask (F,) extended over the ``lingering`` frames (F,: low, and slower than twice the
    contact speed) that follow it: once down, a foot point stays down until it rises or clearly swings, so a
    blended foot that slides before lift-off is held rather than released at floor level."""
    within = lingering | down
    begins, run = _runs(within)
    seen = np.cumsum(down)
    before = seen[begins] - down[begins]  # down frames before each run
    held = np.zeros_like(within)
    held[within] = seen[within] > before[run[within]]
    return held


def _pin_targets(positions: np.ndarray, fps: float, ankle: int, toe: int | None, ankle_down: np.ndarray,
                 toe_down: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ankle targets (F, 3) and their weights (F,) for one leg, from its ankle's contact frames and its
    toe's (held while low, :func:`held_while_low`; none set where there is no toe).

    A stance is the union of the ankle's and the toe's contact frames (short gaps closed). While only the
    heel is down the ankle is held where it touched down; from the first frame the toe is down the toe is
    held where it lands (given the held heel) until it rises or swings. Around a stance the correction offset fades out while the
    foot keeps its own velocity, so lift-off and touch-down are not dragged. The vertical stays as blended.
    Every stance is anchored at once, by run bookkeeping over the frames."""
    F = len(positions)
    n_fade = max(1, int(round(FADE_S * fps)))
    stance = close_short_gaps(ankle_down | toe_down, reach=n_fade)
    if not stance.any():
        return positions[:, ankle].copy(), np.zeros(F)
    begins, run = _runs(stance)
    on_toe = np.flatnonzero(toe_down)  # toe-down frames lie within stances
    toe_runs, first = np.unique(run[on_toe], return_index=True)
    touch = np.full(len(begins), F)    # each stance's first toe-down frame (F: none)
    touch[toe_runs] = on_toe[first]
    frames = np.flatnonzero(stance)
    r = run[frames]
    held_ankle = positions[begins, ankle]
    anchor = np.full((F, 3), np.nan)
    on_heel = frames < touch[r]
    anchor[frames[on_heel]] = held_ankle[r[on_heel]]
    if len(toe_runs):
        t = touch[toe_runs]
        lever = positions[t, toe] - positions[t, ankle]
        held_toe = np.empty((len(begins), 3))
        held_toe[toe_runs] = np.where((t > begins[toe_runs])[:, None], held_ankle[toe_runs] + lever, positions[t, toe])
        late = frames[~on_heel]
        anchor[late] = held_toe[run[late]] + positions[late, ankle] - positions[late, toe]
    held = _nearest(frames, F)  # the correction fades out linearly over n_fade frames around each stance
    weights = np.clip(1.0 - np.abs(np.arange(F) - held) / (n_fade + 1), 0.0, 1.0)
    offset = (anchor - positions[:, ankle])[held]
    offset[:, 1] = 0.0
    norm = np.linalg.norm(offset, axis=1, keepdims=True)
    offset *= np.minimum(1.0, MAX_PIN_OFFSET / np.maximum(norm, 1e-12))
    return positions[:, ankle] + weights[:, None] * offset, weights


def stance_velocity_correction(motion: Motion, height_tol: float = HEIGHT_TOL,
                               speed_tol: float = SPEED_TOL) -> np.ndarray:
    """Horizontal root velocity change (F, 3), m/s, that would stop the feet that are down: minus the mean
    velocity of the down foot points, smoothed over ``FADE_S``, zero on frames with no foot down. Adding
    it makes the body travel as far as its stance legs carry it, so IK only has residuals to fix."""
    feet = motion.world_positions()[:, list(foot_points(motion.skeleton).values())]
    down = contact_mask(feet, motion.fps, height_tol, speed_tol)  # (F, points)
    count = down.sum(axis=1)
    total = -np.where(down[..., None], np.gradient(feet, axis=0) * motion.fps, 0.0).sum(axis=1)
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


Kinematics = tuple[np.ndarray, np.ndarray]
"""A motion's global joint quaternions (F, J, 4) and world positions (F, J, 3)."""


def plant_feet(motion: Motion, height_tol: float = HEIGHT_TOL, speed_tol: float = SPEED_TOL,
               passes: int = PLANT_PASSES) -> Motion:
    """The motion with its stance feet pinned by leg IK (rotational motions with hips, knees, ankles).
    Each pass detects contacts on the previous pass's result, so the second also holds the frames that the
    first slowed into contact around lift-off (where a blend of unlike walks would otherwise slip). Only
    the legs move, so a pass hands the next its kinematics with the legs redone, not a whole forward
    kinematics pass."""
    kinematics = motion.global_quaternions(), motion.world_positions()
    for k in range(passes):
        motion = _plant_once(motion, height_tol, speed_tol, kinematics)
        if k + 1 < passes:
            kinematics = _legs_moved(motion, kinematics)
    return motion


@lru_cache(maxsize=64)
def _leg_hierarchy(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """The legs' part of a skeleton's hierarchy as :func:`_legs_moved` hangs it from an unturned root at
    0: (the hips' parents, the joints of the hips' subtrees parents first, each hung joint's parent in the
    part, the part's levels), kept per skeleton since it is the same for every planting pass."""
    hips = [skeleton.canonical[f"{side}_hip"] for side in SIDES if f"{side}_hip" in skeleton.canonical]
    below = np.zeros(skeleton.n_joints, dtype=bool)
    below[np.concatenate([skeleton.subtree(h) for h in hips])] = True
    anchors = np.unique(skeleton.parents[hips])
    levels = [level[below[level]] for level in skeleton.levels if below[level].any()]  # parents before children
    legs = np.concatenate(levels)
    where = np.zeros(skeleton.n_joints, dtype=np.int64)
    where[np.concatenate([anchors, legs])] = np.arange(1, len(anchors) + len(legs) + 1)
    parents = np.concatenate([[-1], np.zeros(len(anchors), dtype=np.int64), where[skeleton.parents[legs]]])
    return anchors, legs, parents, [where[anchors], *(where[level] for level in levels)]


def _legs_moved(planted: Motion, kinematics: Kinematics) -> Kinematics:
    """The kinematics of a planting from those of the motion it planted: only the hips and the joints
    below them are redone, by the forward kinematics of that part of the hierarchy hung from an unturned
    root at the origin, under which the hips' parents carry their world poses; every figure is the one a
    whole forward kinematics pass gives, bit for bit."""
    sk = planted.skeleton
    anchors, legs, parents, levels = _leg_hierarchy(sk)
    glob, positions = kinematics
    F = len(glob)
    local = np.concatenate([np.broadcast_to([0.0, 0.0, 0.0, 1.0], (F, 1, 4)), glob[:, anchors],
                            normalize_quaternions(planted.rotations[:, legs])], axis=1)
    offsets = sk.offsets[legs] if planted.local_translations is None else planted.local_translations[:, legs]
    offsets = np.concatenate([np.zeros((F, 1, 3)), positions[:, anchors], np.broadcast_to(offsets, (F, len(legs), 3))],
                             axis=1)
    leg_glob, leg_pos = forward_chain(parents, levels, local, offsets, np.zeros((F, 3)))
    glob, positions = glob.copy(), positions.copy()
    glob[:, legs], positions[:, legs] = leg_glob[:, len(anchors) + 1:], leg_pos[:, len(anchors) + 1:]
    return glob, positions


def _plant_once(motion: Motion, height_tol: float, speed_tol: float, kinematics: Kinematics) -> Motion:
    """One planting pass on the motion's kinematics; the legs are independent chains below the pelvis and
    the frames independent, so both legs are solved in one IK call."""
    sk = motion.skeleton
    index = foot_points(sk)
    sides = [side for side in SIDES if sk.has(f"{side}_hip", f"{side}_knee", f"{side}_ankle")]
    legs = [sk.require(f"{side}_hip", f"{side}_knee", f"{side}_ankle") for side in sides]
    column = {key: k for k, key in enumerate(index)}  # every foot point's contacts in one pass
    positions = kinematics[1]
    low, speed = low_and_speed(positions[:, list(index.values())], motion.fps, height_tol)
    down = close_short_gaps(low & (speed < speed_tol))
    lingering = low & (speed < 2 * speed_tol)
    targets = np.empty((motion.n_frames, len(legs), 3))
    active = []
    for k, side in enumerate(sides):
        toe = column.get((side, "toe"))
        toe_down = np.zeros(motion.n_frames, dtype=bool) if toe is None else held_while_low(down[:, toe], lingering[:, toe])
        targets[:, k], weights = _pin_targets(positions, motion.fps, index[(side, "ankle")], index.get((side, "toe")),
                                              down[:, column[(side, "ankle")]], toe_down)
        active.append(np.flatnonzero(weights > 0))
    if not any(len(frames) for frames in active):
        return motion
    solved = two_bone_ik(motion, *np.transpose(legs), targets, kinematics=kinematics)
    rotations = motion.rotations.copy()
    for leg, frames in zip(legs, active, strict=True):
        rotations[np.ix_(frames, leg)] = solved[np.ix_(frames, leg)]
    return motion.copy(rotations=rotations)
