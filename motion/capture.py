"""Capture cleaning: joint positions of one tracked body (a depth sensor, video keypoints) → clean,
position-only Motions in the walker frame, one per usable stretch.

Readers only parse (``motion.formats.kinect``); they hand the arrays to :func:`clean_capture` as a
:class:`RawCapture`. The cleaning is ONE ordered pipeline, :data:`CLEANING_STEPS`, read top to bottom: each
step is a small function from arrays to arrays with the thresholds it uses named beside it, all thresholds
live in :class:`Thresholds` (defaults :data:`THRESHOLDS`, documented there), and warnings travel one way:
a step adds them (and flags) to what it outputs, no step reads them.

The steps (``stage``: recording = the whole take's arrays, segment = each gap-free stretch):

 1. units          (recording) centimetre / millimetre tables → metres, told from the body's size
 2. zero joints    (recording, clean) all-zero joints (how Kinect writes an untracked joint) → NaN, untracked
 3. never tracked  (recording) joints without a single valid position are dropped
 4. skeleton       (recording) joint hierarchy from the names; rest offsets = median bone vectors
 5. time segments  (recording) a frame interval above ``gap_factor`` nominal intervals splits the take
 6. uniform grid   (segment)   irregular timestamps (off by more than ``irregular_tolerance``) resampled
 7. body switches  (segment, clean) frames showing someone else (the pelvis jumping faster than a person
                   moves, the torso length changing) are cut out
 8. leg dropout    (segment, clean) legs out of view / untracked / long inferred / frozen / with a wrong
                   bone length are blanked; stretches longer than ``max_gap_s`` (or at an end) are cut,
                   pieces shorter than ``min_segment_s`` dropped
 9. gap filling    (segment, clean) short gaps (≤ ``max_gap_s``) interpolated
10. walker frame   (segment, walker) floor fitted to the feet, Y up, +Z along the walk; flags a scattered
                   floor (``unreliable_floor``) or an implausible pelvis height (``legs_out_of_view``)
11. back view      (segment, walker) a body facing against its walk (seen from behind, labelled as from the
                   front) gets left and right swapped back

When nothing survives steps 7–8, the longest segment is returned uncut (steps 9–11 still run) with every
warning and "no stretch of frames passed the checks". Flags on each Motion's ``meta["flags"]``:
``zero_joints``, ``body_switch``, ``legs_out_of_view``, ``unreliable_floor``, ``back_view_swapped``.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.interpolate import interp1d
from scipy.ndimage import uniform_filter1d

from .errors import GaitwebError, MotionFormatError
from .filters import column_runs, fill_gaps, gap_frames, true_runs
from .frames import WALKING_SPEED, body_facing, to_walker_frame
from .motion import INFERRED, NOT_TRACKED, TRACKED, Motion
from .names import CANONICAL_JOINTS, canonical_name, normalize
from .signal import all_last, nanmedian, norm_last
from .skeleton import Skeleton


@dataclass(frozen=True)
class Thresholds:
    """Every tuned number of the cleaning, in one place (metres, seconds, shares)."""

    nominal_fps: float = 30.0           # Hz assumed without timestamps (Kinect's rate)
    gap_factor: float = 2.5             # a frame interval above this many nominal intervals splits the take
    irregular_tolerance: float = 0.25   # intervals off by more than this share → resample onto a uniform grid
    max_body_speed: float = 6.0         # m/s; a pelvis moving faster between two frames is another body
    min_jump_m: float = 0.4             # m; … and never a jump below this
    torso_change: float = 0.25          # share; the torso length changing more (half-second medians) = switch
    same_body_speed: float = 2.5        # m/s (+ same_body_slack_m): a piece continuing the walker is reachable
    same_body_slack_m: float = 0.3
    same_body_torso: float = 0.15       # share; … and has a torso within this of the walker's
    leg_bone_tolerance: float = 0.4     # share of the median bone length a leg bone may be off
    max_inferred_s: float = 1.0         # s; a leg joint inferred longer is untrustworthy
    max_gap_s: float = 0.2              # s; shorter bad stretches are interpolated, longer ones cut
    min_segment_s: float = 0.5          # s; shorter pieces left after cutting are dropped
    max_floor_rms_m: float = 0.04       # m; stance feet scattering more about the floor → unreliable_floor
    pelvis_height_m: tuple[float, float] = (0.5, 1.4)   # m above the fitted floor, else legs not seen
    back_view_fraction: float = 0.7     # share of walking frames facing backwards that makes a back view
    confidence_tracked: float = 0.5     # keypoint confidence (video) at or above → tracked
    confidence_inferred: float = 0.2    # … at or above → inferred, below → not tracked


THRESHOLDS = Thresholds()


@dataclass(frozen=True)
class Sensor:
    """Field of view (full angles, degrees) of a depth sensor."""

    horizontal_fov: float
    vertical_fov: float

    def outside_view(self, points: np.ndarray) -> np.ndarray:
        """Mask (``points.shape[:-1]``) of camera-space points outside the field of view (NaN: inside)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            horizontal = np.degrees(np.abs(np.arctan2(points[..., 0], points[..., 2])))
            vertical = np.degrees(np.abs(np.arctan2(points[..., 1], points[..., 2])))
        return (horizontal > self.horizontal_fov / 2) | (vertical > self.vertical_fov / 2)


SENSORS: dict[str, Sensor] = {"kinect-v1": Sensor(57.0, 43.0), "kinect-v2": Sensor(70.6, 60.0)}
LEG_PARTS = ("knee", "ankle", "toe")


