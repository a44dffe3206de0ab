"""A monocular pose track → a walk: metric scale, Y up, the root's travel, left/right labels, turns, and
warnings a person recording the video can act on (docs/capture.md describes each step).

MediaPipe's "world" landmarks are metric but centred between the hips, in the camera's axes: the walker
never travels. The steps, in order, each small and separate (they are to move onto the motion core's
capture-cleaning pipeline): stretches with the person in view (:func:`_stretches`), image-plane x, y with
the model's depth (:func:`image_plane_world`), one-frame spikes removed (:func:`remove_spikes`), leg labels
made continuous (:func:`leg_label_flips` for jumps, :func:`leg_phase_swaps` for the stride's rhythm), in a
side view the knees and feet the model drew as one where the legs pass drawn apart (:func:`unmerge_legs`), the
legs' depth rebuilt for an oblique walk (:func:`oblique_angle`, :func:`sagittal_depth`), scale from the
person's height, a zero-phase low-pass (:func:`motion.filters.lowpass`), travel rebuilt from the foot point
on the ground (:func:`stance_travel`, the same for a fixed, panning or hand-held camera because the pose
is measured relative to the body; for a side view from a camera that stands still, the travel across the
view is measured on the pelvis itself, :func:`image_across`), the walker frame
(:func:`motion.frames.to_walker_frame`), left/right swapped where the body faces against its travel (the
model often labels the near side "left" whichever way the person walks), turns and the view.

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
from .filters import lowpass, true_runs
from .frames import body_facing, estimate_floor, to_walker_frame
from .motion import INFERRED, NOT_TRACKED, TRACKED, Motion
from .names import MEDIAPIPE_POSE_LANDMARKS, MEDIAPIPE_TO_CANONICAL, landmark_weights
from .signal import find_peaks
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
SPIKE_WINDOW_S = 0.17        # median window of the one-frame spike removal of the image landmarks
SPIKE_MADS = 3.0             # … a landmark this many median absolute deviations off its running median is a spike
SPIKE_LEAST_M = 0.02         # … and this far (smaller jumps are the model's jitter, left to the low-pass)
STRIDE_S = (0.6, 1.6)        # stride durations of walking, searched for the legs' rhythm
RHYTHM_WINDOW_STRIDES = 0.8  # σ (strides) of the averaging that gives the legs' rhythm
LANDMARK_CUTOFF_HZ = 6.0     # zero-phase low-pass of the joints once the legs are labelled (gait's band)
MAX_OBLIQUE_DEG = 60.0       # the walk's angle to the image plane is capped here (front views: depth unknown)
OBLIQUE_WINDOW_S = 1.5       # σ-window over which the walk's angle to the image plane is measured
#: Leg bones (parent, child) that swing in the sagittal plane, parents before children.
_SAGITTAL_BONES = tuple((f"{s}_{a}", f"{s}_{b}") for s in ("left", "right")
                        for a, b in (("hip", "knee"), ("knee", "ankle"), ("ankle", "heel"), ("ankle", "foot_index")))
CROSSING_SHARE = 0.25        # the rhythm is clear of a crossing above this share of its typical size
CROSSING_DEPTH = 0.3         # a crossing of the legs: the feet's separation dips below this share of its typical size
CROSSING_GAP = (0.6, 1.5)    # consecutive crossings this many half strides apart are regular
MIN_REGULAR_CROSSINGS = 4    # crossings in a row, regularly spaced, from which they decide the labels
MERGE_SHANK_SHARE = 0.2      # side view: knees (or ankles) nearer than this share of the shank are drawn as one
#: The joints the model merges where the legs pass (those of the knee angle), each with what moves with it.
_MERGING_PARTS = {"knee": ("knee",), "ankle": ("ankle", "heel", "foot_index")}
SCALE_SMOOTH_S = 0.5         # σ of the smoothing of the image → metres scale
MAX_FOOT_SPEED = 3.0         # m/s relative to the pelvis; faster is a label glitch (clipped)
STANCE_SMOOTH_S = 0.04       # σ of the smoothing of the feet's velocities relative to the pelvis
GROUND_SMOOTH_S = 0.1        # σ of the averaging of the ground speed the stance feet give (a linear filter: keeps the travel)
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
    The ground speed so found is averaged over ``GROUND_SMOOTH_S``: the model's feet glide in double support
    and flick backwards at push-off for a few frames, errors of little net travel that a linear average
    spreads out while keeping the distance walked (on the rendered panning side views the pelvis speed
    came 0.21-0.25 m/s RMS off the walk's instead of 0.28-0.46).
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
    clipped = np.clip(along, -MAX_FOOT_SPEED, MAX_FOOT_SPEED) ** 3
    evidence = clipped.sum(axis=1) / np.maximum(np.abs(clipped).sum(axis=1).mean(), 1e-9)
    if image_speed is not None:  # body heights per second across the view; ~0.6 for a walk seen side on
        evidence = evidence + np.clip(np.nan_to_num(image_speed) * facing[:, 0] / 0.3, -1.0, 1.0)
    along *= _facing_signs(facing, evidence, max(3, int(round(2.0 * fps))))[:, None]
    stance = np.argmin(along, axis=1)
    ground = median_filter(-velocity[np.arange(len(velocity)), stance], size=(max(1, int(0.15 * fps)) | 1, 1),
                           mode="nearest")
    ground = gaussian_filter1d(ground, sigma=max(1.0, GROUND_SMOOTH_S * fps), axis=0, mode="nearest")
    travel = np.cumsum(ground, axis=0) / fps
    return travel - travel[0]


def _facing_signs(facing: np.ndarray, evidence: np.ndarray, window: int) -> np.ndarray:
    """(F,) ±1: whether the body's facing points forwards, from the frames' ``evidence`` (positive: it
    does) averaged over ``window`` frames.

    The average is taken in one orientation: where the facing's heading has turned over (by more than 90°
    from the start, in steps of 180°: the model renamed the legs, or the walker turned with them) the
    evidence is counted with its sign reversed, so that a window across the flip does not cancel itself.
    A sign per frame from the frame's own evidence would let a few frames of bad evidence (the background
    of a panning camera) send the walker backwards; a walker who turns round while the model keeps
    calling the near side "left" changes the sign of the averaged evidence, so both passes go forwards."""
    heading = np.unwrap(np.arctan2(facing[:, 0], facing[:, 2]))
    parity = np.where(np.rint((heading - heading[0]) / np.pi).astype(int) % 2 == 0, 1.0, -1.0)
    averaged = parity * uniform_filter1d(np.nan_to_num(evidence) * parity, window, mode="nearest")
    return np.where(averaged < 0, -1.0, 1.0)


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


def remove_spikes(values: np.ndarray, fps: float, least: float = SPIKE_LEAST_M) -> np.ndarray:
    """(F, ...) ``values`` with one- or two-frame spikes replaced by their running median (a Hampel filter
    along time: a sample more than ``SPIKE_MADS`` scaled median absolute deviations, and more than
    ``least``, off the median of the ``SPIKE_WINDOW_S`` around it). The pose model's landmarks jump for
    single frames where a limb is hidden; a low-pass filter would smear such a jump over the neighbouring
    frames instead of removing it."""
    size = max(3, int(round(SPIKE_WINDOW_S * fps)) | 1)
    shape = (size,) + (1,) * (values.ndim - 1)
    filled = _fill_nan_rows(values.reshape(len(values), -1)).reshape(values.shape)
    running = median_filter(filled, size=shape, mode="nearest")
    deviation = np.abs(filled - running)
    scale = 1.4826 * median_filter(deviation, size=shape, mode="nearest")
    spikes = deviation > np.maximum(SPIKE_MADS * scale, least)
    return np.where(spikes & np.isfinite(values), running, values)


def _fore_aft_separation(world: np.ndarray, landmarks: tuple[str, ...]) -> np.ndarray:
    """(F,) the feet's fore-aft separation, left minus right (knee, ankle, heel, toe averaged; image plane,
    along the separation's principal direction): it changes sign at every crossing of the legs."""
    left = [landmarks.index(f"left_{p}") for p in _LEG_PARTS[1:]]
    right = [landmarks.index(f"right_{p}") for p in _LEG_PARTS[1:]]
    separation = _fill_nan_rows(np.nanmean(world[:, left, :2] - world[:, right, :2], axis=1))
    axis = np.linalg.svd(separation - np.median(separation, axis=0), full_matrices=False)[2][0]
    return separation @ axis


