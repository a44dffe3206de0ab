"""BVH (Biovision hierarchy) reader and writer.

Reading accepts what real exporters write: any rotation order on any joint (intrinsic, in the order the
channels are listed, as ``Rotation.from_euler`` with an upper-case order), 3 or 6 channels on any joint
and rotations listed before positions (position channels replace the rest offset; on non-root joints they
go to ``Motion.local_translations``), ``End Site`` blocks, tabs or spaces, CRLF/CR/mixed line ends, blank
lines anywhere, scientific notation, ``Frame Time: .0083333``, joint names with colons or spaces.
The MOTION block is parsed with numpy in one go and each rotation order is converted with one
``from_euler`` call for all joints and frames that use it.

Units are detected from the skeleton's size (see :func:`detect_units`) unless ``units=`` is given; the
decision is stored in ``meta["units"]`` and ``meta["unit_scale"]`` (metres per file unit).

Glitch frames (see :func:`find_glitch_frames`): the T-pose reference frame that the CMU cgspeed
conversions put first, and all-zero frames (root at the origin). Runs of them at either end of the take
are trimmed (``meta["trimmed_frames"]`` lists their original 0-based indices); a short run inside the
take (at most 0.1 s) is replaced by interpolation between its neighbours (slerp for rotations, linear for
translations), since cutting the take there would break gait cycles for one bad sample; a longer interior
run is kept as is. Every glitch is reported in ``Motion.warnings``. ``trim_glitches=False`` keeps every
frame untouched and only reports.

Writing (:func:`format_bvh`) uses metres, the source's rotation orders when known (else ZYX), six
channels on the root and on joints with per-frame translations, three on the others, and an End Site
on every leaf; numbers are written with 10 significant digits so that write → read round-trips world
positions and rotations to better than 1e-6.
"""

from __future__ import annotations

import io
import re
import warnings
from dataclasses import dataclass, field
from os import PathLike

import numpy as np

from ..atomic import atomic_path
from ..errors import GaitwebError, MotionFormatError
from ..motion import Motion
from ..quaternions import quat_from_euler
from ..skeleton import Skeleton
from . import UNIT_SCALES, normalize_newlines, read_text, unit_scale

#: Expected adult leg length (hip to ankle) and body extent in metres, used to guess the length unit.
TYPICAL_LEG_M = 0.85
TYPICAL_EXTENT_M = 1.7
#: Glitch detection: a frame whose rotation channels are at least this fraction exactly zero is a
#: T-pose reference frame, provided the take's median frame has fewer than TYPICAL_ZERO_MAX zeros.
TPOSE_ZERO_FRACTION = 0.8
TYPICAL_ZERO_MAX = 0.5
#: Longest interior glitch run (seconds) that is bridged by interpolation.
MAX_BRIDGE_S = 0.1
#: Frame rates outside this range (Hz) are reported as implausible for motion capture.
MIN_PLAUSIBLE_FPS = 10.0
MAX_PLAUSIBLE_FPS = 500.0
#: Glitch detection needs this many frames (a median of fewer says nothing), and trimming leaves at least
#: MIN_KEPT_FRAMES.
MIN_GLITCH_TAKE = 5
MIN_KEPT_FRAMES = 2
FRAME_TIME_RANGE_S = (1e-4, 10.0)  # 10 kHz to one frame in 10 s: any capture; beyond it the maths breaks down
#: Significant digits written for every number.
DIGITS = 10

_CHANNELS = {f"{axis}{kind}": (kind, axis) for axis in "xyz" for kind in ("position", "rotation")}
_KEYWORDS = {"ROOT", "JOINT", "End", "OFFSET", "CHANNELS", "{", "}", "MOTION", "HIERARCHY"}


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    offset: np.ndarray | None = None
    channels: list[str] = field(default_factory=list)
    end_site: np.ndarray | None = None


# ----------------------------------------------------------------------------- reading
def read_bvh(path: str | PathLike, *, units: str | float | None = None, trim_glitches: bool = True,
             up: str | None = None) -> Motion:
    """Read a BVH file into a rotational :class:`Motion` in metres, Y up (``up`` names the file's up axis;
    None detects it)."""
    return parse_bvh(read_text(path), path=path, units=units, trim_glitches=trim_glitches, up=up)


