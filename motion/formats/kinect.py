"""Kinect-class skeleton recordings: wide tables, long ``Joint;x;y;z`` text and the documented JSON form.

Layouts (columns are always matched by joint NAME through :func:`motion.names.canonical_name`):
    wide    CSV/TSV/semicolon table with a header row: an optional time column, ``<Joint>_X`` /
            ``<Joint> X`` / ``<Joint>X`` / ``<Joint>.x`` coordinate columns (or ``<Joint> X, Y, Z`` where the
            Y and Z columns are bare), optional ``<Joint>_tracked`` state columns (0 not tracked,
            1 inferred, 2 tracked; or the SDK's NotTracked/Inferred/Tracked) and ``FloorPlane_A..D``;
            other columns are ignored (GaitKinect .skl, UCalgary BT Labs, Kinect Studio style exports).
    long    one ``Joint;x;y;z[;state]`` line per joint per frame; a frame starts when the first joint's
            name comes again (Andersson & Araujo 2015).
    json    ``{"sensor": "kinect-v2", "fps": 30, "frames": [{"t": 0.033, "joints": {"SpineBase": [x, y, z,
            state], ...}}]}`` — see docs/kinect-json.md.

Time column units are told from the median frame interval d: seconds when 0.002 ≤ d ≤ 1, milliseconds
when 2 ≤ d ≤ 1000, 100-ns ticks (Kinect v2 RelativeTime) when 2·10⁴ ≤ d ≤ 10⁷; a unit in the column name
(``time_ms``, ``Time (s)``, ``ticks``) wins. A wide table may declare its coordinate space and sensor in a
comment line (``# … space=world sensor=kinect-v2``; default camera space).

This module only parses (and writes: :func:`write_kinect_csv`, :func:`write_kinect_json`). Everything
after parsing — units, skeleton inference, time segments, resampling, body switches, legs out of view,
the walker frame — is the capture-cleaning pipeline of :mod:`motion.capture`, shared with other captures.
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass, field, replace
from functools import lru_cache
from os import PathLike
from pathlib import Path

import numpy as np
import pandas as pd

from ..atomic import atomic_path
from ..capture import SENSORS, THRESHOLDS, RawCapture, clean_capture
from ..errors import GaitwebError, MotionFormatError
from ..motion import NOT_TRACKED, TRACKED, Motion
from ..names import canonical_name, normalize
from . import read_text

_COORD = re.compile(r"^(?P<joint>.*?)[\s_.\-:]*(?P<axis>[xyz])$", re.IGNORECASE)
_STATE = re.compile(
    r"^(?P<joint>.+?)[\s_.\-:]*(?:tracked|tracking[\s_]?state|trackingstate|state|tracking)$", re.IGNORECASE
)
_TIME = re.compile(r"^(?:time|timestamp|t|relative[\s_]?time|ticks)(?:[\s_\-(\[].*)?$", re.IGNORECASE)
_STATE_WORD = re.compile(r"(?<![^\s,;\t])(not[\s_]?tracked|inferred|tracked)(?![^\s,;\t])", re.IGNORECASE)
_STATE_CODES = {"nottracked": "0", "inferred": "1", "tracked": "2"}
_DECLARATION = re.compile(r"\b(?P<key>space|sensor)\s*[=:]\s*(?P<value>[\w-]+)", re.IGNORECASE)
_FLOOR = re.compile(r"^floor[\s_]?(?:clip[\s_]?)?plane[\s_.\-]*(?P<c>[abcd])$", re.IGNORECASE)


@dataclass
class _Raw:
    """A recording as read: file joint names, positions (F, J, 3) in metres (NaN = missing)."""

    names: list[str]
    positions: np.ndarray
    tracking: np.ndarray | None
    times: np.ndarray | None  # seconds
    layout: str
    sensor: str | None = None
    fps: float | None = None
    meta: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------- text in
def _numbered_lines(text: str) -> list[tuple[int, str]]:
    """Non-blank lines with their 1-based numbers (any line ending, including bare CR)."""
    return [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip()]


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def sniff_kinect(text: str) -> bool:
    """Whether ``text`` looks like a Kinect-class recording this module reads (cheap: first lines only)."""
    head = text.lstrip("\ufeff \t\r\n")[:20000]
    if head.startswith("{"):
        return '"frames"' in head
    lines = [line for line in head.splitlines() if line.strip()][:2]
    if not lines or lines[0].lstrip().upper().startswith(("HIERARCHY", ":", "#!")):
        return False
    if _long_fields(lines[0]) is not None:
        return True
    try:
        columns = _classify_header(_split(lines[0], _delimiter(lines[0])))
    except MotionFormatError:
        return False
    return sum(canonical_name(j) is not None for j in columns.joints) >= 3


# ----------------------------------------------------------------------------- wide tables
def _delimiter(header: str) -> str:
    counts = {d: header.count(d) for d in ("\t", ",", ";")}
    best = max(counts, key=counts.get)
    if counts[best] == 0:
        return " "
    return best


def _split(line: str, delimiter: str, path=None, line_no: int | None = None) -> list[str]:
    if delimiter == " ":
        return line.split()
    try:
        return [cell.strip() for cell in next(csv.reader([line], delimiter=delimiter))]
    except csv.Error as err:  # e.g. a field over the csv module's size limit
        raise MotionFormatError(f"unreadable row ({err})", path, line_no) from None


@dataclass(frozen=True)
class _Columns:
    """What each header column holds (shared by every read of that header: not to be modified)."""

    joints: dict[str, list[int | None]]  # joint name → [x, y, z] column indices
    states: dict[str, int]
    time: int | None
    time_name: str | None
    floor: dict[str, int]
    ignored: tuple[str, ...]


def _classify_header(cells: list[str], path=None, line: int = 1) -> _Columns:
    """Map header cells to joint coordinates, tracking states, time and floor plane columns; an error
    names ``path`` and ``line``."""
    try:
        return _header_columns(tuple(cells))
    except MotionFormatError as err:
        raise MotionFormatError(err.reason, path, line) from None


@lru_cache(maxsize=64)
def _header_columns(cells: tuple[str, ...]) -> _Columns:
    """:func:`_classify_header` once per distinct header (a sensor's exports repeat one; ~100 cells × 4
    regular expressions cost ~0.4 ms a read)."""
    joints: dict[str, list[int | None]] = {}
    states: dict[str, int] = {}
    floor: dict[str, int] = {}
    time = time_name = None
    ignored: list[str] = []
    last_joint: str | None = None
    for i, cell in enumerate(cells):
        if time is None and _TIME.match(cell):
            time, time_name = i, cell
            continue
        if m := _FLOOR.match(cell):
            floor[m["c"].upper()] = i
            continue
        if m := _STATE.match(cell):
            states[m["joint"].strip()] = i
            continue
        m = _COORD.match(cell)
        if m is None:
            ignored.append(cell)
            last_joint = None
            continue
        joint, axis = m["joint"].strip(), "xyz".index(m["axis"].lower())
        if not joint:  # "Foot Left X, Y, Z": bare Y and Z belong to the joint before
            if last_joint is None:
                ignored.append(cell)
                continue
            joint = last_joint
        slots = joints.setdefault(joint, [None, None, None])
        if slots[axis] is not None:
            raise MotionFormatError(
                f"header: joint {joint!r} has two {'XYZ'[axis]} columns ({slots[axis] + 1} and {i + 1})"
            )
        slots[axis] = i
        last_joint = joint
    complete = {j: c for j, c in joints.items() if None not in c}
    for j, c in joints.items():  # a known joint with a coordinate missing is an error; others are extras
        if j not in complete and canonical_name(j) is not None:
            missing = "/".join("XYZ"[a] for a in range(3) if c[a] is None)
            raise MotionFormatError(f"header: joint {j!r} has no {missing} column")
    ignored += [cells[i] for j, c in joints.items() if j not in complete for i in c if i is not None]
    return _Columns(complete, states, time, time_name, floor, tuple(ignored))


def _parse_wide(text: str, path) -> _Raw:
    lines = _numbered_lines(text)
    comments = [line for _, line in lines if line.lstrip().startswith("#")]
    lines = [(n, line) for n, line in lines if not line.lstrip().startswith("#")]
    if not lines:
        raise MotionFormatError("empty file: no header row and no frames", path)
    declared = {m["key"].lower(): m["value"] for c in comments for m in _DECLARATION.finditer(c)}
    header_no, header = lines[0]
    delimiter = _delimiter(header)
    cells = _split(header, delimiter, path, header_no)
    if sum(_is_number(c) for c in cells) > len(cells) / 2:
        raise MotionFormatError(
            "no header row: the first line holds numbers; a wide Kinect table needs "
            "column names such as SpineBase_X",
            path,
            header_no,
        )
    columns = _classify_header(cells, path, header_no)
    if not columns.joints:
        raise MotionFormatError(
            "no joint columns found in the header (expected <Joint>_X, <Joint>_Y, <Joint>_Z)", path, header_no
        )
    body = lines[1:]
    if not body:
        raise MotionFormatError("the table has a header but no frames", path, header_no)
    if columns.states and _STATE_WORD.search(body[0][1]):  # Kinect SDK enum names instead of 0/1/2
        body = [(n, _STATE_WORD.sub(lambda m: _STATE_CODES[normalize(m[1])], line)) for n, line in body]
    numbers = [n for n, _ in body]
    names = sorted(columns.joints)
    state_cols = [columns.states.get(j) for j in names]
    floor_cols = [columns.floor[c] for c in "ABCD"] if len(columns.floor) == 4 else []
    time_cols = [] if columns.time is None else [columns.time]
    coords = [c for j in names for c in columns.joints[j]]
    states_present = [c for c in state_cols if c is not None]
    needed = coords + states_present + time_cols + floor_cols
    table = _table_values(body, cells, delimiter, needed, path)
    values = table[:, : len(coords)].reshape(len(body), len(names), 3)
    tracking = None
    if states_present:
        states = table[:, len(coords) : len(coords) + len(states_present)]
        bad = (states != 0) & (states != 1) & (states != 2)
        if bad.any():  # the first column (in joint order) holding a bad state, at its first bad row
            k = int(np.flatnonzero(bad.any(axis=0))[0])
            r = int(np.flatnonzero(bad[:, k])[0])
            raise MotionFormatError(
                f"column {cells[states_present[k]]!r}: tracking state must be 0, 1 or 2, got {states[r, k]:g}",
                path,
                numbers[r],
            )
        tracking = np.full((len(body), len(names)), TRACKED, dtype=np.int8)
        tracking[:, [j for j, c in enumerate(state_cols) if c is not None]] = states.astype(np.int8)
    times = None
    meta: dict = {"line_numbers": (numbers[0], numbers[-1])}
    offset = len(coords) + len(states_present)
    if time_cols:
        times = _seconds(table[:, offset], columns.time_name or "", numbers, path, meta)
    if floor_cols:
        meta["sensor_floor_plane"] = table[0, offset + len(time_cols) :].tolist()
    if columns.ignored:
        meta["ignored_columns"] = list(columns.ignored)
    space = declared.get("space", "camera").lower()
    if space not in ("camera", "world"):
        raise MotionFormatError(f'comment "space={space}": not camera or world', path, lines[0][0])
    meta["space"] = space
    sensor = declared.get("sensor")
    if sensor is not None and sensor not in (*SENSORS, "kinect"):
        raise MotionFormatError(f'comment "sensor={sensor}": not one of {", ".join((*SENSORS, "kinect"))}', path)
    return _Raw(names, values, tracking, times, "wide", sensor=sensor, meta=meta)


def _table_values(
    body: list[tuple[int, str]], header: list[str], delimiter: str, needed: list[int], path
) -> np.ndarray:
    """Float table (rows, ``needed`` columns): plain decimals read as integers, else numpy's then pandas'
    C parser for a well-formed table; otherwise the rows are split and converted cell by cell, which names
    the offending line and column."""
    if delimiter != " ":
        table = _plain_decimals([line for _, line in body], delimiter, len(header))
        if table is not None:
            return table[:, needed]
    if delimiter != " " and not any('"' in line for _, line in body):
        expected = len(header) - 1
        lines = [
            line[: len(line.rstrip()) - 1]
            if line.count(delimiter) == expected + 1 and line.rstrip().endswith(delimiter)
            else line
            for _, line in body
        ]
        if all(line.count(delimiter) == expected for line in lines):
            table = _loadtxt(lines, delimiter, needed)
            if table is not None and len(table) == len(body) and not np.isinf(table).any():
                return table
            try:
                frame = pd.read_csv(
                    io.StringIO("\n".join(lines)),
                    sep=delimiter,
                    header=None,
                    usecols=needed,
                    dtype=np.float64,
                    skipinitialspace=True,
                    keep_default_na=False,
                    na_values=["", "nan", "NaN"],
                )
            except (ValueError, pd.errors.ParserError):
                frame = None
            if frame is not None and len(frame) == len(body):
                table = frame[needed].to_numpy(dtype=np.float64)
                if not np.isinf(table).any():
                    return table
    rows = []
    for n, line in body:
        row = _split(line, delimiter, path, n)
        if len(row) == len(header) + 1 and row[-1] == "":
            row = row[:-1]
        if len(row) != len(header):
            raise MotionFormatError(f"row has {len(row)} cells but the header has {len(header)}", path, n)
        rows.append(row)
    return _numeric(rows, [n for n, _ in body], needed, header, path)


#: Powers of ten that are exact doubles, by exponent (a plain decimal of at most 15 digits divides by one).
_POW10 = 10.0 ** np.arange(16)


def _plain_decimals(lines: list[str], delimiter: str, n_columns: int) -> np.ndarray | None:
    """The table (rows, ``n_columns``) when every cell is a plain decimal (an optional leading ``-``, at most
    one ``.``, 1 to 15 digits), else None (loadtxt and the slower paths take it).

    The cell's digits are read as one integer m by numpy's integer reader and divided by 10**k, k digits
    after the point: m < 2**53 and 10**k are exact doubles and IEEE division rounds correctly, so this is
    the double strtod (and so loadtxt) gives, at a third of loadtxt's cost (integers, not floats, parsed).
    """
    data = ("\n".join(lines) + "\n").encode()
    if data.translate(None, b"0123456789.-\n" + delimiter.encode()):
        return None
    u = np.frombuffer(data, np.uint8)
    after_cell = (u == ord(delimiter)) | (u == 10)
    ends = np.flatnonzero(after_cell)
    if len(ends) != len(lines) * n_columns or not (u[ends[n_columns - 1 :: n_columns]] == 10).all():
        return None  # a row with more or fewer cells than the header
    starts = np.concatenate(([0], ends[:-1] + 1))
    dots = np.flatnonzero(u == 46)
    dot_cells = np.searchsorted(ends, dots)
    minus = np.flatnonzero(u == 45)
    minus_cells = np.searchsorted(ends, minus)
    n_digits = ends - starts
    n_digits[dot_cells] -= 1
    n_digits[minus_cells] -= 1
    one_point, leading_minus = (np.diff(dot_cells) > 0).all(), (minus == starts[minus_cells]).all()
    if not (one_point and leading_minus and 1 <= n_digits.min() <= n_digits.max() <= 15):
        return None
    digits = data[:-1].translate(bytes.maketrans(b"\n", delimiter.encode()), b".-")
    mantissas = np.fromstring(digits, dtype=np.int64, sep=delimiter)
    decimals = np.zeros(len(ends), np.intp)
    decimals[dot_cells] = ends[dot_cells] - dots - 1
    values = mantissas / _POW10[decimals]
    values[minus_cells] = -values[minus_cells]
    return values.reshape(len(lines), n_columns)


def _loadtxt(lines: list[str], delimiter: str, needed: list[int]) -> np.ndarray | None:
    """The ``needed`` columns of a table whose every cell is a number (NaN allowed), by numpy's C reader,
    which costs a fraction of pandas' per-column frame; None when a cell is empty or not a number (pandas
    and then the cell-by-cell path take those)."""
    try:
        return np.loadtxt(io.StringIO("\n".join(lines)), delimiter=delimiter, usecols=needed, ndmin=2,
                          dtype=np.float64, comments=None)
    except ValueError:
        return None


def _numeric(
    rows: list[list[str]], numbers: list[int], cols: list[int], header: list[str], path
) -> np.ndarray:
    """Float array (rows, cols); empty cells and NaN mean missing; anything else non-numeric is an error."""
    try:
        table = np.array([[row[c] or "nan" for c in cols] for row in rows], dtype=np.float64)
    except ValueError:
        table = None
    if table is None or np.isinf(table).any():
        for r, row in enumerate(rows):
            for c in cols:
                cell = row[c] or "nan"
                if not _is_number(cell) or np.isinf(float(cell)):
                    raise MotionFormatError(
                        f"column {header[c]!r}: {row[c]!r} is not a finite number", path, numbers[r]
                    ) from None
    return table.reshape(len(rows), len(cols))


def _seconds(values: np.ndarray, name: str, numbers: list[int], path, meta: dict) -> np.ndarray:
    """Time column → seconds (unit from the column name, else from the median frame interval)."""
    if np.isnan(values).any():
        r = int(np.flatnonzero(np.isnan(values))[0])
        raise MotionFormatError(f"time column {name!r} has an empty cell", path, numbers[r])
    steps = np.diff(values)
    back = np.flatnonzero(steps < 0)
    if len(back):
        raise MotionFormatError(
            f"time column {name!r} goes backwards ({values[back[0]]:g} then {values[back[0] + 1]:g})",
            path,
            numbers[back[0] + 1],
        )
    lowered = name.lower()
    if re.search(r"tick|100\s*ns", lowered):
        unit = "ticks"
    elif re.search(r"(^|[\s_(\[])ms\b|millis", lowered):
        unit = "ms"
    elif re.search(r"(^|[\s_(\[])(s|sec|secs|seconds)\b", lowered):
        unit = "s"
    else:
        positive = steps[steps > 0]
        if len(positive) == 0:
            raise MotionFormatError(f"time column {name!r}: every frame has the same time", path, numbers[0])
        d = float(np.median(positive))
        unit = "s" if 0.002 <= d <= 1.0 else "ms" if 2 <= d <= 1000 else "ticks" if 2e4 <= d <= 1e7 else None
        if unit is None:
            raise MotionFormatError(
                f"time column {name!r}: cannot tell the unit from a median frame interval "
                f"of {d:g} (seconds 0.002–1, milliseconds 2–1000, 100-ns ticks 2e4–1e7)",
                path,
                numbers[0],
            )
    meta["time_unit"] = unit
    return (values - values[0]) * {"s": 1.0, "ms": 1e-3, "ticks": 1e-7}[unit]


# ----------------------------------------------------------------------------- long text
def _long_fields(line: str) -> list[str] | None:
    """Fields of a ``Joint;x;y;z[;state]`` line, or None when the line is not one."""
    fields = [f.strip() for f in line.split(";")]
    if len(fields) not in (4, 5) or not fields[0] or _is_number(fields[0]):
        return None
    return fields if all(_is_number(f) for f in fields[1:4]) else None


def _parse_long(text: str, path) -> _Raw:
    lines = _numbered_lines(text)
    fast = _parse_long_regular(lines)
    if fast is not None:
        return fast
    first = lines[0][1].split(";")[0].strip()
    frames: list[dict[str, list[str]]] = []
    starts: list[int] = []
    for n, line in lines:
        fields = [f.strip() for f in line.split(";")]
        if len(fields) not in (4, 5) or not fields[0]:
            raise MotionFormatError(
                f"expected Joint;x;y;z (4 or 5 fields separated by ';'), got {len(fields)} field(s)", path, n
            )
        if fields[0] == first:
            frames.append({})
            starts.append(n)
        if fields[0] in frames[-1]:
            raise MotionFormatError(
                f"joint {fields[0]!r} appears twice in the frame that starts at line {starts[-1]}", path, n
            )
        for f in fields[1:]:
            if not _is_number(f) or not np.isfinite(float(f)):
                raise MotionFormatError(f"joint {fields[0]!r}: {f!r} is not a finite number", path, n)
        frames[-1][fields[0]] = fields[1:] + [""] * (5 - len(fields))
    names = sorted(frames[0])
    warnings = []
    bad = [i for i, fr in enumerate(frames) if fr.keys() != frames[0].keys()]
    if bad:
        if bad != [len(frames) - 1]:
            raise MotionFormatError(
                f"frame {bad[0] + 1} lists the joints {sorted(frames[bad[0]])} but the first "
                f"frame lists {names}",
                path,
                starts[bad[0]],
            )
        warnings.append(f"the last frame (line {starts[-1]}) is incomplete and was dropped")
        frames = frames[:-1]
    if not frames:
        raise MotionFormatError("no complete frame", path, starts[0])
    values = np.array([[fr[j][:3] for j in names] for fr in frames], dtype=np.float64)
    tracking = None
    if any(fr[j][3] for fr in frames for j in names):
        try:
            tracking = np.array([[int(fr[j][3] or TRACKED) for j in names] for fr in frames], dtype=np.int8)
        except ValueError:
            raise MotionFormatError("tracking states (fifth field) must be 0, 1 or 2", path) from None
        if not np.isin(tracking, (0, 1, 2)).all():
            raise MotionFormatError("tracking states (fifth field) must be 0, 1 or 2", path)
    return _Raw(
        names,
        values,
        tracking,
        None,
        "long",
        meta={"line_numbers": (starts[0], lines[-1][0])},
        warnings=warnings,
    )


def _parse_long_regular(lines: list[tuple[int, str]]) -> _Raw | None:
    """Vectorized reading of a long text whose every frame lists the same joints in the same order (all
    real files); None for anything else, which the line-by-line reader then reports precisely."""
    split = [line.split(";") for _, line in lines]
    widths = {len(f) for f in split}
    if len(widths) != 1 or not widths <= {4, 5} or max(len(f[0]) for f in split) > 64:
        return None  # a giant label would make a fixed-width array as wide as it for every line
    labels = np.array([f[0].strip() for f in split])
    try:
        numbers = np.array([f[1:] for f in split], dtype=np.float64)
    except ValueError:
        return None
    starts = np.flatnonzero(labels == labels[0])
    per_frame = int(starts[1] - starts[0]) if len(starts) > 1 else len(labels)
    complete = len(labels) // per_frame
    joint_names = labels[:per_frame]
    if (
        not np.isfinite(numbers).all()
        or len(set(joint_names)) != per_frame
        or not (labels[: complete * per_frame].reshape(complete, per_frame) == joint_names).all()
        or not (labels[complete * per_frame :] == joint_names[: len(labels) - complete * per_frame]).all()
    ):
        return None
    warnings = []
    if len(labels) > complete * per_frame:
        warnings.append(
            f"the last frame (line {lines[complete * per_frame][0]}) is incomplete and was dropped"
        )
    frames = numbers[: complete * per_frame].reshape(complete, per_frame, -1)
    order = np.argsort(joint_names, kind="stable")
    tracking = None
    if frames.shape[2] == 4:
        if not np.isin(frames[..., 3], (0, 1, 2)).all():
            return None
        tracking = frames[:, order, 3].astype(np.int8)
    return _Raw(
        [str(n) for n in joint_names[order]],
        frames[:, order, :3],
        tracking,
        None,
        "long",
        meta={"line_numbers": (lines[0][0], lines[-1][0])},
        warnings=warnings,
    )


# ----------------------------------------------------------------------------- JSON
def _parse_json(text: str, path) -> _Raw:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise MotionFormatError(f"invalid JSON: {err.msg}", path, err.lineno) from None
    except RecursionError:
        raise MotionFormatError("invalid JSON: nested too deeply", path) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list) or not doc["frames"]:
        raise MotionFormatError('JSON: expected an object with a non-empty "frames" list', path)
    sensor = doc.get("sensor")
    if sensor is not None and sensor not in (*SENSORS, "kinect"):
        raise MotionFormatError(
            f'JSON field "sensor": {sensor!r} is not one of {", ".join((*SENSORS, "kinect"))}', path
        )
    fps = doc.get("fps")
    if fps is not None and (not isinstance(fps, int | float) or isinstance(fps, bool) or not 0 < fps < 1e4):
        raise MotionFormatError(f'JSON field "fps": {fps!r} is not a positive number', path)
    units = doc.get("units", "m")
    scale = {"m": 1.0, "cm": 0.01, "mm": 0.001}.get(units) if isinstance(units, str) else None
    if scale is None:
        raise MotionFormatError(f'JSON field "units": {units!r} is not one of m, cm, mm', path)
    names: list[str] | None = None
    values, states, times = [], [], []
    for i, frame in enumerate(doc["frames"]):
        where = f"frames[{i}]"
        if not isinstance(frame, dict) or not isinstance(frame.get("joints"), dict) or not frame["joints"]:
            raise MotionFormatError(
                f'JSON {where}: expected an object with a non-empty "joints" object', path
            )
        if names is None:
            names = sorted(frame["joints"])
        elif sorted(frame["joints"]) != names:
            raise MotionFormatError(
                f"JSON {where}.joints: joints differ from frames[0] ({sorted(frame['joints'])} vs {names})",
                path,
            )
        row, state = [], []
        for j in names:
            v = frame["joints"][j]
            ok = (
                isinstance(v, list)
                and len(v) in (3, 4)
                and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
                and np.isfinite(v).all()
                and (len(v) == 3 or v[3] in (0, 1, 2))
            )
            if not ok:
                raise MotionFormatError(
                    f"JSON {where}.joints.{j}: expected [x, y, z] or [x, y, z, state] with "
                    "finite numbers and state 0, 1 or 2",
                    path,
                )
            row.append(v[:3])
            state.append(int(v[3]) if len(v) == 4 else TRACKED)
        values.append(row)
        states.append(state)
        if "t" in frame:
            t = frame["t"]
            if not isinstance(t, int | float) or isinstance(t, bool) or not np.isfinite(t):
                raise MotionFormatError(f"JSON {where}.t: {t!r} is not a number (seconds)", path)
            times.append(float(t))
    if times and len(times) != len(values):
        raise MotionFormatError('JSON: "t" must be given on every frame or on none', path)
    t = np.array(times) if times else None
    if t is not None and (np.diff(t) < 0).any():
        i = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
        raise MotionFormatError(f"JSON frames[{i}].t: time goes backwards", path)
    space = doc.get("space", "camera")
    if space not in ("camera", "world"):
        raise MotionFormatError(f'JSON field "space": {space!r} is not "camera" or "world"', path)
    return _Raw(
        names,
        np.array(values, dtype=np.float64) * scale,
        np.array(states, dtype=np.int8),
        None if t is None else t - t[0],
        "json",
        sensor=sensor,
        fps=fps,
        meta={"space": space},
    )


# ----------------------------------------------------------------------------- to the cleaning
def _capture(raw: _Raw, path) -> RawCapture:
    """The parsed arrays as the cleaning pipeline's input (:class:`motion.capture.RawCapture`)."""
    return RawCapture(names=raw.names, positions=raw.positions, times=raw.times, tracking=raw.tracking,
                      fps=raw.fps, space=raw.meta.get("space", "camera"), sensor=raw.sensor, source=str(path),
                      layout=raw.layout, units_declared=raw.layout == "json",
                      meta={k: v for k, v in raw.meta.items() if k != "space"}, warnings=list(raw.warnings))