def stride_frequency(fore_aft: np.ndarray, fps: float) -> float:
    """Strides per second: half the strongest frequency of the separation's size |s| (it peaks twice a
    stride whichever leg is ahead, so label swaps do not disturb it), searched over walking's cadences
    (``STRIDE_S``: strides of 0.6–1.6 s)."""
    size = np.abs(fore_aft) - np.abs(fore_aft).mean()
    n = 4 * len(size)   # zero-padded: finer frequency steps
    power = np.abs(np.fft.rfft(size * np.hanning(len(size)), n)) ** 2
    frequency = np.fft.rfftfreq(n, 1.0 / fps)
    band = (frequency >= 2 / STRIDE_S[1]) & (frequency <= 2 / STRIDE_S[0])
    return float(frequency[band][np.argmax(power[band])] / 2) if band.any() else 1.0


def leg_phase_swaps(world: np.ndarray, landmarks: tuple[str, ...], fps: float) -> np.ndarray:
    """(F,) frames whose legs' image-plane coordinates (x, y) belong to the other leg, from the stride's
    rhythm.

    The feet's fore-aft separation swings like a sinusoid at the stride frequency (positive while the left
    foot is ahead). Where the model "bounces" the legs apart at a crossing instead of letting them pass,
    or swaps them for a few frames, the separation has the wrong sign. Its rhythm, demodulated at the
    stride frequency and averaged over about a stride (a complex low-pass: slowly varying amplitude and
    phase follow a changing cadence), is hardly moved by those stretches; a frame whose separation
    disagrees in sign with that rhythm, where the rhythm is clear of the crossing, has its legs exchanged.
    Two passes: the second rhythm is measured on the legs as the first one relabelled them."""
    n = len(world)
    fore_aft = _fore_aft_separation(world, landmarks)
    flips = np.zeros(n, bool)
    if n < 3 or not np.isfinite(fore_aft).all():
        return flips
    frequency = stride_frequency(fore_aft, fps)
    carrier = np.exp(2j * np.pi * frequency * np.arange(n) / fps)
    sigma = max(1.0, RHYTHM_WINDOW_STRIDES * fps / frequency)
    for _ in range(2):
        observed = np.where(flips, -fore_aft, fore_aft)
        baseband = observed / carrier
        smooth = gaussian_filter1d(baseband.real, sigma, mode="nearest") + 1j * gaussian_filter1d(
            baseband.imag, sigma, mode="nearest")
        rhythm = 2 * np.real(smooth * carrier)
        clear = np.abs(rhythm) > CROSSING_SHARE * np.percentile(np.abs(rhythm), 90)
        flips = np.where(clear, np.sign(fore_aft) != np.sign(rhythm), flips)
    return median_filter(flips, size=3, mode="nearest")


