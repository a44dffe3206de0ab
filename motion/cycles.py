"""Gait events and gait cycles from kinematics (no force plates, no foot markers needed).

Events follow Zeni et al. (2008, Gait & Posture 27:710): along the walking direction, the foot relative
to the pelvis is farthest forward at heel strike and farthest back at toe-off. The ankle stands in for the
heel and the toe (ball; the ankle when a skeleton has none) for the toe marker. The signals are low-passed
(zero phase) first and every extremum is refined below a frame by parabolic interpolation: at 30 Hz one
frame is 3 % of a cycle. The walking direction is taken per frame from the smoothed pelvis velocity, so
curved walks work; where the pelvis hardly moves (standing, a treadmill, a sensor that follows the walker)
the body's facing (hip and shoulder lines) is used instead, pointed the way the feet swing (a foot moves
forward fast in swing and back slowly in stance).

A gait cycle runs from a toe-off to the next toe-off of the same foot, as Narang et al. (2017) define it.
:func:`find_cycles` keeps a cycle only when it is a full, clean stride and says why it left out the others:
standing (progression speed below ``STANDING_SPEED``), turning (heading change above ``MAX_TURN_DEG``), gaps
(untracked or missing foot or pelvis for longer than ``MAX_GAP_S``), an implausible duration (outside
``MIN_CYCLE_S``–``MAX_CYCLE_S``), or events that do not alternate (not exactly one heel strike of that foot,
and one toe-off and heel strike of the other, in between).

Detectors take Motions and return events; they never read files.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from .errors import GaitwebError, MissingJointsError, NotEnoughDataError
from .filters import gap_frames
from .motion import NOT_TRACKED, Motion
from .signal import all_last, butter2_lowpass_filtfilt, find_peaks, moving_average, percentiles

HEEL_STRIKE, TOE_OFF = "heel_strike", "toe_off"
FEET = ("left", "right")

EVENT_CUTOFF_HZ = 6.0        # low-pass of the foot-minus-pelvis signals
HEADING_CUTOFF_HZ = 0.5      # low-pass of the pelvis path for the walking direction (below stride rate)
STANDING_SPEED = 0.2         # m/s; slower cycles count as standing
MIN_CYCLE_S, MAX_CYCLE_S = 0.6, 2.2
MAX_TURN_DEG = 45.0          # heading change within one cycle above which it counts as turning
MAX_IRREGULARITY = 0.3       # a stride this much shorter or longer than the walk's median is suspect
MAX_GAP_S = 0.2              # longer untracked stretches are gaps (shorter ones are bridged)
MIN_PROMINENCE_M = 0.05      # least foot excursion that counts as a step
PROMINENCE_SHARE = 0.25      # … or this share of the walk's typical excursion, whichever is larger


@dataclass(frozen=True)
class GaitEvent:
    """A heel strike or toe-off of one foot, at a fractional frame (``time`` = frame / fps, seconds)."""

    foot: str
    kind: str
    frame: float
    time: float


@dataclass(frozen=True)
class GaitCycle:
    """One stride of ``foot``: toe-off at ``start_frame`` to its next toe-off at ``end_frame`` (fractional
    frames of the motion it was found in), with every event of both feet in between (ends included)."""

    foot: str
    start_frame: float
    end_frame: float
    fps: float
    events: tuple[GaitEvent, ...] = ()

    @property
    def start_s(self) -> float:
        return self.start_frame / self.fps

    @property
    def end_s(self) -> float:
        return self.end_frame / self.fps

    @property
    def duration_s(self) -> float:
        return (self.end_frame - self.start_frame) / self.fps

    @property
    def start_index(self) -> int:
        """First whole frame of the cycle's span (``motion[c.start_index : c.end_index + 1]`` covers it)."""
        return int(np.floor(self.start_frame))

    @property
    def end_index(self) -> int:
        """Last whole frame of the cycle's span."""
        return int(np.ceil(self.end_frame))

    def phase_of(self, event: GaitEvent) -> float:
        """Where ``event`` falls in the cycle, 0 at the start toe-off, 1 at the end toe-off."""
        return (event.frame - self.start_frame) / (self.end_frame - self.start_frame)

    def as_dict(self) -> dict:
        return {"foot": self.foot, "start_frame": self.start_frame, "end_frame": self.end_frame,
                "start_s": self.start_s, "duration_s": self.duration_s,
                "events": [{"foot": e.foot, "kind": e.kind, "frame": e.frame, "time": e.time} for e in self.events]}