@dataclass
class RawCapture:
    """What a capture reader hands to the cleaning (the input contract; see docs and capture-api.md).

    ``positions`` (F, J, 3) float64 in metres (NaN = missing), ``names`` (J) joint names as the source spells
    them (mapped by :func:`motion.names.canonical_name`), ``times`` (F,) seconds, non-decreasing, or None
    (then ``fps`` or the nominal rate), per-joint ``tracking`` (F, J) 0/1/2 or ``confidence`` (F, J) in
    [0, 1] (mapped by the thresholds), ``space`` "camera" (sensor frame) or "world" (Y up), ``sensor``
    ("kinect-v1", "kinect-v2": its field of view is checked; None: told from Kinect joint names; any other
    label, e.g. "video", is kept as the Motions' ``format``)."""

    names: list[str]
    positions: np.ndarray
    times: np.ndarray | None = None
    tracking: np.ndarray | None = None
    confidence: np.ndarray | None = None
    fps: float | None = None
    space: str = "camera"
    sensor: str | None = None
    source: str = "<memory>"
    layout: str = "arrays"
    units_declared: bool = False        # the source states its length unit: do not guess it
    skeleton: Skeleton | None = None    # set by the skeleton step (names then in hierarchy order)
    meta: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    flags: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64)
        if self.positions.ndim != 3 or self.positions.shape[1:] != (len(self.names), 3):
            raise GaitwebError(f"{self.source}: positions must be (frames, {len(self.names)}, 3), "
                               f"got {self.positions.shape}")
        if self.space not in ("camera", "world"):
            raise GaitwebError(f'{self.source}: space must be "camera" or "world", not {self.space!r}')
        if self.tracking is None and self.confidence is not None:
            self.tracking = confidence_to_tracking(np.asarray(self.confidence, dtype=np.float64))


def confidence_to_tracking(confidence: np.ndarray, thresholds: Thresholds = THRESHOLDS) -> np.ndarray:
    """Keypoint confidences (F, J) in [0, 1] → tracking states 2 / 1 / 0 (see :class:`Thresholds`)."""
    return np.where(confidence >= thresholds.confidence_tracked, TRACKED,
                    np.where(confidence >= thresholds.confidence_inferred, INFERRED, NOT_TRACKED)).astype(np.int8)


@dataclass(frozen=True)
class Pieces:
    """What a segment step returns: the pieces it keeps and what it says about the segment (added to every
    piece and to the report; a step adds its own per-piece notes to the pieces themselves)."""

    motions: list[Motion]
    warnings: list[str] = field(default_factory=list)
    flags: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Step:
    """One pipeline step: ``stage`` "recording" (RawCapture → RawCapture, or → segments for the last one)
    or "segment" (Motion → Pieces); ``when`` "always", "clean" or "walker"; ``uses`` the thresholds it
    takes, passed by name."""

    name: str
    stage: str
    when: str
    run: Callable
    uses: tuple[str, ...] = ()
    cuts: bool = False                  # may remove every frame (the runner then falls back, see above)


@dataclass
class CleaningReport:
    """Every warning and flag the steps produced, in pipeline order, with the step that said it."""

    warnings: list[tuple[str, int, str]] = field(default_factory=list)   # (step, time segment, warning)
    flags: set[str] = field(default_factory=set)
    segment_flags: dict[int, set[str]] = field(default_factory=dict)     # time segment → its flags


# ----------------------------------------------------------------------------- skeleton inference
_V2_MARKERS = {
    "spinebase",
    "spinemid",
    "spineshoulder",
    "neck",
    "handtipleft",
    "handtipright",
    "thumbleft",
    "thumbright",
}
_V1_MARKERS = {"hipcenter", "shouldercenter", "hipcentro"}

# Parent of each canonical joint: the first of these the recording has (Kinect v1 hangs the shoulders
# on ShoulderCenter = neck, v2 on SpineShoulder = chest).
_CENTRAL_PARENTS = {
    "spine": ("pelvis",),
    "chest": ("spine", "pelvis"),
    "neck": ("chest", "spine", "pelvis"),
    "head": ("neck", "chest", "spine", "pelvis"),
}
_SIDED_PARENTS = {
    "hip": ("pelvis",),
    "knee": ("{s}_hip", "pelvis"),
    "ankle": ("{s}_knee", "{s}_hip"),
    "toe": ("{s}_ankle", "{s}_knee"),
    "clavicle": ("chest", "neck", "spine"),
    "shoulder": ("{s}_clavicle", "chest", "neck", "spine", "pelvis"),
    "elbow": ("{s}_shoulder",),
    "wrist": ("{s}_elbow", "{s}_shoulder"),
    "hand": ("{s}_wrist", "{s}_elbow"),
    "handtip": ("{s}_hand", "{s}_wrist"),
    "thumb": ("{s}_wrist", "{s}_hand"),
}


def _sensor_of(names: list[str]) -> str:
    normalized = {normalize(n) for n in names}
    if normalized & _V2_MARKERS:
        return "kinect-v2"
    if normalized & _V1_MARKERS:
        return "kinect-v1"
    return "kinect"


def _role(name: str) -> str | None:
    """Canonical name, or ``{side}_handtip`` / ``{side}_thumb`` for the Kinect v2 extras."""
    canonical = canonical_name(name)
    if canonical:
        return canonical
    m = re.fullmatch(r"(handtip|thumb)(left|right)", normalize(name))
    return f"{m[2]}_{m[1]}" if m else None