def parse_bvh(text: str, path: str | PathLike | None = None, units: str | float | None = None,
              trim_glitches: bool = True, up: str | None = None) -> Motion:
    """Parse BVH text; ``path`` is only used in messages and ``Motion.source``."""
    text = normalize_newlines(text).lstrip("\ufeff")
    if not text.strip():
        raise MotionFormatError("empty file", path)
    motion_match = re.search(r"^[ \t]*MOTION[ \t]*$", text, re.MULTILINE)
    if motion_match is None:
        raise MotionFormatError("no MOTION section (file truncated or not BVH)", path,
                                text.count("\n") + 1)
    hierarchy_text = text[:motion_match.start()]
    motion_line = hierarchy_text.count("\n") + 1
    joints = _parse_hierarchy(hierarchy_text, path, motion_line)
    frame_count, frame_time, data_text, data_line = _parse_motion_header(
        text[motion_match.end():], path, motion_line)
    n_channels = sum(len(j.channels) for j in joints)
    values, frame_notes = _parse_frames(data_text, frame_count, n_channels, path, data_line)

    rotations, translations, moved = _channels_to_arrays(joints, values, path)
    try:
        skeleton = Skeleton([j.name for j in joints], np.array([j.parent for j in joints]),
                            np.array([j.offset for j in joints]),
                            {i: j.end_site for i, j in enumerate(joints) if j.end_site is not None})
        unit_name, scale = unit_scale(units) if units is not None else detect_units(skeleton)
        motion = Motion(skeleton.scaled(scale), 1.0 / frame_time, rotations=rotations,
                        root_positions=translations[:, 0] * scale,
                        local_translations=translations * scale if moved else None,
                        source=None if path is None else str(path), format="bvh",
                        meta={"units": unit_name, "unit_scale": scale, "frame_time": frame_time,
                              "rotation_orders": [_rotation_order(j.channels) for j in joints],
                              "channels": [list(j.channels) for j in joints], "trimmed_frames": []})
    except MotionFormatError:
        raise
    except GaitwebError as err:  # e.g. duplicate joint names
        raise MotionFormatError(str(err), path) from err
    motion.warnings.extend(frame_notes)
    if not MIN_PLAUSIBLE_FPS <= motion.fps <= MAX_PLAUSIBLE_FPS:
        motion.warnings.append(f"frame rate {motion.fps:.4g} Hz (Frame Time {frame_time:g} s) is implausible for "
                               f"motion capture ({MIN_PLAUSIBLE_FPS:g}-{MAX_PLAUSIBLE_FPS:g} Hz expected): "
                               "check the file's Frame Time")
    motion = _to_y_up(motion, up)
    return _handle_glitches(motion, values, joints, trim_glitches)


UP_AXES = {f"{sign}{axis}": sign_value * np.eye(3)[k] for k, axis in enumerate("xyz")
           for sign, sign_value in (("+", 1.0), ("-", -1.0))}
#: The pelvis → head direction must lie this close to one axis (cosine) for the up axis to be decided.
UP_AXIS_MIN_COSINE = 0.8