@dataclass
class CycleSearch:
    """Everything :func:`find_cycles` saw: the events, the kept cycles and the left-out candidates
    (``rejected``: foot, start frame, end frame, reason)."""

    events: list[GaitEvent]
    cycles: list[GaitCycle]
    rejected: list[tuple[str, float, float, str]] = field(default_factory=list)

    def rejection_counts(self) -> dict[str, int]:
        return dict(Counter(reason.split(" (")[0] for _, _, _, reason in self.rejected))


# ----------------------------------------------------------------------------- signals
def _smooth(values: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass along axis 0; clips shorter than the filter's padding
    are filtered with the padding cut to the clip, a cutoff above Nyquist leaves the data as it is."""
    nyquist = fps / 2
    if cutoff_hz >= 0.95 * nyquist or len(values) < 4:
        return values.copy()
    return butter2_lowpass_filtfilt(values, cutoff_hz / nyquist, padlen=min(9, len(values) - 1))


def _bridge(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``values`` (F, ...) with invalid frames linearly interpolated from valid ones (edges held)."""
    if valid.all() or not valid.any():
        return values.copy()
    frames = np.arange(len(values))
    flat = values.reshape(len(values), -1)
    good = np.flatnonzero(valid)
    return np.stack([np.interp(frames, good, flat[good, k]) for k in range(flat.shape[1])],
                    axis=1).reshape(values.shape)


@dataclass
class _Signals:
    """Per-frame series the detector works on (walker-frame conventions: Y up)."""

    fps: float
    valid: dict[str, np.ndarray]        # foot → (F,) frames where that foot and the pelvis are usable
    heel: dict[str, np.ndarray]         # foot → (F,) low-passed (ankle − pelvis) · direction, metres
    toe: dict[str, np.ndarray]          # foot → (F,) low-passed (toe − pelvis) · direction, metres
    heading: np.ndarray                 # (F,) unwrapped walking direction, radians about +Y from +Z
    pelvis: np.ndarray                  # (F, 3) bridged pelvis path


def _joint_index(motion: Motion, foot: str) -> tuple[int, int]:
    sk = motion.skeleton
    ankle = sk.require(f"{foot}_ankle", context="gait events")[0]
    toe = sk.canonical.get(f"{foot}_toe", ankle)
    return ankle, toe


def _usable(motion: Motion, joints: list[int]) -> np.ndarray:
    """(F,) frames where all ``joints`` have finite positions and are not marked untracked."""
    pos = motion.world_positions()[:, joints]
    ok = all_last(np.isfinite(pos)).all(axis=1)
    if motion.tracking is not None:
        ok &= (motion.tracking[:, joints] != NOT_TRACKED).all(axis=1)
    return ok


def _short_gaps_bridged(valid: np.ndarray, max_frames: int) -> np.ndarray:
    """``valid`` with invalid runs of at most ``max_frames`` frames (not touching the ends) set valid."""
    out = valid.copy()
    edges = np.flatnonzero(np.diff(np.concatenate([[1], valid.astype(np.int8), [1]])))
    for start, stop in zip(edges[0::2], edges[1::2], strict=True):
        if stop - start <= max_frames and start > 0 and stop < len(valid):
            out[start:stop] = True
    return out


def _pelvis_index(motion: Motion) -> list[int]:
    sk = motion.skeleton
    if sk.has("pelvis"):
        return [sk.canonical["pelvis"]]
    if sk.has("left_hip", "right_hip"):
        return sk.require("left_hip", "right_hip")
    raise MissingJointsError(["pelvis"], "gait events")


def _facing(motion: Motion) -> np.ndarray:
    """(F, 3) horizontal unit normal of the hip (and shoulder) lines, (left − right) × up; NaN if unknown."""
    sk = motion.skeleton
    pos = motion.world_positions()
    across = np.zeros((motion.n_frames, 3))
    for part in ("hip", "shoulder"):
        if sk.has(f"left_{part}", f"right_{part}"):
            left, right = sk.require(f"left_{part}", f"right_{part}")
            across += np.nan_to_num(pos[:, left] - pos[:, right])
    facing = np.cross(across, [0.0, 1.0, 0.0])
    facing[:, 1] = 0.0
    norm = np.linalg.norm(facing, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 1e-6, facing / norm, np.nan)


def _signals(motion: Motion, cutoff_hz: float) -> _Signals:
    if motion.n_frames < 4:
        raise NotEnoughDataError(f"{motion.source or 'motion'}: {motion.n_frames} frame(s) are too few for "
                                 "gait events")
    fps = motion.fps
    pos = motion.world_positions()
    pelvis_joints = _pelvis_index(motion)
    feet = {foot: _joint_index(motion, foot) for foot in FEET}
    max_gap = gap_frames(MAX_GAP_S, fps)
    pelvis_ok = _usable(motion, pelvis_joints)
    if not pelvis_ok.any():
        raise NotEnoughDataError(f"{motion.source or 'motion'}: the pelvis is never tracked")
    pelvis = _bridge(pos[:, pelvis_joints].mean(axis=1), pelvis_ok)
    flat = _smooth(pelvis, fps, HEADING_CUTOFF_HZ)
    velocity = np.gradient(flat, 1.0 / fps, axis=0)
    velocity[:, 1] = 0.0
    speed = np.linalg.norm(velocity, axis=1)
    raw_valid = {foot: pelvis_ok & _usable(motion, list(joints)) for foot, joints in feet.items()}
    bridged = {foot: {k: _bridge(pos[:, j], raw_valid[foot]) for k, j in zip(("ankle", "toe"), joints, strict=True)}
               for foot, joints in feet.items()}
    direction = _directions(motion, velocity, speed, pelvis, bridged)
    heading = np.unwrap(np.arctan2(direction[:, 0], direction[:, 2]))
    # the four foot signals (heel, toe of each foot) as the columns of one filter call
    along = np.stack([np.einsum("fk,fk->f", bridged[foot][part] - pelvis, direction)
                      for foot in FEET for part in ("ankle", "toe")], axis=1)
    smooth = _smooth(along, fps, cutoff_hz)
    heel = {foot: smooth[:, 2 * i] for i, foot in enumerate(FEET)}
    toe = {foot: smooth[:, 2 * i + 1] for i, foot in enumerate(FEET)}
    valid = {foot: _short_gaps_bridged(v, max_gap) for foot, v in raw_valid.items()}
    return _Signals(fps=fps, valid=valid, heel=heel, toe=toe, heading=heading, pelvis=pelvis)


def _directions(motion: Motion, velocity: np.ndarray, speed: np.ndarray, pelvis: np.ndarray,
                feet: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
    """(F, 3) unit horizontal walking direction per frame (see the module notes)."""
    fps = motion.fps
    moving = speed >= STANDING_SPEED
    with np.errstate(invalid="ignore", divide="ignore"):
        from_velocity = velocity / speed[:, None]
    if moving.all():
        return from_velocity
    raw_facing = _facing(motion)
    known = np.isfinite(raw_facing).all(axis=1)
    if not known.any():
        if moving.any():
            return _bridge(from_velocity, moving)
        raise NotEnoughDataError(f"{motion.source or 'motion'}: cannot tell the walking direction (the pelvis "
                                 "does not move and the hip/shoulder lines are missing)")
    facing = _smooth(_bridge(np.nan_to_num(raw_facing), known), fps, HEADING_CUTOFF_HZ)
    facing[:, 1] = 0.0
    facing /= np.maximum(np.linalg.norm(facing, axis=1, keepdims=True), 1e-12)
    # point the facing the way the feet swing: forward swing is faster than the backward stance glide
    swing = np.zeros(motion.n_frames)
    for foot in FEET:
        along = np.einsum("fk,fk->f", feet[foot]["ankle"] - pelvis, facing)
        swing += np.gradient(_smooth(along, fps, EVENT_CUTOFF_HZ), 1.0 / fps) ** 3
    sign = np.sign(moving_average(swing, max(3, int(round(2.0 * fps)))))
    facing *= np.where(sign == 0, 1.0, sign)[:, None]
    return np.where(moving[:, None], from_velocity, facing)


def _peaks(signal: np.ndarray, valid: np.ndarray, fps: float, spread: float) -> np.ndarray:
    """Sub-frame positions of the maxima of ``signal`` that stand out as steps (valid frames only; ``spread``:
    the signal's 5–95 % range over them)."""
    prominence = max(MIN_PROMINENCE_M, PROMINENCE_SHARE * spread)
    index = find_peaks(signal, prominence=prominence, distance=max(1, int(0.5 * MIN_CYCLE_S * fps)))
    index = index[(index > 0) & (index < len(signal) - 1)]
    index = index[valid[index - 1] & valid[index] & valid[index + 1]]
    before, at, after = signal[index - 1], signal[index], signal[index + 1]
    curvature = before - 2 * at + after
    with np.errstate(invalid="ignore", divide="ignore"):
        offset = np.where(curvature < 0, 0.5 * (before - after) / curvature, 0.0)
    return index + np.clip(offset, -0.5, 0.5)


def _events_from(signals: _Signals) -> list[GaitEvent]:
    events = []
    for foot in FEET:
        valid = signals.valid[foot]
        if valid.sum() < 3:
            continue
        series = {HEEL_STRIKE: signals.heel[foot], TOE_OFF: -signals.toe[foot]}
        high, low = percentiles(np.stack(list(series.values()))[:, valid], [95, 5])  # one call, both
        for (kind, signal), spread in zip(series.items(), high - low, strict=True):
            frames = _peaks(signal, valid, signals.fps, spread)
            events.extend(GaitEvent(foot, kind, float(f), float(f / signals.fps)) for f in frames)
    return sorted(events, key=lambda e: e.frame)


def detect_events(motion: Motion, *, cutoff_hz: float = EVENT_CUTOFF_HZ) -> list[GaitEvent]:
    """Heel strikes and toe-offs of both feet, sorted by time (Zeni's method; see the module notes)."""
    return _events_from(_signals(motion, cutoff_hz))


# ----------------------------------------------------------------------------- cycles
def _between(events: list[GaitEvent], frames: np.ndarray, a: GaitEvent, b: GaitEvent) -> list[GaitEvent]:
    """The events (sorted by frame, at ``frames``) from ``a`` to ``b``, both included."""
    return events[int(np.searchsorted(frames, a.frame, "left")):int(np.searchsorted(frames, b.frame, "right"))]


def _check(signals: _Signals, span: list[GaitEvent], foot: str, a: GaitEvent, b: GaitEvent) -> str | None:
    """Why the candidate cycle a → b of ``foot`` (``span``: the events from a to b) is not a clean stride,
    or None when it is."""
    fps = signals.fps
    duration = (b.frame - a.frame) / fps
    if not MIN_CYCLE_S <= duration <= MAX_CYCLE_S:
        return f"implausible duration ({duration:.2f} s)"
    lo, hi = int(np.floor(a.frame)), int(np.ceil(b.frame)) + 1
    other = FEET[1 - FEET.index(foot)]
    if not signals.valid[foot][lo:hi].all():
        return "gap (foot or pelvis not tracked)"
    inside = [e for e in span if a.frame < e.frame < b.frame]
    strikes = [e for e in inside if e.foot == foot and e.kind == HEEL_STRIKE]
    if len(strikes) != 1:
        return f"events do not alternate ({len(strikes)} heel strikes of the {foot} foot)"
    if signals.valid[other][lo:hi].all():
        contra = {kind: [e for e in inside if e.foot == other and e.kind == kind] for kind in (TOE_OFF, HEEL_STRIKE)}
        for kind, found in contra.items():
            if len(found) != 1:
                return f"events do not alternate ({len(found)} {kind.replace('_', ' ')}s of the {other} foot)"
        if not strikes[0].frame < contra[TOE_OFF][0].frame < contra[HEEL_STRIKE][0].frame:
            return f"events out of order (the {other} toe-off must fall between the two heel strikes)"
    turn = np.degrees(np.ptp(signals.heading[lo:hi]))
    if turn > MAX_TURN_DEG:
        return f"turning ({turn:.0f}° within the cycle)"
    pelvis_speed = np.linalg.norm(np.diff(signals.pelvis[[lo, hi - 1]][:, [0, 2]], axis=0)) / duration
    strike = strikes[0]
    stance_s = (b.frame - strike.frame) / fps
    glide = _value_at(signals.heel[foot], strike.frame) - _value_at(signals.heel[foot], b.frame)
    foot_speed = glide / stance_s if stance_s > 0 else 0.0
    progression = max(float(pelvis_speed), float(foot_speed))
    if progression < STANDING_SPEED:
        return f"standing ({progression:.2f} m/s)"
    return None


def _value_at(series: np.ndarray, frame: float) -> float:
    return float(np.interp(frame, np.arange(len(series)), series))


def find_cycles(motion: Motion, *, foot: str | None = None, cutoff_hz: float = EVENT_CUTOFF_HZ) -> CycleSearch:
    """Events, clean gait cycles (toe-off to toe-off of one foot; both feet unless ``foot``) and the
    candidates left out with their reason."""
    if foot is not None and foot not in FEET:
        raise GaitwebError(f"foot must be 'left' or 'right', not {foot!r}")
    signals = _signals(motion, cutoff_hz)
    events = _events_from(signals)
    frames = np.array([e.frame for e in events])
    kept, rejected = [], []
    for side in [foot] if foot else FEET:
        toe_offs = [e for e in events if e.foot == side and e.kind == TOE_OFF]
        for a, b in zip(toe_offs, toe_offs[1:], strict=False):
            span = _between(events, frames, a, b)
            reason = _check(signals, span, side, a, b)
            if reason is None:
                kept.append(GaitCycle(side, a.frame, b.frame, motion.fps, tuple(span)))
            else:
                rejected.append((side, a.frame, b.frame, reason))
    kept, irregular = _regular(kept)
    rejected.extend(irregular)
    kept.sort(key=lambda c: c.start_frame)
    return CycleSearch(events=events, cycles=kept, rejected=rejected)


def _regular(found: list[GaitCycle]) -> tuple[list[GaitCycle], list[tuple[str, float, float, str]]]:
    """Cycles whose duration is within ``MAX_IRREGULARITY`` of the walk's median (when there are at least
    three to judge by), and the others as rejections: one spurious event makes a stride far off."""
    if len(found) < 3:
        return found, []
    median = float(np.median([c.duration_s for c in found]))
    kept, rejected = [], []
    for c in found:
        if abs(c.duration_s / median - 1) <= MAX_IRREGULARITY:
            kept.append(c)
        else:
            rejected.append((c.foot, c.start_frame, c.end_frame,
                             f"irregular stride ({c.duration_s:.2f} s against a median of {median:.2f} s)"))
    return kept, rejected


def cycles(motion: Motion, *, foot: str | None = None) -> list[GaitCycle]:
    """Every clean gait cycle (toe-off to next toe-off of the same foot) of ``motion``, by start time;
    standing, turning, gaps and implausible strides are left out (see :func:`find_cycles`)."""
    return find_cycles(motion, foot=foot).cycles


# ----------------------------------------------------------------------------- normalization
def normalize_cycle(motion: Motion, cycle: GaitCycle, n_samples: int = 100) -> Motion:
    """The cycle resampled at ``n_samples`` uniform phases (0, 1/n, …, (n−1)/n; the end toe-off is the next
    cycle's phase 0): slerp for rotations, linear for positions. ``fps`` becomes n / duration, so the
    clip keeps its real duration; ``meta`` gains ``cycle_duration_s``, ``cycle_foot``, ``cycle_start_s``
    and ``cycle_events`` (phase of each event)."""
    if n_samples < 2:
        raise GaitwebError(f"a normalized cycle needs at least 2 samples, not {n_samples}")
    if not 0 <= cycle.start_frame < cycle.end_frame <= motion.n_frames - 1:
        raise GaitwebError(f"cycle frames {cycle.start_frame:.2f}–{cycle.end_frame:.2f} are outside the motion "
                           f"(0–{motion.n_frames - 1})")
    at = cycle.start_frame + np.arange(n_samples) / n_samples * (cycle.end_frame - cycle.start_frame)
    lower = np.minimum(np.floor(at).astype(int), motion.n_frames - 2)
    weight = at - lower

    def lerp(values: np.ndarray | None) -> np.ndarray | None:
        if values is None:
            return None
        w = weight.reshape((-1,) + (1,) * (values.ndim - 1))
        return values[lower] * (1 - w) + values[lower + 1] * w

    tracking = None if motion.tracking is None else motion.tracking[np.rint(at).astype(int)]
    meta = dict(motion.meta, cycle_duration_s=cycle.duration_s, cycle_foot=cycle.foot, cycle_start_s=cycle.start_s,
                cycle_events=[{"foot": e.foot, "kind": e.kind, "phase": cycle.phase_of(e)} for e in cycle.events])
    fps = n_samples / cycle.duration_s
    if motion.rotations is None:
        return motion.copy(fps=fps, positions=lerp(motion.positions), tracking=tracking, meta=meta)
    rotations = _slerp_frames(motion.rotations, lower, weight)
    return motion.copy(fps=fps, rotations=rotations, root_positions=lerp(motion.root_positions),
                       local_translations=lerp(motion.local_translations), tracking=tracking, meta=meta)


def _slerp_frames(rotations: np.ndarray, lower: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Quaternions (S, J, 4) slerped between frames ``lower`` and ``lower + 1`` by ``weight`` (S,)."""
    from scipy.spatial.transform import Rotation

    n, joints = len(lower), rotations.shape[1]
    r0 = Rotation.from_quat(rotations[lower].reshape(-1, 4))
    r1 = Rotation.from_quat(rotations[lower + 1].reshape(-1, 4))
    step = (r0.inv() * r1).as_rotvec() * np.repeat(weight, joints)[:, None]
    return (r0 * Rotation.from_rotvec(step)).as_quat().reshape(n, joints, 4)


# ----------------------------------------------------------------------------- recordings
@dataclass(frozen=True)
class SegmentCycles:
    """One segment of a recording with what :func:`find_cycles` found in it (``search`` is None and
    ``note`` says why when the segment could not be searched: too short, joints missing, standing)."""

    index: int
    motion: Motion
    search: CycleSearch | None
    note: str | None = None

    def cycles(self, foot: str | None = None) -> list[GaitCycle]:
        """The segment's clean cycles (of ``foot``, or both feet), by start frame."""
        found = self.search.cycles if self.search is not None else []
        return [c for c in found if foot is None or c.foot == foot]


@dataclass(frozen=True)
class RecordingCycles:
    """The gait cycles of every segment of one recording (a Kinect take split by time gaps or cuts)."""

    source: str
    segments: tuple[SegmentCycles, ...]

    @property
    def usable(self) -> tuple[SegmentCycles, ...]:
        """The segments with at least one clean cycle."""
        return tuple(s for s in self.segments if s.cycles())

    @property
    def notes(self) -> list[str]:
        """Why each segment without a cycle has none (one line each)."""
        many = len(self.segments) > 1
        notes = []
        for s in self.segments:
            if s.cycles():
                continue
            why = s.note or _no_cycle_reason(s.search)
            notes.append(f"segment {s.index}: {why}" if many else why)
        return notes

    def count(self, foot: str | None = None) -> int:
        """Clean cycles (of ``foot``, or both feet) over all segments."""
        return sum(len(s.cycles(foot)) for s in self.segments)

    def require(self, foot: str | None = None) -> RecordingCycles:
        """``self`` when it holds a clean cycle of ``foot``; otherwise a one-line NotEnoughDataError that
        says why for every segment."""
        if self.count(foot) == 0:
            which = f"{foot}-foot " if foot else ""
            where = f" in any of its {len(self.segments)} segments" if len(self.segments) > 1 else ""
            reasons = [f"segment {s.index}: {s.note or _no_cycle_reason(s.search, foot)}" if len(self.segments) > 1
                       else s.note or _no_cycle_reason(s.search, foot) for s in self.segments]
            raise NotEnoughDataError(f"{self.source}: no complete {which}gait cycle{where} ({'; '.join(reasons)})")
        return self


def _no_cycle_reason(search: CycleSearch | None, foot: str | None = None) -> str:
    if search is None:
        return "not searched"
    counts = Counter(reason.split(" (")[0] for side, _, _, reason in search.rejected if foot in (None, side))
    if counts:
        return "strides left out: " + ", ".join(f"{reason} {n}" for reason, n in sorted(counts.items()))
    return "no full toe-off to toe-off stride"


def recording_cycles(segments: list[Motion] | tuple[Motion, ...], *, foot: str | None = None,
                     source: str | None = None) -> RecordingCycles:
    """Clean gait cycles of every segment of a recording (``motion.io.load_segments``), in file order.

    A segment too short, without feet or pelvis, or standing gets a note instead of raising, so one bad
    stretch never hides the cycles of the others (see :meth:`RecordingCycles.require`)."""
    found = []
    for index, segment in enumerate(segments):
        try:
            found.append(SegmentCycles(index, segment, find_cycles(segment, foot=foot)))
        except (MissingJointsError, NotEnoughDataError) as err:
            found.append(SegmentCycles(index, segment, None, str(err)))
    label = source or (segments[0].source if segments and segments[0].source else "recording")
    return RecordingCycles(label, tuple(found))
