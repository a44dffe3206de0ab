"""Acclaim ASF (skeleton) and AMC (motion) reader, the CMU motion-capture database's native format.

Model (Acclaim / CMU conventions): every bone has a ``direction`` and ``length`` in the global rest frame
and an ``axis`` frame C (angles with an order such as ``XYZ``, composed as extrinsic rotations in that
order). An AMC frame gives each bone's ``dof`` values; their rotation M is composed as extrinsic rotations
in the order the dofs are listed (CMU always lists rx ry rz, i.e. M = Rz·Ry·Rx). The bone's rotation
relative to its parent, in the global-aligned rest frame, is L = C·M·C⁻¹. The root's ``order`` line names
its translation and rotation channels, its ``axis``/``orientation`` its frame.

A bone becomes a :class:`Skeleton` joint placed at the bone's start (the end of its parent bone), so
``lfemur`` is the hip, ``ltibia`` the knee, ``lfoot`` the ankle — as in BVH conversions of CMU data.
A leaf bone's end becomes its ``End Site``. Lengths are converted with ``:units length f`` (file units
are 1/f inch: CMU's ``length 0.45`` → 5.644 cm) and angles with ``angle deg|rad`` (or AMC ``:RADIANS``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from os import PathLike
from typing import TYPE_CHECKING

import numpy as np

from ..errors import GaitwebError, MotionFormatError
from ..motion import Motion
from ..skeleton import Skeleton
from . import INCH, UNIT_SCALES, normalize_newlines, read_text

if TYPE_CHECKING:  # scipy is imported by the parsers themselves: importing this module stays cheap
    from scipy.spatial.transform import Rotation

#: CMU captures at 120 Hz; AMC files do not store their rate.
DEFAULT_AMC_FPS = 120.0
_ROTATION_DOFS = ("rx", "ry", "rz")
_TRANSLATION_DOFS = ("tx", "ty", "tz")


@dataclass
class AsfBone:
    """One ASF bone as declared: direction (unit, global rest frame), length (metres), axis frame."""

    name: str
    direction: np.ndarray
    length: float
    axis: Rotation
    dof: list[str] = field(default_factory=list)
    line: int = 0


@dataclass(eq=False)
class AsfSkeleton(Skeleton):
    """A :class:`Skeleton` built from an ASF file, keeping what an AMC reader needs.

    ``axes[j]`` is joint j's axis frame C, ``dofs[j]`` its AMC channels in file order (root: the
    ``order`` line in lower case), ``angle_scale`` converts ASF/AMC angles to radians and
    ``length_scale`` lengths to metres.
    """

    axes: list[Rotation] = field(default_factory=list)
    dofs: list[list[str]] = field(default_factory=list)
    length_scale: float = 1.0
    angle_scale: float = np.pi / 180.0
    source: str | None = None

    def scaled(self, factor: float) -> AsfSkeleton:
        base = super().scaled(factor)
        return AsfSkeleton(base.names, base.parents, base.offsets, base.end_sites, self.axes, self.dofs,
                           self.length_scale * factor, self.angle_scale, self.source)


# --------------------------------------------------------------------------------- ASF
def read_asf(path: str | PathLike) -> AsfSkeleton:
    """Read an ASF skeleton (offsets in metres; per-joint axis frames, dofs and units kept)."""
    return parse_asf(read_text(path), path)


def parse_asf(text: str, path: str | PathLike | None = None) -> AsfSkeleton:
    """Parse ASF text; ``path`` is used in messages."""
    from scipy.spatial.transform import Rotation

    lines = normalize_newlines(text).split("\n")
    sections = _sections(lines, path)
    for required in ("root", "bonedata", "hierarchy"):
        if required not in sections:
            raise MotionFormatError(f"ASF has no :{required} section", path, len(lines))
    length_factor, angle_scale = 1.0, np.pi / 180.0
    for n, tokens in sections.get("units", []):
        if tokens[0] == "length":
            length_factor = _number(tokens, 1, path, n, "units length")
            if not length_factor > 0:
                raise MotionFormatError("units length must be positive", path, n)
        elif tokens[0] == "angle":
            if len(tokens) < 2 or tokens[1].lower() not in ("deg", "rad"):
                raise MotionFormatError("units angle must be 'deg' or 'rad'", path, n)
            angle_scale = np.pi / 180.0 if tokens[1].lower() == "deg" else 1.0
    metres = INCH / length_factor

    root_order, root_axis, root_position, root_orientation = ["tx", "ty", "tz", "rx", "ry", "rz"], "XYZ", None, None
    for n, tokens in sections["root"]:
        key = tokens[0].lower()
        if key == "order":
            root_order = [t.lower() for t in tokens[1:]]
            unknown = [t for t in root_order if t not in _ROTATION_DOFS + _TRANSLATION_DOFS]
            if unknown or len(set(root_order)) != len(root_order):
                raise MotionFormatError(f"root order has bad channels {tokens[1:]}", path, n)
        elif key == "axis":
            root_axis = _axis_order(tokens, 1, path, n)
        elif key == "position":
            root_position = np.array([_number(tokens, i, path, n, "root position") for i in (1, 2, 3)])
        elif key == "orientation":
            root_orientation = np.array([_number(tokens, i, path, n, "root orientation") for i in (1, 2, 3)])
    root_position = np.zeros(3) if root_position is None else root_position
    root_orientation = np.zeros(3) if root_orientation is None else root_orientation

    bones = _parse_bones(sections["bonedata"], path, angle_scale, metres)
    children: dict[str, list[str]] = {}
    parent_of: dict[str, str] = {}
    for n, tokens in sections["hierarchy"]:
        if tokens[0] in ("begin", "end"):
            continue
        parent = tokens[0]
        if parent != "root" and parent not in bones:
            raise MotionFormatError(f"hierarchy names unknown bone {parent!r}", path, n)
        for child in tokens[1:]:
            if child not in bones:
                raise MotionFormatError(f"hierarchy names unknown bone {child!r}", path, n)
            if child in parent_of:
                raise MotionFormatError(f"bone {child!r} has two parents", path, n)
            parent_of[child] = parent
            children.setdefault(parent, []).append(child)

    names, parents, offsets, axes, dofs, end_sites = ["root"], [-1], [root_position * metres], [], [], {}
    axes.append(Rotation.from_euler(root_axis.lower(), root_orientation * angle_scale))
    dofs.append(root_order)
    stack = [(c, 0) for c in reversed(children.get("root", []))]
    while stack:
        name, parent = stack.pop()
        bone = bones[name]
        names.append(name)
        parents.append(parent)
        parent_bone = bones.get(names[parent])
        offsets.append(np.zeros(3) if parent == 0 else parent_bone.direction * parent_bone.length)
        axes.append(bone.axis)
        dofs.append(bone.dof)
        j = len(names) - 1
        kids = children.get(name, [])
        if not kids:
            end_sites[j] = bone.direction * bone.length
        stack.extend((c, j) for c in reversed(kids))
    unreached = sorted(set(bones) - set(names))
    if unreached:
        raise MotionFormatError(f"bones not connected to the root in :hierarchy: {', '.join(unreached)}", path)
    return AsfSkeleton(names, np.array(parents), np.array(offsets), end_sites, axes, dofs, metres, angle_scale,
                       None if path is None else str(path))


def _sections(lines: list[str], path) -> dict[str, list[tuple[int, list[str]]]]:
    """ASF ``:keyword`` sections → their (line number, tokens) lines (comments and blanks dropped)."""
    sections: dict[str, list[tuple[int, list[str]]]] = {}
    current = None
    for n, line in enumerate(lines, start=1):
        line = line.split("#", 1)[0]
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0].startswith(":"):
            current = tokens[0][1:].lower()
            sections.setdefault(current, [])
            if len(tokens) > 1:
                sections[current].append((n, tokens[1:]))
        elif current is None:
            raise MotionFormatError(f"expected an ASF ':keyword' section, got {tokens[0]!r}", path, n)
        else:
            sections[current].append((n, tokens))
    return sections


def _parse_bones(entries: list[tuple[int, list[str]]], path, angle_scale: float, metres: float) -> dict[str, AsfBone]:
    from scipy.spatial.transform import Rotation

    bones: dict[str, AsfBone] = {}
    current: dict | None = None
    for n, tokens in entries:
        key = tokens[0].lower()
        if key == "begin":
            if current is not None:
                raise MotionFormatError("'begin' inside a bone block (missing 'end')", path, n)
            current = {"line": n, "dof": []}
        elif current is None:
            raise MotionFormatError(f"{tokens[0]!r} outside a bone's begin … end block", path, n)
        elif key == "end":
            missing = [k for k in ("name", "direction", "length", "axis") if k not in current]
            if missing:
                raise MotionFormatError(f"bone block lacks {', '.join(missing)}", path, current["line"])
            direction = current["direction"]
            norm = np.linalg.norm(direction)
            bone = AsfBone(current["name"], direction / norm if norm > 0 else direction,
                           current["length"] * metres, current["axis"], current["dof"], current["line"])
            if bone.name in bones or bone.name == "root":
                raise MotionFormatError(f"bone {bone.name!r} declared twice", path, current["line"])
            bones[bone.name] = bone
            current = None
        elif key == "name":
            if len(tokens) < 2:
                raise MotionFormatError("bone name missing", path, n)
            current["name"] = tokens[1]
        elif key == "direction":
            current["direction"] = np.array([_number(tokens, i, path, n, "direction") for i in (1, 2, 3)])
        elif key == "length":
            current["length"] = _number(tokens, 1, path, n, "length")
        elif key == "axis":
            angles = np.array([_number(tokens, i, path, n, "axis") for i in (1, 2, 3)])
            current["axis"] = Rotation.from_euler(_axis_order(tokens, 4, path, n).lower(), angles * angle_scale)
        elif key == "dof":
            dof = [t.lower() for t in tokens[1:]]
            bad = [t for t in dof if t not in _ROTATION_DOFS + _TRANSLATION_DOFS]
            if bad or len(set(dof)) != len(dof):
                raise MotionFormatError(f"unsupported or repeated dof {', '.join(bad) or dof}", path, n)
            current["dof"] = dof
    if current is not None:
        raise MotionFormatError("bone block not closed with 'end'", path, current["line"])
    return bones


def _number(tokens: list[str], i: int, path, line: int, what: str) -> float:
    try:
        value = float(tokens[i])
    except (IndexError, ValueError):
        raise MotionFormatError(f"{what}: expected a number at position {i}", path, line) from None
    if not np.isfinite(value):
        raise MotionFormatError(f"{what}: value is not finite", path, line)
    return value


def _axis_order(tokens: list[str], i: int, path, line: int) -> str:
    order = tokens[i].upper() if len(tokens) > i else ""
    if sorted(order) != ["X", "Y", "Z"]:
        raise MotionFormatError(f"axis order must be a permutation of XYZ, got {order or 'nothing'!r}", path, line)
    return order


# --------------------------------------------------------------------------------- AMC
def read_amc(path: str | PathLike, asf: str | PathLike | AsfSkeleton, *, fps: float | None = None) -> Motion:
    """Read an AMC motion with its ASF skeleton (a path or an :func:`read_asf` result), in metres.

    AMC files do not store their frame rate: without ``fps`` the CMU rate (120 Hz) is assumed and a
    warning says so."""
    skeleton = asf if isinstance(asf, AsfSkeleton) else read_asf(asf)
    return parse_amc(read_text(path), skeleton, path=path, fps=fps)


def parse_amc(text: str, skeleton: AsfSkeleton, path: str | PathLike | None = None,
              fps: float | None = None) -> Motion:
    """Parse AMC text against its skeleton; every frame must list every bone that has dofs once."""
    from scipy.spatial.transform import Rotation
    if not isinstance(skeleton, AsfSkeleton):
        raise GaitwebError("read_amc needs the skeleton from read_asf (it keeps the bones' axes and dofs)")
    text = normalize_newlines(text)
    angle_scale = skeleton.angle_scale
    if re.search(r"^:RADIANS", text, re.MULTILINE | re.IGNORECASE):
        angle_scale = 1.0
    elif re.search(r"^:DEGREES", text, re.MULTILINE | re.IGNORECASE):
        angle_scale = np.pi / 180.0
    entries = re.findall(r"^[ \t]*([^\s#:][^\s]*)[ \t]*([^\n]*)$", text, re.MULTILINE)
    line_numbers = _line_numbers(text)
    if len(entries) != len(line_numbers):
        raise MotionFormatError("malformed AMC lines", path)
    if not entries:
        raise MotionFormatError("AMC has no frames", path, text.count("\n") + 1)
    too_long = next((i for i, e in enumerate(entries) if len(e[0]) > 64), None)  # numpy strings are fixed-width:
    if too_long is not None:  # one giant token would make every line that wide
        raise MotionFormatError(f"{entries[too_long][0][:40]!r}… is not a bone name or a frame number", path,
                                int(line_numbers[too_long]))
    names = np.array([e[0] for e in entries])
    rests = [e[1] for e in entries]
    is_marker = np.char.isdigit(names) & np.array([not rest for rest in rests])
    if not is_marker[0]:
        raise MotionFormatError(f"expected a frame number before {str(names[0])!r}", path, int(line_numbers[0]))
    frame_of_line = np.cumsum(is_marker) - 1
    n_frames = int(is_marker.sum())

    known = {name: j for j, name in enumerate(skeleton.names)}
    unknown = ~is_marker & ~np.isin(names, list(known))
    if unknown.any():
        i = int(np.flatnonzero(unknown)[0])
        raise MotionFormatError(f"bone {str(names[i])!r} is not in the ASF skeleton", path, int(line_numbers[i]))

    F, J = n_frames, skeleton.n_joints
    translations = np.broadcast_to(skeleton.offsets, (F, J, 3)).copy()
    rotations = np.zeros((F, J, 4))
    rotations[..., 3] = 1.0
    for j, name in enumerate(skeleton.names):
        dof = skeleton.dofs[j]
        rows = np.flatnonzero(names == name)
        if not dof:
            if rows.size:
                raise MotionFormatError(f"bone {name!r} has no dof in the ASF but values here", path,
                                        int(line_numbers[rows[0]]))
            continue
        if rows.size != F or not np.array_equal(frame_of_line[rows], np.arange(F)):
            frame = _first_bad_frame(frame_of_line[rows], F)
            marker = np.flatnonzero(is_marker)[frame]
            raise MotionFormatError(f"frame {names[marker]} does not list bone {name!r} exactly once", path,
                                    int(line_numbers[marker]))
        values = _values(rests, rows, len(dof), name, path, line_numbers)
        values = values.reshape(F, len(dof))
        rot_idx = [i for i, d in enumerate(dof) if d in _ROTATION_DOFS]
        for i, d in enumerate(dof):
            if d in _TRANSLATION_DOFS:
                axis = _TRANSLATION_DOFS.index(d)
                if j == 0:
                    translations[:, 0, axis] = values[:, i] * skeleton.length_scale
                else:
                    translations[:, j, axis] += values[:, i] * skeleton.length_scale
        if rot_idx:
            order = "".join(dof[i][1] for i in rot_idx)
            m = Rotation.from_euler(order, values[:, rot_idx] * angle_scale)
            c = skeleton.axes[j]
            rotations[:, j] = (c * m * c.inv()).as_quat()
    moved = bool(np.any(translations[:, 1:] != skeleton.offsets[1:]))
    base = Skeleton(skeleton.names, skeleton.parents, skeleton.offsets, skeleton.end_sites)
    notes = [] if fps else [f"AMC stores no frame rate: assumed {DEFAULT_AMC_FPS:g} Hz (CMU's capture rate)"]
    return Motion(base, fps or DEFAULT_AMC_FPS, rotations=rotations, root_positions=translations[:, 0],
                  local_translations=translations if moved else None, warnings=notes,
                  source=None if path is None else str(path), format="amc",
                  meta={"units": _unit_name(skeleton.length_scale), "unit_scale": skeleton.length_scale,
                        "asf": skeleton.source,
                        "angle_unit": "rad" if angle_scale == 1.0 else "deg"})


def _unit_name(scale: float) -> str:
    """Name of a length unit (metres per unit) from :data:`UNIT_SCALES`, else ``inch/f``."""
    for name, value in UNIT_SCALES.items():
        if np.isclose(scale, value, rtol=1e-9):
            return name
    return f"inch/{INCH / scale:g}"


def _line_numbers(text: str) -> np.ndarray:
    """1-based numbers of the AMC lines that hold a bone name or frame number (same rule as the regex)."""
    lines = text.split("\n")
    keep = [i + 1 for i, line in enumerate(lines) if (s := line.strip()) and s[0] not in "#:"]
    return np.array(keep, dtype=np.int64)


def _first_bad_frame(frames: np.ndarray, n_frames: int) -> int:
    """First frame index where a bone's per-frame line sequence departs from 0, 1, 2, …"""
    m = min(len(frames), n_frames)
    bad = np.flatnonzero(frames[:m] != np.arange(m))
    if not bad.size:  # a prefix is right: the first frame after it lacks the bone
        return min(m, n_frames - 1)
    k = int(bad[0])
    return min(int(frames[k]), k)  # ahead: frame k lacks it; behind: frame frames[k] repeats it


def _values(rests: list[str], rows: np.ndarray, width: int, name: str, path, line_numbers) -> np.ndarray:
    """The numbers on the given lines as one float array, each line checked to hold ``width`` numbers."""
    chosen = [rests[i] for i in rows]
    counts = np.fromiter(map(len, map(str.split, chosen)), dtype=np.int64, count=len(chosen))
    bad = np.flatnonzero(counts != width)
    if bad.size:
        raise MotionFormatError(f"bone {name!r} needs {width} values, found {counts[bad[0]]}", path,
                                int(line_numbers[rows[bad[0]]]))
    try:
        values = np.array(" ".join(chosen).split(), dtype=np.float64)
    except ValueError:
        for k, rest in enumerate(chosen):
            try:
                np.array(rest.split(), dtype=np.float64)
            except ValueError:
                raise MotionFormatError(f"bone {name!r}: not a number in {rest.strip()!r}", path,
                                        int(line_numbers[rows[k]])) from None
        raise
    if not np.isfinite(values).all():
        k = int(np.flatnonzero(~np.isfinite(values))[0]) // width
        raise MotionFormatError(f"bone {name!r}: NaN or infinite value", path, int(line_numbers[rows[k]]))
    return values
