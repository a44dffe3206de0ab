"""Sensor (camera) space → walker frame: floor plane from the feet, heading from the pelvis path.

Glossary (camera space is whatever frame a sensor reports, metres; walker frame is Y up, right-handed,
+Z along the walk, origin on the floor under the first-frame pelvis, so +X is the walker's left):
    n        unit floor normal in camera space, pointing up
    d        floor offset: n · p = d for a point p on the floor
    heading  per-frame walking direction as an angle about +Y in the walker frame (0 = +Z, +π/2 = +X)

The floor is fitted to the lowest foot of every frame (the stance foot) with a prior towards the body's
up direction, so that recordings whose feet only span a line (walks straight toward the camera, or a
sensor that follows the walker) still give a well-posed plane. Walking direction comes from the
pelvis's ground velocity when the camera is static; when the sensor turns to follow the walker (the
pelvis stays near the view centre) it comes from the pelvis's motion relative to the stance foot, and
from the hip/shoulder line normal while the walker stands.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial.transform import Rotation

from .errors import MissingJointsError, NotEnoughDataError
from .motion import NOT_TRACKED, Motion
from .signal import nanmedian
from .skeleton import Skeleton

PRIOR_WEIGHT_M2 = 0.02**2  # how strongly the floor normal is pulled towards the body's up (m²)
STANDING_SPEED = 0.15  # m/s below which the walker is taken to stand and the heading comes from the body
MAX_TILT_FROM_BODY_DEG = 25.0  # a floor normal farther than this from the body's up is rejected
WALKING_SPEED = 0.4  # m/s over the stance foot needed to call the sensor a follower
STRAIGHTNESS = 0.97  # net displacement / path length above which a walk counts as straight
FOLLOWING_RATIO = 0.4  # pelvis speed / stance-relative speed below which the sensor follows the walker


@dataclass(frozen=True)
class Floor:
    """Floor plane in camera space: ``normal · p = offset``; ``rms`` of the stance-foot residuals (m)."""

    normal: np.ndarray
    offset: float
    n_points: int
    rms: float


def _foot_indices(motion: Motion) -> list[int]:
    """The lowest joint of each leg: toe (Kinect's Foot) where present, else ankle."""
    feet = []
    for side in ("left", "right"):
        for part in ("toe", "ankle"):
            if motion.skeleton.has(f"{side}_{part}"):
                feet.append(motion.skeleton.canonical[f"{side}_{part}"])
                break
    if not feet:
        raise MissingJointsError(["left_ankle", "right_ankle"], "floor estimation")
    return feet


def _valid(motion: Motion, joints: list[int]) -> np.ndarray:
    """(F, len(joints)) mask of finite, not-untracked samples."""
    pos = motion.world_positions()[:, joints]
    ok = np.isfinite(pos).all(axis=2)
    if motion.tracking is not None:
        ok &= motion.tracking[:, joints] != NOT_TRACKED
    return ok


def body_up(motion: Motion) -> np.ndarray:
    """Median unit vector from the pelvis to the neck (or chest, head); camera +Y when they are missing."""
    sk = motion.skeleton
    top = next((c for c in ("neck", "chest", "head", "spine") if sk.has(c)), None)
    if top is None or not sk.has("pelvis"):
        return np.array([0.0, 1.0, 0.0])
    pos = motion.world_positions()
    v = pos[:, sk.canonical[top]] - pos[:, sk.canonical["pelvis"]]
    length = np.linalg.norm(v, axis=1)
    v = v[np.isfinite(length) & (length > 1e-6)] / length[np.isfinite(length) & (length > 1e-6), None]
    up = np.median(v, axis=0) if len(v) else np.zeros(3)
    norm = np.linalg.norm(up)
    return up / norm if norm > 1e-6 else np.array([0.0, 1.0, 0.0])


def estimate_floor(motion: Motion, up_hint: np.ndarray | None = None) -> Floor:
    """Fit the floor plane to the stance foot (the lower foot along the body's up) of every frame,
    rejecting outliers (3 robust sigma, three rounds), with a weak prior towards ``up_hint``."""
    up = body_up(motion) if up_hint is None else np.asarray(up_hint, float) / np.linalg.norm(up_hint)
    feet = _foot_indices(motion)
    pos = motion.world_positions()[:, feet]
    heights = np.where(_valid(motion, feet), pos @ up, np.inf)
    lowest = np.argmin(heights, axis=1)
    rows = np.flatnonzero(np.isfinite(heights.min(axis=1)))
    if len(rows) < 3:
        raise NotEnoughDataError("floor estimation needs at least 3 frames with a tracked foot")
    points = pos[rows, lowest[rows]]
    height = points @ up
    spread = 1.4826 * np.median(np.abs(height - np.median(height)))
    keep = np.abs(height - np.median(height)) <= max(3 * spread, 0.03)  # start from the body's up
    normal = up
    for _ in range(3):
        sel = points[keep]
        centred = sel - sel.mean(axis=0)
        cov = centred.T @ centred / len(sel) + PRIOR_WEIGHT_M2 * (np.eye(3) - np.outer(up, up))
        normal = np.linalg.eigh(cov)[1][:, 0]
        normal = normal if normal @ up > 0 else -normal
        residual = points @ normal - np.median(sel @ normal)
        mad = 1.4826 * np.median(np.abs(residual[keep]))
        keep = np.abs(residual) <= max(3 * mad, 0.02)
    if np.degrees(np.arccos(np.clip(normal @ up, -1, 1))) > MAX_TILT_FROM_BODY_DEG:
        normal = up  # the feet do not define a plane near the body's up: trust the body
        residual = points @ normal - np.median(points @ normal)
        keep = np.abs(residual) <= max(3 * 1.4826 * np.median(np.abs(residual)), 0.02)
    offset = float(np.median(points[keep] @ normal))
    rms = float(np.sqrt(np.mean((points[keep] @ normal - offset) ** 2)))
    return Floor(normal=normal, offset=offset, n_points=int(keep.sum()), rms=rms)


def _nan_smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Moving average (F, D) over ``window`` frames that ignores NaNs (NaN where a window is empty)."""
    ok = np.isfinite(values).all(axis=1)
    filled = np.where(ok[:, None], values, 0.0)
    total = uniform_filter1d(filled, window, axis=0, mode="nearest")
    count = uniform_filter1d(ok.astype(float), window, mode="nearest")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count[:, None] > 1e-9, total / count[:, None], np.nan)


def _fill_forward_back(values: np.ndarray) -> np.ndarray:
    """Rows with NaN replaced by the nearest valid row (linear interpolation of each column)."""
    ok = np.isfinite(values).all(axis=1)
    if not ok.any():
        return values
    frames = np.arange(len(values))
    return np.stack([np.interp(frames, frames[ok], values[ok, k]) for k in range(values.shape[1])], axis=1)


@dataclass(frozen=True)
class Progress:
    """Horizontal walking velocity per frame (floor-aligned camera space, y = 0) and how it was found."""

    velocity: np.ndarray  # (F, 3) m/s, smoothed over about a stride
    facing: np.ndarray  # (F, 3) unit body-facing vectors (hip/shoulder line normal), NaN where unknown
    sensor_follows: bool
    pelvis_speed: float  # median smoothed pelvis ground speed, m/s
    relative_speed: float  # median speed of the pelvis relative to the stance foot, m/s


def body_facing(motion: Motion, up: np.ndarray) -> np.ndarray:
    """Unit normal of the hip and shoulder lines (left − right) × up, NaN where neither line is known."""
    pos = motion.world_positions()
    sk = motion.skeleton
    across = np.zeros((motion.n_frames, 3))
    for part in ("hip", "shoulder"):
        if sk.has(f"left_{part}", f"right_{part}"):
            line = pos[:, sk.canonical[f"left_{part}"]] - pos[:, sk.canonical[f"right_{part}"]]
            across += np.nan_to_num(line)
    facing = np.cross(across, up)
    facing -= np.outer(facing @ up, up)
    norm = np.linalg.norm(facing, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 1e-6, facing / norm, np.nan)


def _finite_median(values: np.ndarray) -> float:
    """Median of the finite values (0 when there are none)."""
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if len(finite) else 0.0


def walking_progress(motion: Motion, up: np.ndarray) -> Progress:
    """Per-frame horizontal walking velocity (see the module notes for the three sources)."""
    sk = motion.skeleton
    if not sk.has("pelvis"):
        raise MissingJointsError(["pelvis"], "walking direction")
    pos = motion.world_positions()
    flat = np.eye(3) - np.outer(up, up)
    dt = 1.0 / motion.fps
    stride = max(3, int(round(motion.fps)))
    pelvis = pos[:, sk.canonical["pelvis"]] @ flat
    pelvis_velocity = _nan_smooth(np.gradient(_fill_forward_back(pelvis), dt, axis=0), stride)
    feet = _foot_indices(motion)
    foot_heights = np.where(_valid(motion, feet), pos[:, feet] @ up, np.inf)
    stance = np.argmin(foot_heights, axis=1)
    rel = pelvis - pos[np.arange(motion.n_frames), [feet[s] for s in stance]] @ flat
    same = np.zeros(motion.n_frames, bool)
    same[1:-1] = (stance[2:] == stance[1:-1]) & (stance[:-2] == stance[1:-1])
    rel_velocity = np.full_like(rel, np.nan)
    rel_velocity[1:-1] = (rel[2:] - rel[:-2]) / (2 * dt)
    rel_velocity[~same] = np.nan
    rel_velocity = _nan_smooth(rel_velocity, stride)
    pelvis_speed = _finite_median(np.linalg.norm(pelvis_velocity, axis=1))
    relative_speed = _finite_median(np.linalg.norm(rel_velocity, axis=1))
    follows = relative_speed > WALKING_SPEED and pelvis_speed < FOLLOWING_RATIO * relative_speed
    velocity = rel_velocity if follows else pelvis_velocity
    return Progress(
        velocity=np.nan_to_num(velocity),
        facing=body_facing(motion, up),
        sensor_follows=follows,
        pelvis_speed=pelvis_speed,
        relative_speed=relative_speed,
    )


def _heading_vectors(progress: Progress) -> np.ndarray:
    """Unit horizontal heading per frame: the velocity direction, or the facing while standing."""
    speed = np.linalg.norm(progress.velocity, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        moving = progress.velocity / speed[:, None]
    facing = progress.facing
    if np.isfinite(facing).any() and (speed >= STANDING_SPEED).any():
        # Kinect's left/right labels can flip the facing; orient it like the walking direction seen.
        walking = speed >= STANDING_SPEED
        sign = np.sign(np.nansum(np.sum(facing[walking] * moving[walking], axis=1)))
        facing = facing * (sign or 1.0)
    heading = np.where((speed >= STANDING_SPEED)[:, None], moving, facing)
    return _fill_forward_back(heading)


def _foot_locked_drift(motion: Motion) -> np.ndarray:
    """(F, 3) horizontal translation that keeps the stance foot still: the ground motion a sensor that
    turned to follow the walker did not see (its turning shows up as the stance foot sliding backwards)."""
    feet = _foot_indices(motion)
    pos = motion.positions
    heights = np.where(_valid(motion, feet), pos[:, feet, 1], np.inf)
    stance = np.argmin(heights, axis=1)
    foot = pos[np.arange(motion.n_frames), [feet[s] for s in stance]]
    velocity = np.full_like(foot, np.nan)
    velocity[1:-1] = (foot[2:] - foot[:-2]) * motion.fps / 2
    same = np.zeros(motion.n_frames, bool)
    same[1:-1] = (stance[2:] == stance[1:-1]) & (stance[:-2] == stance[1:-1])
    velocity[~same] = np.nan
    window = max(3, int(round(0.2 * motion.fps)))
    slide = _fill_forward_back(_nan_smooth(velocity, window))
    drift = -np.cumsum(slide, axis=0) / motion.fps
    drift -= drift[0]
    drift[:, 1] = 0.0
    return drift


def to_walker_frame(motion: Motion, floor: Floor | None = None) -> Motion:
    """The motion in the walker frame (see the module notes): rotated so the floor normal is +Y and the
    initial walking direction is +Z, moved so the floor under the first-frame pelvis is the origin.

    When the sensor follows the walker (turntable) the ground translation it did not see is rebuilt by
    keeping the stance foot still (see ``_foot_locked_drift``), and a warning says so. ``meta`` gains
    ``heading`` (per-frame, radians), ``floor_normal_camera``, ``sensor_position`` (the camera origin in the
    walker frame at the first frame), ``floor_rms_m`` and ``sensor_follows_walker``.
    """
    floor = floor or estimate_floor(motion)
    level = Rotation.align_vectors([[0.0, 1.0, 0.0]], [floor.normal])[0]
    levelled = motion.transformed(level, np.array([0.0, -floor.offset, 0.0]))
    y = np.array([0.0, 1.0, 0.0])
    progress = walking_progress(levelled, y)
    headings = _heading_vectors(progress)
    pelvis = levelled.pelvis_trajectory()
    warnings: list[str] = []
    window = slice(0, max(2, min(motion.n_frames, int(round(1.5 * motion.fps)))))
    stride = max(3, int(round(motion.fps)))
    path = _nan_smooth(_fill_forward_back(pelvis), stride)[:, [0, 2]]  # sway and jitter averaged out
    net = path[-1] - path[0]
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    if (
        not progress.sensor_follows
        and np.linalg.norm(net) > 1.0
        and np.linalg.norm(net) > STRAIGHTNESS * length
    ):
        main = np.array([net[0], 0.0, net[1]])  # a straight walk: the pelvis path's direction
    else:
        early = headings[window][np.isfinite(headings[window]).all(axis=1)]
        main = early.mean(axis=0) if len(early) else np.full(3, np.nan)
    if not np.isfinite(main).all() or np.linalg.norm(main[[0, 2]]) < 1e-9:
        raise NotEnoughDataError(
            "cannot tell the walking direction: the pelvis does not move and the "
            "hip/shoulder lines are missing"
        )
    yaw = Rotation.from_euler("y", -np.arctan2(main[0], main[2]))
    start = yaw.apply(_fill_forward_back(pelvis)[0])
    shift = np.array([-start[0], 0.0, -start[2]])
    walker = levelled.transformed(yaw, shift)
    headings = yaw.apply(headings)
    if progress.sensor_follows and walker.positions is not None:
        walker = walker.copy(positions=walker.positions + _foot_locked_drift(walker)[:, None, :])
        warnings.append(
            f"the sensor followed the walker (pelvis {progress.pelvis_speed:.2f} m/s in view vs "
            f"{progress.relative_speed:.2f} m/s over the stance foot): ground translation rebuilt "
            "from the stance foot"
        )
    sensor = yaw.apply([0.0, -floor.offset, 0.0]) + shift  # the camera origin, moved like the data
    skeleton = motion.skeleton
    if motion.positions is not None:  # position data: keep the rest offsets in the same frame as the data
        offsets = (yaw * level).apply(skeleton.offsets)
        root = nanmedian(walker.positions[:, 0])  # a root never seen (a damaged clip) keeps its rest offset
        offsets[0] = np.where(np.isfinite(root), root, offsets[0])
        skeleton = Skeleton(skeleton.names, skeleton.parents.copy(), offsets, dict(skeleton.end_sites))
    meta = dict(walker.meta)
    meta.update(
        space="walker",
        heading=np.arctan2(headings[:, 0], headings[:, 2]).tolist(),
        floor_normal_camera=floor.normal.tolist(),
        floor_rms_m=floor.rms,
        sensor_position=sensor.tolist(),
        sensor_follows_walker=bool(progress.sensor_follows),
    )
    result = walker.copy(skeleton=skeleton, meta=meta)
    result.warnings.extend(warnings)
    return result