def _first_line(text: str) -> str:
    """The first non-blank line of ``text`` as ``text.splitlines()`` gives it, splitting a growing prefix
    (the whole of a 100 kB table costs ~0.15 ms): a prefix's lines but its last are whole lines of the text."""
    size = 4096
    while size < len(text):
        lines = text[:size].splitlines()[:-1]
        if (first := next((line for line in lines if line.strip()), None)) is not None:
            return first
        size *= 4
    return next((line for line in text.splitlines() if line.strip()), "")


def _layout(text: str) -> str:
    head = text.lstrip("\ufeff \t\r\n")
    if head.startswith(("{", "[")):
        return "json"
    first = _first_line(head)
    fields = [f.strip() for f in first.split(";")]
    looks_long = (
        len(fields) >= 2 and fields[0] and not _is_number(fields[0]) and all(map(_is_number, fields[1:]))
    )
    return "long" if looks_long else "wide"


_PARSERS = {"json": _parse_json, "long": _parse_long, "wide": _parse_wide}


def parse_kinect(
    text: str,
    path: str | PathLike = "<memory>",
    *,
    clean: bool = True,
    walker_frame: bool = True,
    max_gap_s: float = THRESHOLDS.max_gap_s,
) -> list[Motion]:
    """Segments of a Kinect-class recording given as text (see :func:`read_kinect`)."""
    if not text.strip():
        raise MotionFormatError("empty file", path)
    raw = _PARSERS[_layout(text)](text, path)
    segments, _ = clean_capture(_capture(raw, path), clean=clean, walker_frame=walker_frame,
                                thresholds=replace(THRESHOLDS, max_gap_s=max_gap_s))
    return segments


