"""A monocular pose track → a walk: metric scale, Y up, the root's travel, left/right labels, turns, and
warnings a person recording the video can act on (docs/capture.md describes each step).

MediaPipe's "world" landmarks are metric but centred between the hips, in the camera's axes: the walker
never travels. The steps, in order, each small and separate (they are to move onto the motion core's
capture-cleaning pipeline): stretches with the person in view (:func:`_stretches`), image-plane x, y with
the model's depth (:func:`image_plane_world`), leg labels made continuous (:func:`leg_label_flips`), scale
from the person's height, travel rebuilt from the foot point on the ground (:func:`stance_travel`, the same
for a fixed, panning or hand-held camera because the pose is measured relative to the body), the walker
frame (:func:`motion.frames.to_walker_frame`), left/right swapped where the body faces against its travel
(the model often labels the near side "left" whichever way the person walks), turns and the view.

Glossary: F frames, L landmarks (33), J canonical joints; ``track`` is a
:class:`motion.formats.video.PoseTrack`.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.ndimage import gaussian_filter1d, median_filter, uniform_filter1d
from scipy.spatial.transform import Rotation

from .cycles import find_cycles
from .errors import GaitwebError, NotEnoughDataError
from .filters import true_runs
from .frames import body_facing, estimate_floor, to_walker_frame
from .motion import INFERRED, NOT_TRACKED, TRACKED, Motion
from .names import MEDIAPIPE_POSE_LANDMARKS, MEDIAPIPE_TO_CANONICAL, landmark_weights
from .skeleton import Skeleton

MIN_CYCLES = 2              # fewer clean gait cycles than this: too few steps
MIN_STRETCH_S = 1.0          # shorter stretches with a person in view are dropped
TRACKED_CONFIDENCE, INFERRED_CONFIDENCE = 0.5, 0.2   # visibility → tracking state
JUMP_BODY_HEIGHTS = 0.5      # the tracked body moving this many body heights in one frame is another person
SIZE_JUMP = 0.35             # … or its image height changing by this share in one frame
DARK_LUMA = 45.0             # mean luma (0–255) below which the video is too dark
CAMERA_MOTION_SHARE = 0.03   # background shift per second (share of frame width) that counts as moving
EDGE_MARGIN = 0.01           # landmarks within this share of the frame's edge count as leaving it
TURN_DEG = 90.0              # heading change that counts as a turn
TURN_RATE_DEG_S = 45.0       # heading rate above which the walker is turning
VIEW_SIDE_DEG, VIEW_FRONT_DEG = 65.0, 25.0   # angle walk ↔ camera axis above: side, below: front
LEG_SWAP_COST = 0.03        # metres of acceleration an exchanged-legs frame must save
_LEG_PARTS = ("hip", "knee", "ankle", "heel", "foot_index")
SCALE_SMOOTH_S = 0.5         # σ of the smoothing of the image → metres scale
MAX_FOOT_SPEED = 3.0         # m/s relative to the pelvis; faster is a label glitch (clipped)
STANCE_SMOOTH_S = 0.04       # σ of the smoothing of the feet's velocities relative to the pelvis
VIEWS = ("auto", "side", "oblique", "front")
# Without --height the metric scale is the pose model's own: a prior, not a measurement (bench/capture.py:
# 1.57–1.63 m for avatars 1.55–1.88 m tall). A video fixes a scene only up to scale; the one metric it holds
# is time, and the walk's timing does not measure size either (bench/height_rulers.py: cadence and relative
# stride give the leg length worse than a constant). So the capture says so.
UNMEASURED_HEIGHT = ("height not given: the scale is the pose model's typical one ({:.2f} m tall), not measured "
                     "(people 1.55–1.88 m tall came out 1.57–1.63 m); give --height for metric strides and speed")
# Stature from segment lengths (Drillis & Contini's fractions of height H): hip→ankle 0.491 H,
# hip→shoulder 0.288 H, shoulder→ear 0.110 H; the rest (ankle height, ear→vertex) is the remaining 0.111 H.
STATURE_SHARE = 0.491 + 0.288 + 0.110

#: Parent of each canonical joint the video skeleton has.
VIDEO_PARENTS = {
    "pelvis": None, "spine": "pelvis", "chest": "spine", "neck": "chest", "head": "neck",
    **{f"{s}_{part}": f"{s}_{parent}" if parent not in ("pelvis", "chest") else parent
       for s in ("left", "right")
       for part, parent in (("hip", "pelvis"), ("knee", "hip"), ("ankle", "knee"), ("toe", "ankle"),
                            ("shoulder", "chest"), ("elbow", "shoulder"), ("wrist", "elbow"), ("hand", "wrist"))},
}

_NAMES, _WEIGHTS = landmark_weights(MEDIAPIPE_POSE_LANDMARKS, MEDIAPIPE_TO_CANONICAL)


def _landmark(track, name: str) -> int:
    return track.landmarks.index(name)


def stature(world: np.ndarray, track) -> float:
    """Median standing height (m) implied by the landmarks' segment lengths (see ``STATURE_SHARE``)."""
    def length(a: str, b: str) -> np.ndarray:
        return np.linalg.norm(world[:, _landmark(track, a)] - world[:, _landmark(track, b)], axis=1)

    def mid(a: str, b: str) -> np.ndarray:
        return 0.5 * (world[:, _landmark(track, a)] + world[:, _landmark(track, b)])

    legs = [length(f"{s}_hip", f"{s}_knee") + length(f"{s}_knee", f"{s}_ankle") for s in ("left", "right")]
    trunk = np.linalg.norm(mid("left_hip", "right_hip") - mid("left_shoulder", "right_shoulder"), axis=1)
    neck = np.linalg.norm(mid("left_shoulder", "right_shoulder") - mid("left_ear", "right_ear"), axis=1)
    leg = np.nanmedian(np.maximum(*legs))  # the straighter-measured leg: foreshortening only shortens
    return float((leg + np.nanmedian(trunk) + np.nanmedian(neck)) / STATURE_SHARE)