def leg_crossing_swaps(world: np.ndarray, landmarks: tuple[str, ...], fps: float) -> np.ndarray:
    """(F,) frames whose legs' image-plane coordinates (x, y) belong to the other leg, from the crossings.

    In a side view the legs cross twice a stride, and the fore-aft separation changes sign at every
    crossing. The pose model often "bounces" the legs instead: the separation dips to zero and comes back
    with the same sign, the leading leg always labelled the same. Where the model bounces at most crossings,
    the stride's rhythm (:func:`leg_phase_swaps`) has no reliable phase to follow, but the crossings are
    still plain: the dips of the separation's size towards zero (below ``CROSSING_DEPTH`` of its typical
    size), half a stride apart. Over a run of at least ``MIN_REGULAR_CROSSINGS`` regularly spaced crossings
    (``CROSSING_GAP`` half strides apart) the sign must alternate from one crossing to the next; the
    labelling that does so and agrees best with the labels as given (weighted by the separation) is kept,
    and frames that disagree with it are exchanged. Elsewhere (turns, stops, front views, whose feet never
    meet in the image) nothing changes."""
    n = len(world)
    flips = np.zeros(n, bool)
    fore_aft = _fore_aft_separation(world, landmarks)
    if n < 3 or not np.isfinite(fore_aft).all():
        return flips
    half = fps / (2 * stride_frequency(fore_aft, fps))
    size = gaussian_filter1d(np.abs(fore_aft), 1.0, mode="nearest")
    typical = np.percentile(size, 90)
    if not typical > 0:
        return flips
    dips = find_peaks(-size, distance=max(1, int(CROSSING_GAP[0] * half)), prominence=CROSSING_DEPTH * typical)
    dips = dips[size[dips] <= CROSSING_DEPTH * typical]
    regular = (np.diff(dips) >= CROSSING_GAP[0] * half) & (np.diff(dips) <= CROSSING_GAP[1] * half)
    for a, b in true_runs(regular):          # gaps a..b-1 regular: crossings dips[a..b]
        if b - a + 1 < MIN_REGULAR_CROSSINGS:
            continue
        start, stop = dips[a], dips[b]
        # half a stride beyond the run's first and last crossings, where no other crossing comes first
        start = max(0, int(start - half), dips[a - 1] if a > 0 else 0)
        stop = min(n, int(stop + half) + 1, dips[b + 1] if b + 1 < len(dips) else n)
        template = np.ones(stop - start)
        for d in dips[a:b + 1]:
            template[d - start:] *= -1
        observed = fore_aft[start:stop]
        template *= 1.0 if np.dot(observed, template) >= 0 else -1.0
        flips[start:stop] = np.sign(observed) * template < 0
    return flips