def detect_up_axis(motion: Motion) -> str | None:
    """The axis the body stands along ("+y", "+z", "-x" …): the pelvis → head direction of the motion's
    frames (median over ≤ 50 samples), or of the rest pose where the frames point between axes; None when
    the skeleton has no pelvis and head or neither direction lies near one axis."""
    sk = motion.skeleton
    if not sk.has("pelvis", "head"):
        return None
    pelvis, head = sk.canonical["pelvis"], sk.canonical["head"]
    sample = motion[:: max(1, motion.n_frames // 50)].world_positions()
    rest = sk.rest_positions()
    for up in (np.median(sample[:, head] - sample[:, pelvis], axis=0), rest[head] - rest[pelvis]):
        norm = np.linalg.norm(up)
        axis = int(np.argmax(np.abs(up)))
        if norm > 0 and abs(up[axis]) / norm >= UP_AXIS_MIN_COSINE:
            return f"{'+-'[int(up[axis] < 0)]}{'xyz'[axis]}"
    return None


def change_up_axis(motion: Motion, up: str) -> Motion:
    """The same motion with the axis ``up`` turned to +Y: one rotation R of the whole scene, applied as a
    change of basis (offsets and translations R·v, every joint's rotation R·q·R⁻¹), so the rest pose stands
    up too and world positions are R times the old ones."""
    from scipy.spatial.transform import Rotation

    fix, _ = Rotation.align_vectors([[0.0, 1.0, 0.0]], [UP_AXES[up]])
    if up == "-y":  # align_vectors picks any axis for opposite vectors: turn about X
        fix = Rotation.from_euler("x", np.pi)
    matrix = fix.as_matrix()
    sk = motion.skeleton
    skeleton = Skeleton(sk.names, sk.parents, sk.offsets @ matrix.T,
                        {j: matrix @ site for j, site in sk.end_sites.items()})
    quats = Rotation.from_quat(motion.rotations.reshape(-1, 4))
    rotations = (fix * quats * fix.inv()).as_quat().reshape(motion.rotations.shape)
    turned = motion.copy(skeleton=skeleton, rotations=rotations, root_positions=motion.root_positions @ matrix.T,
                         local_translations=None if motion.local_translations is None
                         else motion.local_translations @ matrix.T)
    turned.meta = {**motion.meta, "up_axis": "+y", "source_up_axis": up}
    return turned


def _to_y_up(motion: Motion, up: str | None) -> Motion:
    """Turn a motion whose body stands along another axis (Z-up exports) to Y up, at the file boundary.
    ``up`` names the file's up axis ("z", "-x" …); None detects it (:func:`detect_up_axis`)."""
    if up is not None:
        key = up if up[:1] in "+-" else f"+{up}"
        if key.lower() not in UP_AXES:
            raise GaitwebError(f"up axis must be one of x, y, z, -x, -y, -z; got {up!r}")
        found, key = key.lower(), key.lower()
    else:
        found = detect_up_axis(motion)
        key = found
        if found is None:
            if motion.skeleton.has("pelvis", "head"):
                motion.warnings.append("could not tell the file's up axis (pelvis to head points between axes); "
                                       "kept as is: pass --up to say it")
            return motion
    motion.meta["up_axis"] = key
    if key == "+y":
        return motion
    turned = change_up_axis(motion, key)
    turned.warnings.append(f"the body stands along {key} (pelvis to head) in the file{'' if up is None else ' (--up)'}: "
                           "turned to Y up")
    return turned


def _tokens(text: str) -> list[tuple[str, int]]:
    """Whitespace-separated tokens of the hierarchy with their 1-based line numbers."""
    return [(tok, n) for n, line in enumerate(text.split("\n"), start=1) for tok in line.split()]


def _parse_hierarchy(text: str, path, motion_line: int) -> list[_Joint]:
    """The joints of the HIERARCHY block in file (topological) order."""
    tokens = _tokens(text)
    pos = 0

    def fail(message: str, line: int | None = None):
        if line is None:
            line = tokens[pos][1] if pos < len(tokens) else motion_line
        raise MotionFormatError(message, path, line)

    def take() -> tuple[str, int]:
        nonlocal pos
        if pos >= len(tokens):
            fail("unexpected end of HIERARCHY (unbalanced braces or truncated block)")
        pos += 1
        return tokens[pos - 1]

    def numbers(count: int, what: str, line: int) -> np.ndarray:
        out = []
        for _ in range(count):
            tok, tok_line = take()
            try:
                out.append(float(tok))
            except ValueError:
                fail(f"{what} needs {count} numbers, got {tok!r}", line)
            if not np.isfinite(out[-1]):
                fail(f"{what} value {tok!r} is not finite", tok_line)
        return np.array(out)

    if not tokens or tokens[0][0] != "HIERARCHY":
        fail("file does not start with HIERARCHY (not a BVH file)", tokens[0][1] if tokens else 1)
    pos = 1
    joints: list[_Joint] = []
    stack: list[int] = []
    while pos < len(tokens):
        tok, line = take()
        if tok in ("ROOT", "JOINT"):
            if tok == "ROOT" and (stack or joints):
                fail("a second ROOT (several hierarchies in one file are not supported)", line)
            if tok == "JOINT" and not stack:
                fail("JOINT outside of the ROOT block", line)
            name_parts = []
            while True:
                part, part_line = take()
                if part == "{":
                    break
                if (part in _KEYWORDS and part != "End") or part_line != line:  # a joint may be named End
                    fail(f"expected '{{' after {tok} name", line)
                name_parts.append(part)
            if not name_parts:
                fail(f"{tok} without a name", line)
            joints.append(_Joint(" ".join(name_parts), stack[-1] if stack else -1, line))
            stack.append(len(joints) - 1)
        elif not stack:
            fail(f"unexpected {tok!r} outside a joint block", line)
        elif tok == "OFFSET":
            joint = joints[stack[-1]]
            if joint.offset is not None:
                fail(f"joint {joint.name!r} has two OFFSET lines", line)
            joint.offset = numbers(3, "OFFSET", line)
        elif tok == "CHANNELS":
            joint = joints[stack[-1]]
            if joint.channels:
                fail(f"joint {joint.name!r} has two CHANNELS lines", line)
            count_tok, _ = take()
            if not count_tok.isdigit() or int(count_tok) > 6:
                fail(f"CHANNELS count must be an integer from 0 to 6, got {count_tok!r}", line)
            for _ in range(int(count_tok)):
                name, name_line = take()
                if name_line != line or name.lower() not in _CHANNELS:
                    fail(f"CHANNELS {count_tok}: expected {count_tok} channel names "
                         "(Xposition … Zrotation), got " + (repr(name) if name_line == line else "end of line"),
                         line)
                joint.channels.append(name)
            if pos < len(tokens) and tokens[pos][1] == line:
                fail(f"CHANNELS {count_tok} lists more than {count_tok} channel names", line)
            kinds = [c.lower() for c in joint.channels]
            if len(set(kinds)) != len(kinds):
                fail(f"joint {joint.name!r} repeats a channel", line)
        elif tok == "End":
            joint = joints[stack[-1]]
            nxt, _ = take()
            if nxt != "Site":
                fail(f"expected 'End Site', got 'End {nxt}'", line)
            if take()[0] != "{" or take()[0] != "OFFSET":
                fail("End Site must be '{ OFFSET x y z }'", line)
            site = numbers(3, "End Site OFFSET", line)
            if take()[0] != "}":
                fail("End Site block must close with '}' after its OFFSET", line)
            if joint.end_site is not None:
                fail(f"joint {joint.name!r} has two End Sites", line)
            joint.end_site = site
        elif tok == "}":
            joint = joints[stack.pop()]
            if joint.offset is None:
                fail(f"joint {joint.name!r} has no OFFSET", joint.line)
            if not stack:
                break
        else:
            fail(f"unexpected {tok!r} in joint block", line)
    if stack or not joints:
        fail("HIERARCHY ends before its blocks are closed (unbalanced braces)", motion_line)
    if pos < len(tokens):
        fail(f"unexpected {tokens[pos][0]!r} after the ROOT block", tokens[pos][1])
    return joints


def _parse_motion_header(text: str, path, motion_line: int) -> tuple[int, float, str, int]:
    """(declared frames, frame time, frame data text, 1-based line of the data's first line)."""
    frames_m = re.match(r"\s*Frames:[ \t]*(\S*)[ \t]*\n", text)
    if frames_m is None:
        raise MotionFormatError("MOTION must be followed by 'Frames: N'", path, motion_line + 1)
    frames_line = motion_line + text[:frames_m.start(1)].count("\n")
    try:
        frame_count = int(frames_m.group(1))
    except ValueError:
        frame_count = -1
    if frame_count < 1:
        raise MotionFormatError(f"Frames must be a positive integer, got {frames_m.group(1)!r}", path, frames_line)
    rest = text[frames_m.end():]
    time_m = re.match(r"\s*Frame[ \t]+Time:[ \t]*(\S*)[ \t]*(\n|$)", rest)
    time_line = frames_line + 1 + (rest[:time_m.start(1)].count("\n") if time_m else 0)
    if time_m is None:
        raise MotionFormatError("'Frames:' must be followed by 'Frame Time: seconds'", path, time_line)
    try:
        frame_time = float(time_m.group(1))
    except ValueError:
        frame_time = float("nan")
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise MotionFormatError(f"Frame Time must be a positive number, got {time_m.group(1)!r}", path, time_line)
    low, high = FRAME_TIME_RANGE_S
    if not low <= frame_time <= high:
        raise MotionFormatError(f"Frame Time {time_m.group(1)} s is outside {low:g}–{high:g} s "
                                f"({1 / high:g} to {1 / low:g} frames per second)", path, time_line)
    return frame_count, frame_time, rest[time_m.end():], time_line + 1


def _parse_frames(text: str, frame_count: int, n_channels: int, path,
                  first_line: int) -> tuple[np.ndarray, list[str]]:
    """The frame rows as an (frames, channels) float array (numpy's C parser, blank lines skipped) and
    warnings; any problem is located by :func:`_diagnose_frames` for the message. Complete rows beyond the
    declared ``Frames:`` count (exporters that miscount) are kept, with a warning."""
    values = None
    if n_channels:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            try:
                values = np.loadtxt(io.StringIO(text), dtype=np.float64, ndmin=2, comments=None)
            except ValueError:
                values = None
    notes = []
    if values is not None and values.shape[1:] == (n_channels,) and values.shape[0] > frame_count:
        notes.append(f"Frames: {frame_count} declared but {values.shape[0]} complete frame rows found; all kept")
    elif values is None or values.shape != (frame_count, n_channels):
        _diagnose_frames(text, frame_count, n_channels, path, first_line)
    finite = np.isfinite(values)
    if not finite.all():
        row = int(np.flatnonzero(~finite.all(axis=1))[0])
        rows = np.flatnonzero([bool(line.strip()) for line in text.split("\n")])
        raise MotionFormatError("frame row holds NaN or infinite values", path, first_line + int(rows[row]))
    return values, notes


def _diagnose_frames(text: str, frame_count: int, n_channels: int, path, first_line: int) -> None:
    """Raise the error that names the first bad frame row (wrong length, not a number, wrong count)."""
    lines = text.split("\n")
    counts = np.fromiter(map(len, map(str.split, lines)), dtype=np.int64, count=len(lines))
    rows = np.flatnonzero(counts)
    bad = rows[counts[rows] != n_channels]
    if bad.size and (len(rows) <= frame_count or bad[0] < rows[frame_count]):
        raise MotionFormatError(f"frame row has {counts[bad[0]]} numbers, the hierarchy declares "
                                f"{n_channels} channels", path, first_line + int(bad[0]))
    if len(rows) != frame_count:
        where = first_line + int(rows[frame_count]) if len(rows) > frame_count else first_line + len(lines) - 1
        raise MotionFormatError(f"Frames: {frame_count} declared but {len(rows)} frame rows found"
                                + (" (file truncated?)" if len(rows) < frame_count else ""), path, where)
    for i in rows:
        for tok in lines[i].split():
            try:
                float(tok)
            except ValueError:
                raise MotionFormatError(f"not a number: {tok!r}", path, first_line + int(i)) from None
    raise MotionFormatError("unreadable frame rows", path, first_line)


def _rotation_order(channels: list[str]) -> str:
    """Upper-case intrinsic Euler order of a joint's rotation channels ('' when it has none)."""
    return "".join(c[0].upper() for c in channels if c.lower().endswith("rotation"))


def _channels_to_arrays(joints: list[_Joint], values: np.ndarray, path) -> tuple[np.ndarray, np.ndarray, bool]:
    """(local quaternions (F, J, 4), local translations (F, J, 3) in file units, whether a non-root
    joint has position channels) from the frame rows; one ``from_euler`` call per rotation order."""
    n_frames, n_joints = values.shape[0], len(joints)
    translations = np.broadcast_to(np.array([j.offset for j in joints]), (n_frames, n_joints, 3)).copy()
    rotations = np.zeros((n_frames, n_joints, 4))
    rotations[..., 3] = 1.0
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    moved, column = False, 0
    for j, joint in enumerate(joints):
        rot_cols = []
        for name in joint.channels:
            kind, axis = _CHANNELS[name.lower()]
            if kind == "position":
                translations[:, j, "xyz".index(axis)] = values[:, column]
                moved |= j > 0
            else:
                rot_cols.append(column)
            column += 1
        order = _rotation_order(joint.channels)
        if order:
            members, cols = by_order.setdefault(order, ([], []))
            members.append(j)
            cols.append(rot_cols)
    for order, (members, cols) in by_order.items():
        angles = values[:, np.array(cols)]  # (F, members, len(order))
        try:
            quats = quat_from_euler(order, angles.reshape(-1, len(order)), degrees=True)
        except ValueError as err:
            raise MotionFormatError(f"rotation order {order!r}: {err}", path, joints[members[0]].line) from err
        rotations[:, members] = quats.reshape(n_frames, len(members), 4)
    return rotations, translations, moved


# ------------------------------------------------------------------------- units
def detect_units(skeleton: Skeleton) -> tuple[str, float]:
    """Guess the length unit from the skeleton's size, as (unit name, metres per unit).

    The size is the leg length (hip to ankle, summed bone lengths, mean of both legs) when the skeleton
    has canonical legs, else the largest extent of the rest pose below the root (T-pose height or span).
    The unit chosen is the one that brings the size nearest (in ratio) to a typical adult (leg 0.85 m,
    extent 1.7 m); the thresholds are the geometric means between neighbouring units. For a leg length L in file units:
    L < 3.6 → metres, < 22.5 → CMU units (1/0.45 inch), < 53 → inches, < 269 → centimetres, else
    millimetres (for the extent, twice these numbers).
    """
    size, typical = 0.0, TYPICAL_LEG_M
    try:
        size = skeleton.leg_length()
    except GaitwebError:  # no canonical legs, or an "ankle" that is not below its "hip"
        pass
    if not size > 0:
        rest = skeleton.rest_positions()
        ends = [rest[j] + o for j, o in skeleton.end_sites.items()]
        # the root's own offset to its first child can hold a capture position (Bandai joint_Root): skip it
        points = np.vstack([rest[1:] if len(rest) > 1 else rest, *ends])
        size, typical = float(np.ptp(points, axis=0).max()), TYPICAL_EXTENT_M
    if not size > 0:
        return "m", 1.0
    name = min(UNIT_SCALES, key=lambda u: abs(np.log(size * UNIT_SCALES[u] / typical)))
    return name, UNIT_SCALES[name]


# ------------------------------------------------------------------------ glitches
def find_glitch_frames(values: np.ndarray, rotation_columns: np.ndarray) -> dict[int, str]:
    """0-based frame index → kind ("all-zero" or "T-pose reference") of the glitch frames in the raw
    (frames, channels) rows, given which columns are rotation channels.

    A frame is all-zero when every channel is exactly 0; it is a T-pose reference frame when at least
    80 % of its rotation channels are exactly 0 while the take's median frame has fewer than 50 % —
    so static templates and rest-pose files, where every frame looks alike, are never flagged.
    """
    if values.size == 0:
        return {}
    rot_cols = np.asarray(rotation_columns, dtype=np.int64)
    all_zero = ~values.any(axis=1)
    glitch = {int(i): "all-zero" for i in np.flatnonzero(all_zero)}
    if rot_cols.size and len(values) >= MIN_GLITCH_TAKE:
        zero_fraction = (values[:, rot_cols] == 0).mean(axis=1)
        if np.median(zero_fraction) < TYPICAL_ZERO_MAX:
            for i in np.flatnonzero((zero_fraction >= TPOSE_ZERO_FRACTION) & ~all_zero):
                glitch[int(i)] = "T-pose reference"
    if len(glitch) == len(values):  # nothing normal to compare with: not glitches but the take itself
        return {}
    return dict(sorted(glitch.items()))


def _runs(indices: list[int]) -> list[tuple[int, int]]:
    """Consecutive runs [start, stop) of sorted indices."""
    runs: list[tuple[int, int]] = []
    for i in indices:
        if runs and runs[-1][1] == i:
            runs[-1] = (runs[-1][0], i + 1)
        else:
            runs.append((i, i + 1))
    return runs


def _describe(glitches: dict[int, str], frames) -> str:
    return ", ".join(f"#{i + 1} ({glitches[i]})" for i in frames)


def _handle_glitches(motion: Motion, values: np.ndarray, joints: list[_Joint], trim: bool) -> Motion:
    """Report glitch frames; when ``trim``, cut the runs at the ends and bridge short interior runs."""
    channels = [c for j in joints for c in j.channels]
    glitches = find_glitch_frames(values, [i for i, c in enumerate(channels) if c.lower().endswith("rotation")])
    if not glitches:
        return motion
    n = motion.n_frames
    runs = _runs(list(glitches))
    if not trim:
        motion.warnings.append("glitch frames kept (trim_glitches=False; frames count from 1): "
                               + _describe(glitches, list(glitches)))
        motion.meta["glitch_frames"] = list(glitches)
        return motion
    head = runs[0][1] if runs[0][0] == 0 else 0
    tail = runs[-1][0] if runs[-1][1] == n else n
    max_bridge = max(1, int(round(MAX_BRIDGE_S * motion.fps)))
    repaired = motion
    notes = []
    for start, stop in runs:
        if start == 0 or stop == n:
            continue
        if stop - start <= max_bridge:
            repaired = _bridge(repaired, start, stop)
            notes.append(f"glitch frames {_describe(glitches, range(start, stop))} replaced by interpolation "
                         "(frames count from 1)")
        else:
            notes.append(f"glitch frames {_describe(glitches, range(start, stop))} inside the take left as they are "
                         f"(longer than {MAX_BRIDGE_S} s; frames count from 1)")
    if tail - head < MIN_KEPT_FRAMES:  # a tiny file is its own take: report, keep every frame
        head, tail = 0, n
        notes.append(f"glitch frames {_describe(glitches, list(glitches))} kept: trimming would leave fewer "
                     f"than {MIN_KEPT_FRAMES} frames (frames count from 1)")
    trimmed = [*range(head), *range(tail, n)]
    out = repaired[head:tail]
    if trimmed:
        out.warnings.append("trimmed glitch frames (frames count from 1): " + _describe(glitches, trimmed))
    out.warnings.extend(notes)
    out.meta["trimmed_frames"] = trimmed
    out.meta["glitch_frames"] = list(glitches)
    return out


def _bridge(motion: Motion, start: int, stop: int) -> Motion:
    """Replace frames [start, stop) by interpolation between frames start-1 and stop."""
    before, after = start - 1, stop
    w = (np.arange(start, stop) - before) / (after - before)  # (k,)
    rot = motion.rotations.copy()
    from scipy.spatial.transform import Rotation

    r0 = Rotation.from_quat(rot[before])
    delta = (r0.inv() * Rotation.from_quat(rot[after])).as_rotvec()  # (J, 3)
    steps = Rotation.from_rotvec((w[:, None, None] * delta[None]).reshape(-1, 3))
    starts = Rotation.from_quat(np.tile(rot[before], (len(w), 1)))
    rot[start:stop] = (starts * steps).as_quat().reshape(len(w), -1, 4)

    def lerp(a: np.ndarray | None) -> np.ndarray | None:
        if a is None:
            return None
        a = a.copy()
        shape = (-1,) + (1,) * (a.ndim - 1)
        a[start:stop] = a[before] * (1 - w.reshape(shape)) + a[after] * w.reshape(shape)
        return a

    return motion.copy(rotations=rot, root_positions=lerp(motion.root_positions),
                       local_translations=lerp(motion.local_translations))


# ----------------------------------------------------------------------------- writing
def write_bvh(motion: Motion, path: str | PathLike) -> None:
    """Write ``motion`` as a BVH file in metres (see :func:`format_bvh`), atomically: a failure leaves no
    half-written file, and a write error is a :class:`MotionFormatError` naming the file."""
    text = format_bvh(motion)
    try:
        with atomic_path(path) as tmp:
            tmp.write_text(text, encoding="utf-8", newline="\n")
    except OSError as err:
        raise MotionFormatError(f"cannot write: {err.strerror or err}", path) from err


def format_bvh(motion: Motion) -> str:
    """BVH text of a rotational motion: metres, the source's rotation orders (else ZYX).

    Joints are written depth-first (BVH nesting), which may reorder a skeleton stored breadth-first. A pose
    that recurs (a looped walk's tiled cycles differ only in the root's position) is converted and printed
    once, its text reused: the same numbers, so the same text.
    """
    from scipy.spatial.transform import Rotation
    if not motion.is_rotational:
        raise GaitwebError("a position-only motion has no joint rotations and cannot be written as BVH")
    sk = motion.skeleton
    n_frames, n_joints = motion.n_frames, sk.n_joints
    orders = motion.meta.get("rotation_orders")
    if not (isinstance(orders, list) and len(orders) == n_joints
            and all(isinstance(o, str) and sorted(o) == ["X", "Y", "Z"] for o in orders)):
        orders = ["ZYX"] * n_joints
    translations = motion._translations()
    moving = np.zeros(n_joints, dtype=bool)
    moving[0] = True
    if motion.local_translations is not None:
        moving[1:] = np.abs(motion.local_translations - sk.offsets).max(axis=(0, 2))[1:] > 0
    inner = moving & (np.arange(n_joints) > 0)
    first, pose_of_frame = _distinct_rows(np.concatenate([motion.rotations.reshape(n_frames, -1),
                                                          translations[:, inner].reshape(n_frames, -1)], axis=1))
    poses = motion.rotations[first]
    eulers = np.empty((len(first), n_joints, 3))
    for order in set(orders):
        members = [j for j in range(n_joints) if orders[j] == order]
        quats = poses[:, members].reshape(-1, 4)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # gimbal lock: the angles still compose exactly
            eulers[:, members] = Rotation.from_quat(quats).as_euler(order, degrees=True).reshape(len(first), -1, 3)

    num = f"%.{DIGITS}g"
    lines, columns = ["HIERARCHY"], []
    stack: list[tuple[int, int]] = [(0, 0)]  # (joint, depth); depth-first, children in index order
    open_depth = -1
    while stack:
        j, depth = stack.pop()
        lines += ["\t" * d + "}" for d in range(open_depth, depth - 1, -1)]
        pad = "\t" * depth
        channels = (["Xposition", "Yposition", "Zposition"] if moving[j] else []) + [f"{a}rotation" for a in orders[j]]
        lines += [f"{pad}{'ROOT' if j == 0 else 'JOINT'} {sk.names[j]}", f"{pad}{{",
                  f"{pad}\tOFFSET " + " ".join(num % v for v in sk.offsets[j]),
                  f"{pad}\tCHANNELS {len(channels)} {' '.join(channels)}"]
        if not sk.children[j]:
            site = sk.end_sites.get(j, np.zeros(3))
            lines += [f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET " + " ".join(num % v for v in site),
                      f"{pad}\t}}"]
        columns += ([translations[first, j]] if inner[j] else []) + [eulers[:, j]]
        open_depth = depth if sk.children[j] else depth - 1
        if not sk.children[j]:
            lines.append(pad + "}")
        stack += [(c, depth + 1) for c in reversed(sk.children[j])]
    lines += ["\t" * d + "}" for d in range(open_depth, -1, -1)]
    table = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {1.0 / motion.fps!r}"]
    pose_row = " ".join([num] * table.shape[1])
    printed = [pose_row % tuple(values) for values in table.tolist()]  # Python floats print faster than numpy's
    roots = [f"{num} {num} {num} " % tuple(xyz) for xyz in translations[:, 0].tolist()]
    return "\n".join(lines) + "\n" + "".join(root + printed[k] + "\n" for root, k in zip(roots, pose_of_frame, strict=True))


def _distinct_rows(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the first frame of each distinct row, each frame's distinct row) of ``values`` (F, k), compared bit
    for bit, so 0.0 and −0.0, which print differently, stay apart."""
    rows = np.ascontiguousarray(values).view(np.dtype((np.void, values.shape[1] * values.itemsize)))[:, 0]
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)