def _jumps(track) -> np.ndarray:
    """(F,) frames where the tracked body jumps (another person taken up, or the walker lost)."""
    pelvis = track.image[:, [_landmark(track, "left_hip"), _landmark(track, "right_hip")], :2].mean(axis=1)
    box = person_boxes(track, margin=0.0)
    size = box[:, 3] - box[:, 1]
    step = np.linalg.norm(np.diff(pelvis, axis=0), axis=1)
    ratio = np.abs(np.log(size[1:] / size[:-1]))
    jump = np.zeros(track.n_frames, bool)
    with np.errstate(invalid="ignore"):
        jump[1:] = (step > JUMP_BODY_HEIGHTS * np.fmax(size[1:], size[:-1])) | (ratio > np.log1p(SIZE_JUMP))
    return jump


def _stretches(track) -> tuple[list[tuple[int, int]], list[str]]:
    """Frame ranges with the person in view and tracked continuously, longest first dropped of nothing."""
    messages = []
    jumps = _jumps(track)
    found = track.found.copy()
    if jumps.any():
        times = ", ".join(f"{track.times[i]:.1f}" for i in np.flatnonzero(jumps)[:5])
        messages.append(f"the tracker jumped to another body (several people in view, or the walker lost) at "
                        f"t = {times} s: the walk is split there; film one person at a time")
    cuts = np.flatnonzero(jumps)
    runs = []
    for a, b in true_runs(found):
        edges = [a, *[c for c in cuts if a < c < b], b]
        runs.extend(zip(edges[:-1], edges[1:], strict=True))
    kept = [(a, b) for a, b in runs if track.times[b - 1] - track.times[a] >= MIN_STRETCH_S]
    if len(kept) < len(runs):
        messages.append(f"{len(runs) - len(kept)} stretch(es) shorter than {MIN_STRETCH_S:g} s with a person in "
                        "view left out")
    return kept, messages


def _uniform_grid(times: np.ndarray) -> tuple[np.ndarray, float]:
    """A uniform time grid over ``times`` at the median frame rate (variable frame rate videos)."""
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 1 / 30
    fps = 1.0 / dt
    n = int(np.floor((times[-1] - times[0]) * fps + 1e-6)) + 1
    return times[0] + np.arange(n) / fps, fps