def label_legs(world: np.ndarray, landmarks: tuple[str, ...], fps: float) -> np.ndarray:
    """``world`` (F, L, 3) with the legs' image-plane x, y exchanged back where the model gave them to the
    other leg, in three passes: jumps (:func:`leg_label_flips`), the stride's rhythm
    (:func:`leg_phase_swaps`), the crossings (:func:`leg_crossing_swaps`)."""
    for find in (lambda w: leg_label_flips(w, landmarks), lambda w: leg_phase_swaps(w, landmarks, fps),
                 lambda w: leg_crossing_swaps(w, landmarks, fps)):
        world = _swap_leg_xy(world, find(world), landmarks)
    return world


def unmerge_legs(world: np.ndarray, landmarks: tuple[str, ...]) -> np.ndarray:
    """``world`` (F, L, 3) of a side view with the knees' and the ankles' image-plane x, y drawn apart again
    where the pose model drew the two legs as one.

    Where one leg passes the other (twice a stride) the model often puts both knees, or both ankles, on
    one point between the two for a quarter of a stride, mostly while the far leg swings behind the
    standing one: the swinging knee then looks 15-22° straighter at its peak and the standing one bent
    (a rendered side view: knee separation 0.02-0.07 shank lengths for 7 frames, in which the walk's knees
    passed once, 0.16-0.41 on either side). Where the knees really pass, their separation goes through
    zero within two or three frames, nearly linearly. So wherever a pair is nearer than ``MERGE_SHANK_SHARE``
    of the shank (median image length, knee to ankle) the pair's mean is kept (the merged point lies
    between the two) and its separation, left minus right as a vector, is interpolated linearly from the
    frames around it where the two are seen apart; a real crossing changes little. A foot moves with its
    ankle. Only merges across which the legs have changed places (the separation's sign flips) are a
    passing: where they come back on the same side the labels disagree or nothing passed (standing,
    turning), and nothing is invented.
    Side views only: on the oblique renders it made the knee curves worse (bench/capture.py, fixed camera:
    7.2° -> 9.0° RMS, held-out set 9.0° -> 12.5°)."""
    out = world.copy()
    knee_to_ankle = [world[:, landmarks.index(f"{s}_ankle"), :2] - world[:, landmarks.index(f"{s}_knee"), :2]
                     for s in ("left", "right")]
    shank = np.nanmedian(np.linalg.norm(knee_to_ankle, axis=-1))
    for part, carried in _MERGING_PARTS.items():
        left, right = landmarks.index(f"left_{part}"), landmarks.index(f"right_{part}")
        separation = world[:, left, :2] - world[:, right, :2]
        size = np.linalg.norm(separation, axis=1)
        apart = size >= MERGE_SHANK_SHARE * shank
        # merged frames with frames seen apart on both sides (at the stretch's ends there is nothing to go by)
        bounded = (np.cumsum(apart) > 0) & (np.cumsum(apart[::-1])[::-1] > 0)
        merged = (size < MERGE_SHANK_SHARE * shank) & bounded
        for start, stop in true_runs(merged):
            if not np.dot(separation[start - 1], separation[stop]) < 0:   # the legs did not change places
                merged[start:stop] = False
        if not merged.any():
            continue
        middle = 0.5 * (world[:, left, :2] + world[:, right, :2])
        separation = _fill_nan_rows(np.where(merged[:, None], np.nan, separation))
        for side, half in (("left", 0.5), ("right", -0.5)):
            moved = middle + half * separation - world[:, landmarks.index(f"{side}_{part}"), :2]
            out[:, [landmarks.index(f"{side}_{p}") for p in carried], :2] += moved[:, None]
    return out