def read_kinect(
    path: str | PathLike, *, clean: bool = True, walker_frame: bool = True, max_gap_s: float = THRESHOLDS.max_gap_s
) -> list[Motion]:
    """Read a Kinect-class recording (wide table, long text or JSON) into position-only Motions, one per
    usable segment (time gaps split it; with ``clean`` so do body switches and legs out of view).

    Parsing is this module's; everything after it is :func:`motion.capture.clean_capture`'s pipeline. Each
    Motion keeps the file's joint names (mapped to the canonical vocabulary), ``tracking``, ``fps``,
    ``format`` ("kinect-v1", "kinect-v2" or "kinect"), and in ``meta``: ``sensor``, ``layout``, ``flags``,
    ``start_s``, ``segment`` / ``n_segments``; with ``walker_frame`` it is moved to the walker frame,
    otherwise it stays in the sensor's camera space.
    """
    return parse_kinect(read_text(path), path, clean=clean, walker_frame=walker_frame, max_gap_s=max_gap_s)


# ----------------------------------------------------------------------------- writers
def _tracking_of(motion: Motion) -> np.ndarray:
    if motion.tracking is not None:
        return motion.tracking
    return np.where(np.isnan(motion.positions).any(axis=2), NOT_TRACKED, TRACKED).astype(np.int8)