@lru_cache(maxsize=64)
def _hierarchy(names: tuple[str, ...]) -> tuple[tuple[str, ...], tuple[int, ...]]:
    """Joint order (parents first, independent of the file's column order) and parent indices; once per
    distinct joint list (a sensor's files repeat one; ~25 names' roles and sorts cost ~0.15 ms a read)."""
    roles = {n: _role(n) for n in names}
    order_key = {c: i for i, c in enumerate(CANONICAL_JOINTS)}
    keys = {n: (order_key.get(roles[n] or "", len(order_key)), normalize(n)) for n in names}  # once per name
    by_role: dict[str, str] = {}
    for n in sorted(names, key=lambda n: keys[n][1]):
        if roles[n] and roles[n] not in by_role:
            by_role[roles[n]] = n
    sort_key = keys.__getitem__

    root = by_role.get("pelvis") or min(names, key=sort_key)
    parent_of: dict[str, str] = {}
    for n in names:
        if n == root:
            continue
        role = roles[n]
        candidates: tuple[str, ...] = ()
        if role in _CENTRAL_PARENTS:
            candidates = _CENTRAL_PARENTS[role]
        elif role and "_" in role:
            side, part = role.split("_", 1)
            candidates = tuple(c.format(s=side) for c in _SIDED_PARENTS.get(part, ()))
        parent = next((by_role[c] for c in candidates if c in by_role and by_role[c] != n), root)
        if roles[n] is not None and by_role.get(roles[n]) != n:
            parent = by_role[roles[n]]  # a second spelling of a joint hangs on the first
        parent_of[n] = parent
    children: dict[str, list[str]] = {n: [] for n in names}
    for n, p in parent_of.items():
        children[p].append(n)
    order: list[str] = []
    stack = [root]
    while stack:
        n = stack.pop()
        order.append(n)
        stack.extend(sorted(children[n], key=sort_key, reverse=True))
    index = {n: i for i, n in enumerate(order)}
    return tuple(order), (-1, *(index[parent_of[n]] for n in order[1:]))


def _median_offsets(positions: np.ndarray, parents: np.ndarray, tracking: np.ndarray | None) -> np.ndarray:
    """Rest offsets: median parent→child vectors over frames where both joints are valid (and tracked,
    when states are known and at least 3 such frames exist); the root's is its median position. Every
    joint at once: the valid frames' vectors are kept, the others set NaN, and one sort takes the medians."""
    bones = positions.copy()
    bones[:, 1:] -= positions[:, parents[1:]]
    ok = all_last(np.isfinite(bones))
    if tracking is not None:
        tracked = ok & (tracking == TRACKED)
        tracked[:, 1:] &= tracking[:, parents[1:]] == TRACKED
        use = tracked.sum(axis=0) >= 3
        use[0] = False
        ok[:, use] = tracked[:, use]
    return np.nan_to_num(nanmedian(np.where(ok[..., None], bones, np.nan), axis=0), nan=0.0)


# ----------------------------------------------------------------------------- detectors
def _torso_length(motion: Motion) -> np.ndarray | None:
    sk = motion.skeleton
    top = next((c for c in ("neck", "chest", "head") if sk.has(c)), None)
    if top is None or not sk.has("pelvis"):
        return None
    pos = motion.positions
    return np.linalg.norm(pos[:, sk.canonical[top]] - pos[:, sk.canonical["pelvis"]], axis=1)


def detect_body_switches(motion: Motion, *, max_body_speed: float = THRESHOLDS.max_body_speed,
                         min_jump_m: float = THRESHOLDS.min_jump_m,
                         torso_change: float = THRESHOLDS.torso_change) -> list[tuple[int, str]]:
    """Frames where the tracked body changes to someone else, with the reason: the pelvis jumps farther
    than ``max_body_speed`` allows in one frame (and at least ``min_jump_m``), or the torso length changes
    by more than ``torso_change`` between the half-second before and after."""
    sk = motion.skeleton
    if not sk.has("pelvis"):
        return []
    pelvis = motion.positions[:, sk.canonical["pelvis"]]
    valid = np.flatnonzero(np.isfinite(pelvis).all(axis=1))
    switches: dict[int, str] = {}
    if len(valid) > 1:
        jump = np.linalg.norm(np.diff(pelvis[valid], axis=0), axis=1)
        limit = np.maximum(min_jump_m, max_body_speed * np.diff(valid) / motion.fps)
        for k in np.flatnonzero(jump > limit):
            switches[int(valid[k + 1])] = f"the pelvis jumped {jump[k]:.2f} m in {np.diff(valid)[k]} frame(s)"
    torso = _torso_length(motion)
    window = max(3, int(round(0.5 * motion.fps)))
    if torso is not None and len(torso) >= 2 * window:
        padded = np.concatenate([np.full(window, np.nan), torso, np.full(window, np.nan)])
        medians = nanmedian(sliding_window_view(padded, window), axis=1)  # all-NaN windows: NaN, handled below
        before, after = medians[: len(torso)], medians[window : window + len(torso)]
        with np.errstate(all="ignore"):
            ratio = np.nan_to_num(np.abs(np.log(after / before)))
        ratio[:window] = 0.0
        ratio[len(ratio) - window :] = 0.0
        threshold = np.log1p(torso_change)
        for k in np.flatnonzero(ratio > threshold):
            peak = k + int(np.argmax(ratio[k : k + window]))
            if peak == k and not any(abs(peak - s) < window for s in switches):
                step = _step_position(torso, peak, window)
                switches[step] = f"the torso length changed from {before[peak]:.2f} to {after[peak]:.2f} m"
    return sorted(switches.items())


def _step_position(series: np.ndarray, near: int, window: int) -> int:
    """Frame within ``window`` of ``near`` that best splits ``series`` into two levels (least absolute
    deviation from each side's median), to place a step that windowed medians only locate roughly."""
    lo, hi = max(near - 2 * window, 0), min(near + 2 * window, len(series))
    values = series[lo:hi]
    best, best_cost = near, np.inf
    for cut in range(max(near - window, lo + 2), min(near + window, hi - 2) + 1):
        left, right = values[: cut - lo], values[cut - lo :]
        left, right = left[np.isfinite(left)], right[np.isfinite(right)]
        if len(left) < 2 or len(right) < 2:
            continue
        cost = np.abs(left - np.median(left)).sum() + np.abs(right - np.median(right)).sum()
        if cost < best_cost:
            best, best_cost = cut, cost
    return best