def oblique_angle(world: np.ndarray, model_world: np.ndarray, landmarks: tuple[str, ...], fps: float) -> np.ndarray:
    """(F,) the walk's angle α to the image plane (radians, 0 for a side view, at most ``MAX_OBLIQUE_DEG``)
    from the shoulders' width: the shoulder line is square to the walk, so the image shows its width W
    as W sin α. W is the model's 3-D shoulder width over the stretch (its depth is poor, but its median
    over many frames and body turns is near the true width); the ratio is averaged over
    ``OBLIQUE_WINDOW_S`` (the shoulders swing a little with every step)."""
    left, right = landmarks.index("left_shoulder"), landmarks.index("right_shoulder")
    seen = np.abs(_fill_nan_rows(world[:, left, :1] - world[:, right, :1])[:, 0])
    width = np.nanpercentile(np.linalg.norm(model_world[:, left] - model_world[:, right], axis=1), 90)
    ratio = gaussian_filter1d(seen, max(1.0, OBLIQUE_WINDOW_S * fps / 2), mode="nearest") / max(width, 1e-6)
    return np.arcsin(np.clip(ratio, 0.0, np.sin(np.radians(MAX_OBLIQUE_DEG))))


def sagittal_depth(world: np.ndarray, landmarks: tuple[str, ...], angle: np.ndarray, toward: np.ndarray) -> np.ndarray:
    """``world`` with the legs' depth rebuilt from the image for a walk at ``angle`` (F,) to the image plane:
    a leg bone lies in the sagittal plane, so its depth is its image x times tan α, signed by ``toward``
    (F,) ±1 (+1: a bone's image x grows away from the camera). The model keeps an oblique walk's legs
    nearly flat, as if seen from the side; the hips keep the model's depth."""
    out = world.copy()
    slope = np.tan(angle) * toward
    for parent, child in _SAGITTAL_BONES:
        a, b = landmarks.index(parent), landmarks.index(child)
        out[:, b, 2] = out[:, a, 2] + (world[:, b, 0] - world[:, a, 0]) * slope
    return out


def _depth_sign(track, shift: np.ndarray, stretch: tuple[int, int], fps: float) -> np.ndarray:
    """(frames of the stretch,) ±1: +1 where the walker recedes (the person's image shrinks) while crossing
    the image towards +x, or approaches while crossing towards −x; −1 otherwise."""
    a, b = stretch
    box = person_boxes(track, margin=0.0)[a:b]
    sigma = max(1.0, OBLIQUE_WINDOW_S * fps / 2)
    growth = np.gradient(gaussian_filter1d(np.log(_fill_nan_rows((box[:, 3] - box[:, 1])[:, None])[:, 0]), sigma))
    across = gaussian_filter1d(np.nan_to_num(_image_speed(track, shift, stretch)), sigma)
    return np.where(np.sign(across) * np.sign(growth) > 0, -1.0, 1.0)


def metres_per_pixel(track, stretch: tuple[int, int]) -> np.ndarray:
    """(frames of the stretch,) the model's metres per image pixel at the walker (weak perspective): the
    world landmarks' spread about the mid-hip over the image landmarks' spread, smoothed over
    ``SCALE_SMOOTH_S`` (it changes only as the walker's distance does)."""
    a, b = stretch
    hips = [_landmark(track, "left_hip"), _landmark(track, "right_hip")]
    world = track.world[a:b, :, :2]
    image = track.image[a:b, :, :2]
    spread_world = np.linalg.norm(world - world[:, hips].mean(axis=1, keepdims=True), axis=2).sum(axis=1)
    spread_image = np.linalg.norm(image - image[:, hips].mean(axis=1, keepdims=True), axis=2).sum(axis=1)
    fps = 1.0 / max(float(np.median(np.diff(track.times[a:b]))), 1e-3) if b - a > 1 else 30.0
    return gaussian_filter1d(_fill_nan_rows((spread_world / spread_image)[:, None])[:, 0],
                             sigma=max(1.0, SCALE_SMOOTH_S * fps), mode="nearest")


def image_plane_world(track, stretch: tuple[int, int]) -> np.ndarray:
    """The stretch's world landmarks with x, y taken from the image (weak perspective): the 2-D landmarks
    are what the model sees best, its depth what it guesses. Image offsets from the mid-hip are scaled to
    metres by :func:`metres_per_pixel`; z stays the model's."""
    a, b = stretch
    world = track.world[a:b].copy()
    hips = [_landmark(track, "left_hip"), _landmark(track, "right_hip")]
    image = track.image[a:b, :, :2] - track.image[a:b, hips, :2].mean(axis=1, keepdims=True)
    world[:, :, :2] = image * metres_per_pixel(track, stretch)[:, None, None]
    return world