def _atomic_write(path: str | PathLike, write) -> None:
    """Call ``write(temporary_path)`` then rename onto ``path``, so a failure leaves nothing half-written."""
    try:
        with atomic_path(path) as tmp:
            write(tmp)
    except OSError as err:
        raise GaitwebError(f"{path}: cannot write: {err.strerror or err}") from err


def _sensor_name(motion: Motion) -> str:
    return motion.meta.get("sensor") or (motion.format if motion.format.startswith("kinect") else "kinect")


def write_kinect_csv(motion: Motion, path: str | PathLike) -> None:
    """Write a motion's joint positions as a wide Kinect CSV table: ``time_ms`` then ``<Joint>_X``, ``_Y``,
    ``_Z`` (metres) and ``_tracked`` (0/1/2) per joint; missing positions are empty cells.

    A first comment line ``# gaitweb Kinect table: space=world sensor=kinect-v2`` says which coordinate
    space the table holds (``camera`` for camera-space captures, ``world`` otherwise): without it the
    reader takes a table for the sensor's camera space and would judge walker-frame legs out of view."""
    motion = motion if motion.positions is not None else motion.as_positions()
    tracking = _tracking_of(motion)
    columns: dict[str, np.ndarray] = {"time_ms": np.round(motion.times * 1000.0, 3)}
    for j, name in enumerate(motion.skeleton.names):
        columns.update({f"{name}_{axis}": motion.positions[:, j, k] for k, axis in enumerate("XYZ")})
        columns[f"{name}_tracked"] = tracking[:, j].astype(int)
    table = pd.DataFrame(columns)
    space = "camera" if motion.meta.get("space") == "camera" else "world"

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as out:
            out.write(f"# gaitweb Kinect table: space={space} sensor={_sensor_name(motion)}\n")
            table.to_csv(out, index=False, na_rep="", float_format="%.5f", lineterminator="\n")

    _atomic_write(path, write)