def _resample(times: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of (F, ...) ``values`` at ``grid`` (vectorized over the trailing axes)."""
    flat = values.reshape(len(values), -1)
    index = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 2)
    span = times[index + 1] - times[index]
    w = np.clip((grid - times[index]) / np.where(span > 0, span, 1.0), 0.0, 1.0)[:, None]
    out = flat[index] * (1 - w) + flat[index + 1] * w
    return out.reshape((len(grid), *values.shape[1:]))


def _tracking(confidence: np.ndarray) -> np.ndarray:
    return np.select([confidence >= TRACKED_CONFIDENCE, confidence >= INFERRED_CONFIDENCE],
                     [TRACKED, INFERRED], NOT_TRACKED).astype(np.int8)


def _skeleton(positions: np.ndarray) -> Skeleton:
    parents = np.array([-1 if VIDEO_PARENTS[n] is None else _NAMES.index(VIDEO_PARENTS[n]) for n in _NAMES])
    offsets = np.zeros((len(_NAMES), 3))
    for j, p in enumerate(parents):
        offsets[j] = np.nanmedian(positions[:, j] - (positions[:, p] if p >= 0 else 0.0), axis=0)
    return Skeleton(list(_NAMES), parents, offsets)


def _swap_backwards_stretches(walker: Motion) -> tuple[Motion, float]:
    """Swap left/right labels where the body faces against its travel (the model's side-view ambiguity);
    returns the motion and the share of frames swapped."""
    heading = np.asarray(walker.meta["heading"])
    travel = np.stack([np.sin(heading), np.zeros_like(heading), np.cos(heading)], axis=1)
    facing = np.nan_to_num(body_facing(walker, np.array([0.0, 1.0, 0.0])))
    agreement = uniform_filter1d(np.einsum("fk,fk->f", facing, travel), max(3, int(round(walker.fps))),
                                 mode="nearest")
    backwards = agreement < 0
    if not backwards.any():
        return walker, 0.0
    perm = walker.skeleton.mirror_map()
    positions = walker.positions.copy()
    positions[backwards] = positions[backwards][:, perm]
    tracking = walker.tracking.copy()
    tracking[backwards] = tracking[backwards][:, perm]
    return walker.copy(positions=positions, tracking=tracking), float(backwards.mean())


def find_turns(heading: np.ndarray, fps: float) -> list[dict]:
    """Turns in a per-frame heading (radians): stretches turning faster than ``TURN_RATE_DEG_S`` whose
    heading changes by more than ``TURN_DEG``; each as {start_s, end_s, degrees}."""
    smooth = gaussian_filter1d(np.unwrap(heading), sigma=max(1.0, 0.25 * fps), mode="nearest")
    rate = np.degrees(np.abs(np.gradient(smooth) * fps))
    turns = []
    pad = int(round(0.5 * fps))  # the turn's slow start and end
    for a, b in true_runs(rate > TURN_RATE_DEG_S):
        change = float(np.degrees(smooth[min(b + pad, len(smooth) - 1)] - smooth[max(a - pad, 0)]))
        if abs(change) >= TURN_DEG:
            turns.append({"start_s": a / fps, "end_s": (b - 1) / fps, "degrees": change})
    return turns


def view_of(walker: Motion) -> tuple[str, float]:
    """The camera's view of the walk: "side", "oblique" or "front", from the median angle between the
    walking direction and the camera's viewing axis (the walker frame keeps the camera's axis in
    ``meta["camera_axis"]``)."""
    axis = np.asarray(walker.meta["camera_axis"])[[0, 2]]
    heading = np.asarray(walker.meta["heading"])
    travel = np.stack([np.sin(heading), np.cos(heading)], axis=1)
    cos = np.abs(travel @ axis) / max(np.linalg.norm(axis), 1e-9)
    angle = float(np.degrees(np.arccos(np.clip(np.median(cos), 0, 1))))
    view = "side" if angle >= VIEW_SIDE_DEG else "front" if angle <= VIEW_FRONT_DEG else "oblique"
    return view, angle


def person_boxes(track, margin: float = 0.15) -> np.ndarray:
    """(F, 4) x0, y0, x1, y1 pixel box around each frame's landmarks, widened by ``margin`` of its size
    (NaN where no person)."""
    xy = track.image[:, :, :2]
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = np.nanmin(xy, axis=1), np.nanmax(xy, axis=1)
    pad = margin * (hi - lo)
    pad[:, 1] += 0.05 * (hi - lo)[:, 1]  # hair above the top landmark
    return np.concatenate([lo - pad, hi + pad], axis=1)


def background_motion(track) -> np.ndarray:
    """(F, 2) background shift from the previous frame in pixels (the walker masked out)."""
    from .formats.video import phase_shifts

    rows, cols = track.thumbnails.shape[1:]
    boxes = person_boxes(track) / np.array([*track.size, *track.size]) * np.array([cols, rows, cols, rows])
    boxes = np.where(np.isfinite(boxes), boxes, -1.0)
    x, y = np.arange(cols)[None, None, :], np.arange(rows)[None, :, None]
    mask = ((x >= boxes[:, 0, None, None]) & (x <= boxes[:, 2, None, None])
            & (y >= boxes[:, 1, None, None]) & (y <= boxes[:, 3, None, None]))
    return phase_shifts(track.thumbnails, mask) * np.array([track.size[0] / cols, track.size[1] / rows])


def _camera_motion(track, shift: np.ndarray, stretch: tuple[int, int]) -> float:
    """Median background motion (share of the frame width per second) over a stretch."""
    a, b = stretch
    speed = np.linalg.norm(shift[a + 1:b], axis=1) / np.maximum(np.diff(track.times[a:b]), 1e-6)
    return float(np.median(speed) / track.size[0]) if len(speed) else 0.0


def _edge_share(track, stretch: tuple[int, int]) -> float:
    """Share of a stretch's frames where a foot or the head is at or beyond the frame's edge."""
    a, b = stretch
    parts = [_landmark(track, n) for n in ("nose", "left_heel", "right_heel", "left_foot_index",
                                           "right_foot_index")]
    xy = track.image[a:b, parts, :2] / np.array(track.size)
    outside = (xy < EDGE_MARGIN) | (xy > 1 - EDGE_MARGIN)
    return float(outside.any(axis=(1, 2)).mean())


def stance_travel(hip_centred: Motion, up: np.ndarray, image_speed: np.ndarray | None = None) -> np.ndarray:
    """(F, 3) ground travel of a hip-centred pose: the pelvis moves opposite to the stance foot's motion
    relative to it. The point on the ground is the foot point (ankle or toe of either foot) moving backwards
    fastest: in stance the contact point (heel, then ball) glides back at walking speed while the rest of
    the foot rolls forwards over it, in swing the foot passes forward at two to three times that speed.
    Forwards is the body's facing, pointed the way the feet swing fast (the skew of their velocity); velocities
    are taken on the floor plane (normal ``up``); one-frame label glitches are removed by a median filter.

    ``image_speed`` (F,), the walker's speed across the scene in the image (body heights per second along
    the image's x, camera motion removed), is stronger evidence of which way is forwards whenever the
    walk crosses the view: it is added to the feet's in body heights per second."""
    fps = hip_centred.fps
    positions = hip_centred.positions
    flat = np.eye(3) - np.outer(up, up)
    pelvis = positions[:, _NAMES.index("pelvis")]
    feet = positions[:, [_NAMES.index(f"{s}_{p}") for s in ("left", "right") for p in ("ankle", "toe")]]
    relative = _fill_nan_rows((feet - pelvis[:, None]).reshape(len(feet), -1)).reshape(feet.shape) @ flat
    velocity = gaussian_filter1d(np.gradient(relative, 1.0 / fps, axis=0), sigma=max(0.5, STANCE_SMOOTH_S * fps),
                                 axis=0, mode="nearest")
    facing = _fill_nan_rows(body_facing(hip_centred, up))
    facing = gaussian_filter1d(facing, sigma=max(1.0, 0.5 * fps), axis=0, mode="nearest")
    facing /= np.maximum(np.linalg.norm(facing, axis=1, keepdims=True), 1e-9)
    along = np.einsum("fsk,fk->fs", velocity, facing)
    # a foot glides back slowly for ~60 % of a stride and swings forwards fast for the rest: the skew of its
    # velocity along the true forwards is positive (clipped, so that a label glitch's spike cannot decide)
    window = max(3, int(round(2.0 * fps)))
    clipped = np.clip(along, -MAX_FOOT_SPEED, MAX_FOOT_SPEED) ** 3
    skew = uniform_filter1d(clipped.sum(axis=1), window, mode="nearest")
    evidence = skew / np.maximum(uniform_filter1d(np.abs(clipped).sum(axis=1), window, mode="nearest"), 1e-9)
    if image_speed is not None:  # body heights per second across the view; ~0.6 for a walk seen side on
        evidence = evidence + np.clip(np.nan_to_num(image_speed) * facing[:, 0] / 0.3, -1.0, 1.0)
    along *= np.where(evidence < 0, -1.0, 1.0)[:, None]
    stance = np.argmin(along, axis=1)
    ground = median_filter(-velocity[np.arange(len(velocity)), stance], size=(max(1, int(0.15 * fps)) | 1, 1),
                           mode="nearest")
    travel = np.cumsum(ground, axis=0) / fps
    return travel - travel[0]


def _fill_nan_rows(values: np.ndarray) -> np.ndarray:
    """(F, D) with rows holding NaN replaced by linear interpolation between valid rows."""
    ok = np.isfinite(values).all(axis=1)
    if ok.all() or not ok.any():
        return values
    frames = np.arange(len(values))
    return np.stack([np.interp(frames, frames[ok], values[ok, k]) for k in range(values.shape[1])], axis=1)


def _image_speed(track, shift: np.ndarray, stretch: tuple[int, int]) -> np.ndarray:
    """(frames of the stretch,) the pelvis's speed across the scene in the image, body heights per second
    along the image's x (background motion removed)."""
    a, b = stretch
    hips = [_landmark(track, "left_hip"), _landmark(track, "right_hip")]
    across = track.image[a:b, hips, 0].mean(axis=1) - np.cumsum(shift[a:b, 0])
    box = person_boxes(track, margin=0.0)[a:b]
    size = np.nanmedian(box[:, 3] - box[:, 1])
    times = track.times[a:b]
    return np.gradient(gaussian_filter1d(_fill_nan_rows(across[:, None])[:, 0], 2.0), times) / max(size, 1.0)


def leg_label_flips(world: np.ndarray, landmarks: tuple[str, ...]) -> np.ndarray:
    """(F,) frames whose legs' image-plane coordinates (x, y) belong to the other leg.

    Where the legs pass each other in a side view the model keeps the near leg near (depth) but often
    "bounces" the two legs apart instead of letting them cross, or swaps them for a few frames: both show
    as accelerations no leg makes. The labelling (as given or exchanged, per frame) that makes the legs'
    paths smoothest overall (least summed acceleration) is found by a Viterbi pass over the pairs of
    consecutive choices, with ``LEG_SWAP_COST`` metres per exchanged frame as the tie-breaker."""
    legs = [(landmarks.index(f"left_{p}"), landmarks.index(f"right_{p}")) for p in _LEG_PARTS[1:]]
    given = np.nan_to_num(np.stack([world[:, [a for a, _ in legs], :2], world[:, [b for _, b in legs], :2]],
                                   axis=1))
    options = np.stack([given, given[:, ::-1]], axis=1)  # (F, choice, leg, part, xy)
    n = len(world)
    if n < 3:
        return np.zeros(n, bool)
    # cost[t, a, b, c]: acceleration at t-1 with choices a, b, c at t-2, t-1, t
    accel = (options[2:, None, None, :] - 2 * options[1:-1, None, :, None] + options[:-2, :, None, None])
    cost = np.linalg.norm(accel, axis=-1).sum(axis=(-1, -2)) + LEG_SWAP_COST * np.arange(2)
    best = np.array([[0.0, LEG_SWAP_COST], [LEG_SWAP_COST, 2 * LEG_SWAP_COST]])  # choices at frames 0, 1
    back = np.zeros((n, 2, 2), np.int8)
    for t in range(2, n):  # best[b, c]: least cost ending with choices b at t-1, c at t
        total = best[:, :, None] + cost[t - 2]
        back[t] = total.argmin(axis=0)
        best = total.min(axis=0)
    flips = np.zeros(n, bool)
    b, c = np.unravel_index(best.argmin(), best.shape)
    flips[-1], flips[-2] = bool(c), bool(b)
    for t in range(n - 1, 1, -1):
        a = back[t, b, c]
        flips[t - 2] = bool(a)
        b, c = a, b
    return flips


def _swap_leg_xy(world: np.ndarray, rows: np.ndarray, landmarks: tuple[str, ...]) -> np.ndarray:
    """``world`` (F, L, 3) with the legs' left/right x, y exchanged on ``rows`` (depth kept)."""
    perm = np.arange(len(landmarks))
    for part in _LEG_PARTS:
        a, b = landmarks.index(f"left_{part}"), landmarks.index(f"right_{part}")
        perm[a], perm[b] = b, a
    out = world.copy()
    out[rows, :, :2] = world[rows][:, perm, :2]
    return out


def image_plane_world(track, stretch: tuple[int, int]) -> np.ndarray:
    """The stretch's world landmarks with x, y taken from the image (weak perspective): the 2-D landmarks
    are what the model sees best, its depth what it guesses. Image offsets from the mid-hip are scaled to
    metres by the ratio of the world landmarks' spread to the image landmarks' spread (per frame,
    smoothed over ``SCALE_SMOOTH_S``); z stays the model's."""
    a, b = stretch
    world = track.world[a:b].copy()
    hips = [_landmark(track, "left_hip"), _landmark(track, "right_hip")]
    image = track.image[a:b, :, :2] - track.image[a:b, hips, :2].mean(axis=1, keepdims=True)
    spread_world = np.linalg.norm(world[:, :, :2] - world[:, hips, :2].mean(axis=1, keepdims=True), axis=2).sum(axis=1)
    spread_image = np.linalg.norm(image, axis=2).sum(axis=1)
    fps = 1.0 / max(float(np.median(np.diff(track.times[a:b]))), 1e-3) if b - a > 1 else 30.0
    metres_per_pixel = gaussian_filter1d(_fill_nan_rows((spread_world / spread_image)[:, None])[:, 0],
                                         sigma=max(1.0, SCALE_SMOOTH_S * fps), mode="nearest")
    world[:, :, :2] = image * metres_per_pixel[:, None, None]
    return world


def _stretch_motion(track, shift: np.ndarray, stretch: tuple[int, int], scale: float) -> Motion:
    """One stretch as a Motion in the walker frame (uniform rate, metric, travel rebuilt)."""
    a, b = stretch
    times = track.times[a:b]
    world = image_plane_world(track, stretch)
    flips = leg_label_flips(world, track.landmarks)
    world = _swap_leg_xy(world, flips, track.landmarks) * scale
    visibility = track.image[a:b, :, 2]
    camera_up = world @ np.diag([1.0, -1.0, -1.0])          # x right, y up, z towards the camera
    joints = np.einsum("jl,flk->fjk", _WEIGHTS, camera_up)
    confidence = np.einsum("jl,fl->fj", _WEIGHTS, visibility)
    grid, fps = _uniform_grid(times)
    positions = _resample(times, joints, grid)
    tracking = _tracking(_resample(times, confidence, grid))
    image_speed = _resample(times, _image_speed(track, shift, stretch), grid)
    hip_centred = Motion(_skeleton(positions), fps, positions=positions, tracking=tracking, source=track.source,
                         format="video", meta={"space": "camera", "start_s": float(times[0])})
    floor = estimate_floor(hip_centred)
    travel = stance_travel(hip_centred, floor.normal, image_speed)
    camera = hip_centred.copy(positions=positions + travel[:, None, :])
    walker = to_walker_frame(camera, floor)
    walker.meta["camera_axis"] = _camera_axis(camera, walker).tolist()
    return walker


def _camera_axis(camera: Motion, walker: Motion) -> np.ndarray:
    """The camera's viewing axis (camera −Z) in the walker frame: the rotation between the two frames is
    the one that turned the skeleton's bone offsets."""
    rotation, _ = Rotation.align_vectors(walker.skeleton.offsets[1:], camera.skeleton.offsets[1:])
    return rotation.apply([0.0, 0.0, -1.0])


def track_to_motions(track, *, height: float | None = None, view: str = "auto") -> list[Motion]:
    """The walk in a pose track: one position-only Motion per stretch with the person in view (walker
    frame, metres, tracking state from the landmarks' visibility), each with ``warnings`` and ``meta``
    (``capture``: height, view, turns, swapped share, camera motion, brightness)."""
    if view not in VIEWS:
        raise GaitwebError(f"view {view!r} must be one of {', '.join(VIEWS)}")
    if height is not None and not 0.5 <= height <= 2.5:
        raise GaitwebError(f"height {height:g} m is not a person's height (0.5–2.5 m)")
    if not track.found.any():
        raise NotEnoughDataError(f"{track.source}: no person found in the video")
    stretches, messages = _stretches(track)
    if not stretches:
        raise NotEnoughDataError(f"{track.source}: the person is in view for less than {MIN_STRETCH_S:g} s at "
                                 "a time; film at least 3 strides")
    messages = [*track.warnings, *messages]
    model_stature = stature(track.world[track.found], track)
    scale = 1.0 if height is None else height / model_stature
    if height is None:
        messages.append(UNMEASURED_HEIGHT.format(model_stature))
    person_height = model_stature * scale
    luma = float(np.median(track.brightness))
    if luma < DARK_LUMA:
        messages.append(f"the video is dark (mean brightness {luma:.0f}/255): film in better light")
    shift = background_motion(track)
    motions = []
    for index, stretch in enumerate(stretches):
        motion = _stretch_motion(track, shift, stretch, scale)
        motion, swapped = _swap_backwards_stretches(motion)
        seen_view, angle = view_of(motion)
        start = float(motion.meta["start_s"])
        turns = [{**t, "start_s": start + t["start_s"], "end_s": start + t["end_s"]}
                 for t in find_turns(np.asarray(motion.meta["heading"]), motion.fps)]
        moving = _camera_motion(track, shift, stretch)
        edge = _edge_share(track, stretch)
        notes = []
        if edge > 0.1:
            notes.append(f"the walker is partly out of the frame in {100 * edge:.0f} % of frames: keep the whole "
                         "body, feet and head, in view")
        if moving > CAMERA_MOTION_SHARE:
            notes.append(f"the camera moves ({100 * moving:.0f} % of the frame width per second): the walk is "
                         "rebuilt from the stance foot, but a fixed camera gives steadier results")
        if view != "auto" and view != seen_view:
            notes.append(f"--view {view} given, but the walk looks like a {seen_view} view "
                         f"({angle:.0f}° from the camera axis)")
        if seen_view == "front" and view in ("auto", "front"):
            notes.append("walking towards or away from the camera: depth is what a single camera sees worst; "
                         "film from the side for the best gait")
        prefix = f"stretch {index + 1}: " if len(stretches) > 1 else ""
        motion.warnings.extend([*messages, *(prefix + n for n in notes)])
        motion.meta.update(
            segment=index, n_segments=len(stretches),
            capture={
                "height_m": person_height, "height_given": height is not None, "model_stature_m": model_stature,
                "view": seen_view if view == "auto" else view, "view_angle_deg": angle, "turns": turns,
                "swapped_share": swapped, "camera_motion": moving, "edge_share": edge, "brightness": luma,
                "confidence": float(np.mean(motion.tracking == TRACKED)),
                "frames": [int(stretch[0]), int(stretch[1])],
            },
        )
        motions.append(motion)
    n_cycles = sum(_cycle_count(m) for m in motions)
    if n_cycles < MIN_CYCLES:
        for motion in motions:
            motion.warnings.append(f"only {n_cycles} clean gait cycle(s) found: film at least {MIN_CYCLES + 1} "
                                   "strides of straight walking (about 5 m) with the whole body in view")
    return motions


def _cycle_count(motion: Motion) -> int:
    """Clean gait cycles of a captured stretch (0 when none can be found)."""
    try:
        return len(find_cycles(motion).cycles)
    except GaitwebError:
        return 0


__all__ = ["VIEWS", "find_turns", "stature", "track_to_motions", "view_of"]