def image_across(track, stretch: tuple[int, int]) -> np.ndarray:
    """(frames of the stretch,) the mid-hip's position across the scene in model metres, camera x: its
    image offset from the frame's centre times :func:`metres_per_pixel` (X = x·Z/f, so the walker's
    changing distance is allowed for). Only where the camera stands still is this the walker's travel."""
    a, b = stretch
    hips = [_landmark(track, "left_hip"), _landmark(track, "right_hip")]
    offset = track.image[a:b, hips, 0].mean(axis=1) - track.size[0] / 2
    return _fill_nan_rows(offset[:, None])[:, 0] * metres_per_pixel(track, stretch)


def _stretch_motion(track, shift: np.ndarray, stretch: tuple[int, int], scale: float) -> Motion:
    """One stretch as a Motion in the walker frame (uniform rate, metric, travel rebuilt)."""
    a, b = stretch
    times = track.times[a:b]
    rate = 1.0 / max(float(np.median(np.diff(times))), 1e-3) if len(times) > 1 else 30.0
    world = label_legs(remove_spikes(image_plane_world(track, stretch), rate), track.landmarks, rate)
    angle = oblique_angle(world, track.world[a:b], track.landmarks, rate)
    side_on = np.degrees(np.median(angle)) <= 90.0 - VIEW_SIDE_DEG
    if side_on:
        world = unmerge_legs(world, track.landmarks)
    world = sagittal_depth(world, track.landmarks, angle, _depth_sign(track, shift, stretch, rate)) * scale
    visibility = track.image[a:b, :, 2]
    camera_up = world @ np.diag([1.0, -1.0, -1.0])          # x right, y up, z towards the camera
    joints = np.einsum("jl,flk->fjk", _WEIGHTS, camera_up)
    confidence = np.einsum("jl,fl->fj", _WEIGHTS, visibility)
    grid, fps = _uniform_grid(times)
    positions = _resample(times, joints, grid)
    smoothed = lowpass(Motion(_skeleton(positions), fps, positions=positions), LANDMARK_CUTOFF_HZ)
    positions = smoothed.positions   # the skeleton's offsets are then taken from the smoothed joints
    tracking = _tracking(_resample(times, confidence, grid))
    image_speed = _resample(times, _image_speed(track, shift, stretch), grid)
    hip_centred = Motion(_skeleton(positions), fps, positions=positions, tracking=tracking, source=track.source,
                         format="video", meta={"space": "camera", "start_s": float(times[0]),
                                               "filters": smoothed.meta["filters"]})
    floor = estimate_floor(hip_centred)
    travel = stance_travel(hip_centred, floor.normal, image_speed)
    if side_on and _camera_motion(track, shift, stretch) <= CAMERA_MOTION_SHARE:
        travel[:, 0] = _still_camera_across(_resample(times, image_across(track, stretch) * scale, grid), fps)
    camera = hip_centred.copy(positions=positions + travel[:, None, :])
    walker = to_walker_frame(camera, floor)
    walker.meta["camera_axis"] = _camera_axis(camera, walker).tolist()
    return walker


def _still_camera_across(across: np.ndarray, fps: float) -> np.ndarray:
    """(F,) the travel across the view seen by a camera that stands still: the mid-hip's metric position
    across the scene (:func:`image_across`), low-passed like the joints and starting at 0. It measures the
    pelvis itself, where :func:`stance_travel` infers it from the feet (whose landmarks glide and flick at
    push-off: their within-stride speed was off by 0.35-0.44 m/s RMS on the rendered side views from a still
    camera, this by 0.08-0.11). Side views only: obliquely, the across-view part of the travel measured this way does not
    match the depth part the feet give (stride 7.7-10.8 % off → 1.5-15.8 %); and a moving camera's
    background shift is too coarse for it. Elsewhere the feet's travel stays."""
    one = Skeleton(["pelvis"], np.array([-1]), np.zeros((1, 3)))
    path = np.zeros((len(across), 1, 3))
    path[:, 0, 0] = across
    smooth = lowpass(Motion(one, fps, positions=path), LANDMARK_CUTOFF_HZ).positions[:, 0, 0]
    return smooth - smooth[0]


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