def write_kinect_json(motion: Motion, path: str | PathLike) -> None:
    """Write a motion's joint positions in the documented Kinect JSON form (docs/kinect-json.md), with
    ``space`` "camera" for camera-space captures and "world" otherwise; lost joints are [0, 0, 0, 0]."""
    motion = motion if motion.positions is not None else motion.as_positions()
    tracking = _tracking_of(motion)
    values = np.concatenate([np.nan_to_num(np.round(motion.positions, 5)), tracking[..., None]], axis=2)
    values[tracking == NOT_TRACKED, :3] = 0.0
    names = motion.skeleton.names
    frames = [{"t": round(float(t), 6), "joints": dict(zip(names, row.tolist(), strict=True))}
              for t, row in zip(motion.times, values, strict=True)]
    doc = {"sensor": _sensor_name(motion), "fps": motion.fps, "units": "m",
           "space": "camera" if motion.meta.get("space") == "camera" else "world", "frames": frames}

    def dump(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as out:
            json.dump(doc, out, separators=(",", ":"))

    _atomic_write(path, dump)


def write_capture(motion: Motion, path: str | PathLike) -> None:
    """Write joint positions as Kinect JSON (``.json``) or a wide CSV table (any other name)."""
    (write_kinect_json if Path(path).suffix.lower() == ".json" else write_kinect_csv)(motion, path)