def detect_leg_dropout(motion: Motion, sensor: str | None, *, max_inferred_s: float = THRESHOLDS.max_inferred_s,
                       leg_bone_tolerance: float = THRESHOLDS.leg_bone_tolerance) -> np.ndarray:
    """(F, J) mask of leg joints (knee, ankle, foot) that cannot be trusted: outside the sensor's field of
    view (camera space), missing or not tracked, inferred for longer than ``max_inferred_s``, frozen for 3+ frames,
    or with a bone length off the recording's median by more than ``leg_bone_tolerance``."""
    sk = motion.skeleton
    pos = motion.positions
    bad = np.zeros(pos.shape[:2], bool)
    legs = [sk.canonical[f"{s}_{p}"] for s in ("left", "right") for p in LEG_PARTS if sk.has(f"{s}_{p}")]
    if not legs:
        return bad
    spec = SENSORS.get(sensor or "")
    leg_pos = pos[:, legs]
    if spec is not None and motion.meta.get("space", "camera") == "camera":
        bad[:, legs] |= spec.outside_view(leg_pos)
    bad[:, legs] |= ~all_last(np.isfinite(leg_pos))            # missing (NaN) is not tracked either
    if motion.tracking is not None:
        bad[:, legs] |= motion.tracking[:, legs] == NOT_TRACKED
        column, start, stop = column_runs(motion.tracking[:, legs] == INFERRED)
        long = stop - start > max_inferred_s * motion.fps
        for k, a, b in zip(column[long], start[long], stop[long], strict=True):
            bad[a:b, legs[k]] = True
    same = all_last(np.abs(np.diff(leg_pos, axis=0)) < 1e-7)    # frame f+1 equals frame f
    triple = same[1:] & same[:-1]  # frames f, f+1, f+2 identical
    frozen = np.zeros(leg_pos.shape[:2], bool)
    for shift in range(3):
        frozen[shift : shift + len(triple)] |= triple
    bad[:, legs] |= frozen
    length = norm_last(leg_pos - pos[:, sk.parents[legs]])
    median = nanmedian(length, axis=0)
    usable = np.isfinite(median) & (median > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        bad[:, legs] |= usable & (np.abs(length / median - 1) > leg_bone_tolerance)
    return bad


# ----------------------------------------------------------------------------- segments

def _foreign_frames(motion: Motion, switches: list[tuple[int, str]], same_body: Callable) -> np.ndarray:
    """(F,) mask of the frames that show someone else: the pieces between switches that do not continue
    the body of the longest piece (see ``_same_body``), walking out from it in both directions."""
    F = motion.n_frames
    starts = [0] + [k for k, _ in switches] + [F]
    pieces = list(zip(starts[:-1], starts[1:], strict=True))
    torso = _torso_length(motion)
    pelvis = motion.positions[:, motion.skeleton.canonical["pelvis"]]
    anchor = max(range(len(pieces)), key=lambda i: pieces[i][1] - pieces[i][0])
    kept = {anchor}
    for direction in (1, -1):
        last = anchor
        for i in range(anchor + direction, len(pieces) if direction > 0 else -1, direction):
            if same_body(pieces[last], pieces[i], pelvis, torso, motion.fps):
                kept.add(i)
                last = i
    foreign = np.zeros(F, bool)
    for i, (a, b) in enumerate(pieces):
        foreign[a:b] |= i not in kept
    return foreign


def _same_body(kept: tuple[int, int], other: tuple[int, int], pelvis: np.ndarray, torso: np.ndarray | None,
               fps: float, *, speed: float, slack_m: float, torso_share: float) -> bool:
    """Whether piece ``other`` continues the body of piece ``kept``: similar torso, reachable position."""
    first, second = (kept, other) if kept[0] < other[0] else (other, kept)
    end = pelvis[first[0] : first[1]]
    start = pelvis[second[0] : second[1]]
    end, start = end[np.isfinite(end).all(axis=1)], start[np.isfinite(start).all(axis=1)]
    if not len(end) or not len(start):
        return False
    elapsed = (second[0] - first[1] + 1) / fps
    if np.linalg.norm(start[0] - end[-1]) > speed * elapsed + slack_m:
        return False
    if torso is None:
        return True
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        a, b = np.nanmedian(torso[kept[0] : kept[1]]), np.nanmedian(torso[other[0] : other[1]])
    return bool(np.isfinite(a) and np.isfinite(b) and a > 0 and b > 0 and abs(np.log(b / a)) < np.log1p(torso_share))



def _mirror_permutation(skeleton: Skeleton) -> np.ndarray:
    """Index permutation swapping left and right joints (canonical pairs, then mirrored spellings)."""
    perm = skeleton.mirror_map()
    for c, j in skeleton.canonical.items():
        other = c.replace("left_", "right_") if c.startswith("left_") else c.replace("right_", "left_")
        if other != c and other in skeleton.canonical:
            perm[j] = skeleton.canonical[other]
    return perm


# ----------------------------------------------------------------------------- recording steps
def to_metres(raw: RawCapture) -> RawCapture:
    """Centimetre or millimetre tables → metres, told from the median joint distance to the body centroid
    (about 0.4 in metres): below 3 metres, 3–150 centimetres, above millimetres (not when declared)."""
    if raw.units_declared:
        return raw
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        centre = np.nanmean(raw.positions, axis=1, keepdims=True)
        size = np.nanmedian(norm_last(raw.positions - centre))
    if not np.isfinite(size) or size < 3:
        return raw
    unit, factor = ("cm", 0.01) if size < 150 else ("mm", 0.001)
    return replace(raw, positions=raw.positions * factor, warnings=[
        *raw.warnings, f"coordinates read as {unit} (median joint distance to the body centre {size:.3g}) "
        "and converted to metres"])


def mark_zero_joints(raw: RawCapture) -> RawCapture:
    """All-zero joints (how Kinect writes an untracked joint) become NaN and not tracked."""
    zero = all_last(raw.positions == 0)
    if not zero.any():
        return raw
    positions = raw.positions.copy()
    positions[zero] = np.nan
    tracking = (np.full(zero.shape, TRACKED, dtype=np.int8) if raw.tracking is None else raw.tracking.copy())
    tracking[zero] = NOT_TRACKED
    counts = zero.sum(axis=0)
    listed = ", ".join(f"{raw.names[j]} ({counts[j]})" for j in np.flatnonzero(counts))
    note = f"all-zero joints treated as not tracked in {int(zero.any(axis=1).sum())} frame(s): {listed}"
    return replace(raw, positions=positions, tracking=tracking, warnings=[*raw.warnings, note],
                   flags=[*raw.flags, "zero_joints"])


def drop_never_tracked(raw: RawCapture) -> RawCapture:
    """Joints without one valid position are dropped; a recording without any valid joint is an error."""
    valid = all_last(np.isfinite(raw.positions)).any(axis=0)
    if not valid.any():
        raise MotionFormatError("no joint has a valid position in any frame", raw.source)
    if valid.all():
        return raw
    dropped = [n for n, v in zip(raw.names, valid, strict=True) if not v]
    keep = np.flatnonzero(valid)
    return replace(raw, names=[raw.names[j] for j in keep], positions=raw.positions[:, keep],
                   tracking=None if raw.tracking is None else raw.tracking[:, keep], confidence=None,
                   warnings=[*raw.warnings, f"joints never tracked, dropped: {', '.join(dropped)}"])


def infer_skeleton(raw: RawCapture) -> RawCapture:
    """Joint hierarchy from the names (parents first), the sensor from its joint names when not given,
    rest offsets = median bone vectors over the frames where both joints are tracked."""
    names, parent_indices = _hierarchy(tuple(raw.names))
    order, parents = list(names), np.array(parent_indices)
    perm = [raw.names.index(n) for n in order]
    positions = raw.positions[:, perm]
    tracking = None if raw.tracking is None else raw.tracking[:, perm]
    skeleton = Skeleton(order, parents, _median_offsets(positions, parents, tracking))
    return replace(raw, names=order, positions=positions, tracking=tracking, confidence=None, skeleton=skeleton,
                   sensor=raw.sensor or _sensor_of(raw.names))


def split_time_gaps(raw: RawCapture, *, gap_factor: float, nominal_fps: float) -> list[Motion]:
    """One Motion per gap-free run of frames (a frame interval above ``gap_factor`` nominal intervals is a
    gap); each keeps its raw timestamps in ``meta["timestamps"]`` for the uniform-grid step."""
    notes: list[str] = []
    if raw.times is None or not (np.diff(raw.times) > 0).any():
        fps = float(raw.fps or nominal_fps)
        if raw.times is not None:
            notes.append(f"every frame has the same timestamp: frames assumed at {fps:g} Hz")
        elif raw.fps is None:
            notes.append(f"no timestamps: frames assumed at the sensor's nominal {nominal_fps:g} Hz")
        runs = [(0, len(raw.positions), None)]
    else:
        steps = np.diff(raw.times)
        positive = steps[steps > 0]
        regular = positive[positive <= gap_factor * float(np.median(positive))]
        fps = float(raw.fps or 1.0 / float(np.mean(regular)))
        cuts = np.flatnonzero(steps > gap_factor / fps) + 1
        bounds = np.concatenate([[0], cuts, [len(raw.positions)]])
        if len(cuts):
            notes.append(f"{len(cuts)} time gap(s) (longest {float(steps[cuts - 1].max()):.2f} s) split the "
                         f"recording into {len(cuts) + 1} segments")
        runs = [(int(a), int(b), raw.times[a:b]) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    base = {"sensor": raw.sensor, "layout": raw.layout, "space": raw.space, "n_time_segments": len(runs),
            **{k: v for k, v in raw.meta.items() if k not in ("flags", "space")}}
    return [Motion(raw.skeleton, fps, positions=raw.positions[a:b],
                   tracking=None if raw.tracking is None else raw.tracking[a:b], warnings=[*raw.warnings, *notes],
                   source=raw.source, format=raw.sensor or "kinect",
                   meta=dict(base, time_segment=i, start_s=float(times[0]) if times is not None else 0.0,
                             flags=list(raw.flags), timestamps=times))
            for i, (a, b, times) in enumerate(runs)]


# ----------------------------------------------------------------------------- segment steps
def resample_uniform(motion: Motion, *, irregular_tolerance: float) -> Pieces:
    """Positions on a uniform grid at the segment's rate when its timestamps are irregular (any interval
    off by more than ``irregular_tolerance``); frames repeating a timestamp are dropped."""
    meta = dict(motion.meta)
    times = meta.pop("timestamps", None)
    label = f"segment {meta['time_segment']}: "
    if times is None or len(times) < 2:
        return Pieces([motion.copy(meta=meta)])
    fps = motion.fps
    keep = np.concatenate([[True], np.diff(times) > 0])
    notes = [] if keep.all() else [f"{label}{int((~keep).sum())} frame(s) repeating a timestamp dropped"]
    positions, times = motion.positions[keep], times[keep]
    tracking = None if motion.tracking is None else motion.tracking[keep]
    steps = np.diff(times)
    if len(steps) and not np.all(np.abs(steps * fps - 1) <= irregular_tolerance):
        grid = times[0] + np.arange(int(np.floor((times[-1] - times[0]) * fps + 1e-9)) + 1) / fps
        positions = interp1d(times, positions, axis=0, assume_sorted=True)(np.clip(grid, times[0], times[-1]))
        if tracking is not None:
            nearest = np.clip(np.searchsorted(times, grid), 1, len(times) - 1)
            nearest -= (grid - times[nearest - 1]) < (times[nearest] - grid)
            tracking = tracking[nearest]
        notes.append(f"{label}irregular timestamps resampled onto a uniform {fps:.3g} Hz grid")
    return Pieces([motion.copy(positions=positions, tracking=tracking, meta=meta)], notes)


def _span(a: int, b: int, fps: float, offset: float) -> str:
    return f"frames {a}-{b - 1} ({offset + a / fps:.2f}-{offset + b / fps:.2f} s)"


def _spans(runs: list[tuple[int, int]], fps: float, offset: float) -> str:
    shown = ", ".join(_span(a, b, fps, offset) for a, b in runs[:4])
    return shown + (f", … {len(runs) - 4} more" if len(runs) > 4 else "")


def drop_other_bodies(motion: Motion, *, max_body_speed: float, min_jump_m: float, torso_change: float,
                      same_body_speed: float, same_body_slack_m: float, same_body_torso: float) -> Pieces:
    """Blank the frames that show someone else (see :func:`detect_body_switches`): the pieces between
    switches that do not continue the body of the longest piece; ``meta["foreign"]`` marks them for the
    cut. A switch that continues the same body is only reported."""
    fps, offset = motion.fps, motion.meta.get("start_s", 0.0)
    switches = detect_body_switches(motion, max_body_speed=max_body_speed, min_jump_m=min_jump_m,
                                    torso_change=torso_change)
    foreign = np.zeros(motion.n_frames, bool)
    notes, flags = [], []
    if switches:
        def same_body(*args) -> bool:
            return _same_body(*args, speed=same_body_speed, slack_m=same_body_slack_m, torso_share=same_body_torso)

        foreign = _foreign_frames(motion, switches, same_body)
        shown = "; ".join(f"frame {k} ({offset + k / fps:.2f} s): {reason}" for k, reason in switches[:3])
        more = f"; … {len(switches) - 3} more" if len(switches) > 3 else ""
        dropped = true_runs(foreign)
        if dropped:
            flags.append("body_switch")
            notes.append(f"sensor switched bodies (or lost the walker) {len(switches)} time(s): {shown}{more}")
            notes.append(f"{int(foreign.sum())} frame(s) not continuing the walker's body (another body) "
                         f"dropped: {_spans(dropped, fps, offset)}")
        else:
            notes.append(f"tracking discontinuity {len(switches)} time(s) ({shown}{more}), judged the same "
                         f"person: position continuous and torso length within {100 * same_body_torso:.0f} %")
    positions, tracking = _tracked_copy(motion)
    positions[foreign] = np.nan
    tracking[foreign] = NOT_TRACKED
    return Pieces([motion.copy(positions=positions, tracking=tracking, meta=dict(motion.meta, foreign=foreign))],
                  notes, flags)


def _tracked_copy(motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    tracking = (motion.tracking.copy() if motion.tracking is not None
                else np.full(motion.positions.shape[:2], TRACKED, dtype=np.int8))
    return motion.positions.copy(), tracking


def blank_leg_dropout(motion: Motion, *, max_inferred_s: float, leg_bone_tolerance: float,
                      max_gap_s: float) -> Pieces:
    """Blank the leg joints that cannot be trusted (see :func:`detect_leg_dropout`); ``meta["legs_bad"]``
    marks their frames for the cut. Stretches longer than ``max_gap_s`` are reported and flagged."""
    fps, offset = motion.fps, motion.meta.get("start_s", 0.0)
    foreign = motion.meta.get("foreign", np.zeros(motion.n_frames, bool))
    legs = detect_leg_dropout(motion, motion.meta.get("sensor"), max_inferred_s=max_inferred_s,
                              leg_bone_tolerance=leg_bone_tolerance) & ~foreign[:, None]
    legs_bad = legs.any(axis=1)
    positions, tracking = _tracked_copy(motion)
    positions[legs] = np.nan
    tracking[legs] = NOT_TRACKED
    notes, flags = [], []
    long_runs = [(a, b) for a, b in true_runs(legs_bad) if b - a > gap_frames(max_gap_s, fps)]
    if long_runs:
        flags.append("legs_out_of_view")
        names = sorted({motion.skeleton.names[j] for j in np.flatnonzero(legs.any(axis=0))})
        notes.append(f"legs out of view or untrustworthy ({', '.join(names)}) in {_spans(long_runs, fps, offset)}"
                     "; cut")
    return Pieces([motion.copy(positions=positions, tracking=tracking,
                               meta=dict(motion.meta, legs_bad=legs_bad))], notes, flags)


def cut_bad_stretches(motion: Motion, *, max_gap_s: float, min_segment_s: float) -> Pieces:
    """Cut the segment at other bodies' frames and at blanked legs longer than ``max_gap_s`` (or at an end);
    rejoin pieces across shorter blanks (interpolated by the next step), trim blanked ends, drop pieces
    shorter than ``min_segment_s``."""
    fps, offset, F = motion.fps, motion.meta.get("start_s", 0.0), motion.n_frames
    meta = dict(motion.meta)
    foreign, legs_bad = meta.pop("foreign", np.zeros(F, bool)), meta.pop("legs_bad", np.zeros(F, bool))
    bad = foreign.copy()
    max_frames = gap_frames(max_gap_s, fps)      # the same count the gap filling and the cycle search use
    for a, b in true_runs(legs_bad):
        if b - a > max_frames or a == 0 or b == F:
            bad[a:b] = True
    joined: list[tuple[int, int]] = []
    for a, b in true_runs(~bad):
        if joined and a - joined[-1][1] <= max_frames and not foreign[joined[-1][1]:a].all():
            joined[-1] = (joined[-1][0], b)
        else:
            joined.append((a, b))
    trimmed = []
    for a, b in joined:          # a piece never starts or ends on frames whose legs were blanked
        good = np.flatnonzero(~legs_bad[a:b])
        if len(good):
            trimmed.append((a + int(good[0]), a + int(good[-1]) + 1))
    short = [(a, b) for a, b in trimmed if (b - a) / fps < min_segment_s and (a, b) != (0, F)]
    notes = [f"{len(short)} piece(s) shorter than {min_segment_s:g} s after cleaning dropped: "
             f"{_spans(short, fps, offset)}"] if short else []
    pieces = []
    for a, b in trimmed:
        if (a, b) in short:
            continue
        piece = motion.copy(positions=motion.positions[a:b],
                            tracking=None if motion.tracking is None else motion.tracking[a:b],
                            meta=dict(meta, start_s=offset + a / fps))
        if (a, b) != (0, F):
            piece.warnings.append(f"kept {_span(a, b, fps, offset)} of this segment")
        pieces.append(piece)
    return Pieces(pieces, notes)


def fill_short_gaps(motion: Motion, *, max_gap_s: float) -> Pieces:
    """Interpolate gaps of at most ``max_gap_s`` (:func:`motion.filters.fill_gaps`)."""
    return Pieces([fill_gaps(motion, max_gap_s)])


def move_to_walker_frame(motion: Motion, *, max_floor_rms_m: float, pelvis_height_m: tuple[float, float]) -> Pieces:
    """Camera space → walker frame (:func:`motion.frames.to_walker_frame`), or left in camera space with a
    warning when that is impossible; flags a scattered floor and an implausible pelvis height."""
    if motion.meta.get("space") == "world":
        return Pieces([motion])
    try:
        walker = to_walker_frame(motion)
    except GaitwebError as err:
        return Pieces([motion], [f"left in camera space: {err}"])
    notes, flags = [], []
    if walker.meta["floor_rms_m"] > max_floor_rms_m:
        notes.append(f"the stance feet scatter {100 * walker.meta['floor_rms_m']:.0f} cm about the fitted floor: "
                     "foot tracking is poor and the floor estimate unreliable")
        flags.append("unreliable_floor")
    height = float(nanmedian(walker.pelvis_trajectory()[:, 1]))  # NaN, without a warning, if never seen
    low, high = pelvis_height_m
    if walker.skeleton.has("pelvis") and not low <= height <= high:
        seen = f"implausible pelvis height {height:.2f} m above the fitted floor" if np.isfinite(height) else (
            "the pelvis is never seen")
        notes.append(f"{seen}: the legs are probably not seen")
        flags.append("legs_out_of_view")
    return Pieces([walker], notes, flags)


def undo_back_view(walker: Motion, *, back_view_fraction: float) -> Pieces:
    """Kinect fits its skeleton as if the person faced the sensor: walking away, the labels come out
    mirrored (the body "faces" backwards). When the hip/shoulder facing opposes the walking direction in
    ``back_view_fraction`` of at least a second of walking frames, swap left and right back."""
    if "heading" not in walker.meta:
        return Pieces([walker])
    facing = body_facing(walker, np.array([0.0, 1.0, 0.0]))
    heading = np.asarray(walker.meta["heading"])
    agreement = np.sum(facing * np.stack([np.sin(heading), 0 * heading, np.cos(heading)], axis=1), axis=1)
    pelvis = uniform_filter1d(walker.pelvis_trajectory()[:, [0, 2]], max(3, int(round(walker.fps))), axis=0)
    walking = np.linalg.norm(np.gradient(pelvis, axis=0), axis=1) * walker.fps > WALKING_SPEED
    agreement = agreement[np.isfinite(agreement) & walking]
    if len(agreement) < walker.fps or np.mean(agreement < -0.5) < back_view_fraction:
        return Pieces([walker])
    perm = _mirror_permutation(walker.skeleton)
    positions = walker.positions[:, perm]
    tracking = None if walker.tracking is None else walker.tracking[:, perm]
    sk = walker.skeleton
    skeleton = Skeleton(sk.names, sk.parents.copy(), _median_offsets(positions, sk.parents, tracking))
    fixed = walker.copy(skeleton=skeleton, positions=positions, tracking=tracking)
    return Pieces([fixed], [f"the body faces against the walking direction in {100 * np.mean(agreement < -0.5):.0f} % "
                            "of frames (walking away from the sensor, which labels as if seen from the front): "
                            "left and right swapped back"], ["back_view_swapped"])


# ----------------------------------------------------------------------------- the pipeline
CLEANING_STEPS: tuple[Step, ...] = (
    Step("units", "recording", "always", to_metres),
    Step("zero joints", "recording", "clean", mark_zero_joints),
    Step("never tracked", "recording", "always", drop_never_tracked),
    Step("skeleton", "recording", "always", infer_skeleton),
    Step("time segments", "recording", "always", split_time_gaps, ("gap_factor", "nominal_fps")),
    Step("uniform grid", "segment", "always", resample_uniform, ("irregular_tolerance",)),
    Step("body switches", "segment", "clean", drop_other_bodies,
         ("max_body_speed", "min_jump_m", "torso_change", "same_body_speed", "same_body_slack_m", "same_body_torso"),
         cuts=True),
    Step("leg dropout", "segment", "clean", blank_leg_dropout, ("max_inferred_s", "leg_bone_tolerance", "max_gap_s"),
         cuts=True),
    Step("cut", "segment", "clean", cut_bad_stretches, ("max_gap_s", "min_segment_s"), cuts=True),
    Step("gap filling", "segment", "clean", fill_short_gaps, ("max_gap_s",)),
    Step("walker frame", "segment", "walker", move_to_walker_frame, ("max_floor_rms_m", "pelvis_height_m")),
    Step("back view", "segment", "walker", undo_back_view, ("back_view_fraction",)),
)
"""The cleaning, in order (see the module notes): name, stage, when it runs, the step, its thresholds."""


def clean_capture(raw: RawCapture, *, clean: bool = True, walker_frame: bool = True,
                  thresholds: Thresholds = THRESHOLDS) -> tuple[list[Motion], CleaningReport]:
    """Run :data:`CLEANING_STEPS` on a capture: the usable segments as position-only Motions (``meta``:
    ``sensor``, ``layout``, ``space``, ``flags``, ``start_s``, ``time_segment``, ``segment`` / ``n_segments``)
    and the report of every step. ``clean=False`` runs only the parsing-side steps (no cuts, no gap filling),
    ``walker_frame=False`` leaves the segments in the capture's own space."""
    enabled = {"always"} | ({"clean"} if clean else set()) | ({"walker"} if walker_frame else set())
    report = CleaningReport()
    state: RawCapture | list[Motion] = raw
    before_cuts: list[Motion] | None = None
    for step in CLEANING_STEPS:
        if step.when not in enabled:
            continue
        kwargs = {name: getattr(thresholds, name) for name in step.uses}
        if step.stage == "recording":
            state = step.run(state, **kwargs)
            continue
        if step.cuts and before_cuts is None:
            before_cuts = list(state)
        state = _run_segment_step(step, state, kwargs, report)
        if step.cuts and not state and step is _last_cut(enabled):
            state = [_uncut(before_cuts, report)]
    segments = list(state)
    for i, segment in enumerate(segments):
        segment.meta.update(segment=i, n_segments=len(segments))
    return segments, report


def _run_segment_step(step: Step, segments: list[Motion], kwargs: dict, report: CleaningReport) -> list[Motion]:
    out = []
    for motion in segments:
        result = step.run(motion, **kwargs)
        where = motion.meta.get("time_segment", 0)
        report.warnings.extend((step.name, where, w) for w in result.warnings)
        report.flags.update(result.flags)
        report.segment_flags.setdefault(where, set()).update(result.flags)
        for piece in result.motions:
            inherited = len(motion.warnings)
            piece.warnings[inherited:inherited] = result.warnings
            piece.meta["flags"] = sorted({*motion.meta.get("flags", []), *result.flags})
            out.append(piece)
    return out


def _last_cut(enabled: set[str]) -> Step:
    return [s for s in CLEANING_STEPS if s.cuts and s.when in enabled][-1]


def _uncut(segments: list[Motion], report: CleaningReport) -> Motion:
    """Nothing passed the cutting steps: the longest segment as it was before them, with their warnings."""
    motion = max(segments, key=lambda m: m.n_frames)
    where = motion.meta.get("time_segment", 0)
    cut_steps = {s.name for s in CLEANING_STEPS if s.cuts}
    said = [w for name, segment, w in report.warnings if name in cut_steps and segment == where]
    kept = motion.copy(meta={k: v for k, v in motion.meta.items() if k not in ("foreign", "legs_bad")})
    kept.meta["flags"] = sorted({*kept.meta.get("flags", []), *report.segment_flags.get(where, set())})
    kept.warnings.extend([*said, "no stretch of frames passed the checks above: the longest segment is returned "
                                 "uncut; treat it with care"])
    return kept


# ----------------------------------------------------------------------------- evaluation
STEP_HYSTERESIS_M = 0.1      # the ankles must pass each other by this much for the leading foot to change


def visible_steps(motion: Motion) -> int:
    """Most steps shown in one continuous stretch where both ankles are seen (finite, not marked untracked
    and, for a camera-space recording of a known sensor, inside its field of view): the number of times the
    leading foot changes, with ``STEP_HYSTERESIS_M``, plus one.

    Independent of the event detector and of the cleaning (no pelvis, no walking direction: the ankle
    separation's main axis), it says whether a raw recording (``read_kinect(..., clean=False,
    walker_frame=False)``) shows enough walking for a cycle at all: two strides are four steps."""
    sk = motion.skeleton
    if not sk.has("left_ankle", "right_ankle"):
        return 0
    left, right = sk.require("left_ankle", "right_ankle")
    pos = motion.positions if motion.positions is not None else motion.world_positions()
    separation = pos[:, left] - pos[:, right]
    seen = np.isfinite(separation).all(axis=1)
    if motion.tracking is not None:
        seen &= (motion.tracking[:, [left, right]] != NOT_TRACKED).all(axis=1)
    sensor = SENSORS.get(motion.meta.get("sensor") or "")
    if sensor is not None and motion.meta.get("space") == "camera":
        seen &= ~sensor.outside_view(pos[:, [left, right]]).any(axis=1)
    if seen.sum() < 3:
        return 0
    centred = separation[seen] - separation[seen].mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    along = np.where(seen, separation @ axis, np.nan)
    best = 0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], seen.astype(np.int8), [0]])))
    for start, stop in zip(edges[0::2], edges[1::2], strict=True):
        run = along[start:stop]
        leads = np.sign(run) * (np.abs(run) > STEP_HYSTERESIS_M)
        leads = leads[leads != 0]
        best = max(best, int(np.count_nonzero(np.diff(leads)) + 1) if len(leads) else 0)
    return best
