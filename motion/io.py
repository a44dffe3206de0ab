"""Load any supported motion file by extension and content; save one by extension, atomically.

Dispatch: a video extension (:data:`motion.formats.video.VIDEO_EXTENSIONS`) means a video, read by pose
estimation (:func:`motion.formats.video.read_video`); otherwise the content decides first (a file starting
with ``HIERARCHY`` is BVH, one with ``:FULLY-SPECIFIED`` / ``:DEGREES`` or a frame number followed by
``root`` is AMC), then the extension (:data:`FORMATS`), then
the Kinect reader's own sniffing (:func:`motion.formats.kinect.sniff_kinect`) for tables, JSON and text.
An ``.amc`` finds its ``.asf`` in the same folder when there is exactly one, or exactly one named after the
CMU take's subject (``16_15.amc`` → ``16.asf``); ``asf=`` overrides.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from .errors import MotionFormatError
from .formats import decode_text, unit_scale
from .formats.asfamc import AsfSkeleton, read_amc, read_asf
from .formats.bvh import read_bvh, write_bvh
from .formats.video import VIDEO_EXTENSIONS, read_video
from .motion import Motion

#: Bytes read to recognise a file's format.
SNIFF_BYTES = 8192


@dataclass(frozen=True)
class FormatInfo:
    """A readable motion format: its name, usual extensions and what it holds."""

    name: str
    extensions: tuple[str, ...]
    description: str


FORMATS: dict[str, FormatInfo] = {
    "bvh": FormatInfo("bvh", (".bvh",), "Biovision hierarchy: skeleton + per-frame joint rotations"),
    "amc": FormatInfo("amc", (".amc",), "Acclaim motion (CMU); needs its .asf skeleton"),
    "kinect": FormatInfo("kinect", (".csv", ".tsv", ".txt", ".json", ".skl"),
                         "Kinect v1/v2 joint positions: wide tables, Joint;x;y;z text, JSON"),
    "video": FormatInfo("video", VIDEO_EXTENSIONS,
                        "an ordinary video of one person walking (pose estimated; needs gaitweb[video])"),
}


def detect_format(path: str | PathLike) -> str:
    """Name of the format (a key of :data:`FORMATS`) of the file at ``path``."""
    path = Path(path)
    if path.suffix.lower() in FORMATS["video"].extensions and path.is_file():
        return "video"
    head = _head(path)
    if re.match(r"\s*HIERARCHY\b", head):
        return "bvh"
    # AMC/ASF keywords open a line with ":"; the multi-line searches cost ~80 µs each on a table's head
    colon_line = head.startswith(":") or "\n:" in head
    if (colon_line and re.search(r"^:(FULLY-SPECIFIED|DEGREES|RADIANS)\b", head, re.MULTILINE)) or re.match(
            r"(\s*#[^\n]*\n)*\s*\d+\s*\n\s*root\s", head):
        return "amc"
    suffix = path.suffix.lower()
    if suffix == ".asf" or (colon_line and re.search(r"^:bonedata\b", head, re.MULTILINE)):
        raise MotionFormatError("an .asf file holds only a skeleton; load its .amc motion and name the skeleton with --asf", path)
    if suffix in FORMATS["bvh"].extensions:
        return "bvh"
    if suffix in FORMATS["amc"].extensions:
        return "amc"
    if suffix in FORMATS["kinect"].extensions or _kinect().sniff_kinect(head):
        return "kinect"
    known = ", ".join(e for info in FORMATS.values() for e in info.extensions)
    raise MotionFormatError(f"unrecognized motion file (extension {suffix or 'none'!r}, content not BVH, AMC "
                            f"or a Kinect export; known: {known})", path)


def load(path: str | PathLike, *, asf: str | PathLike | AsfSkeleton | None = None,
         units: str | float | None = None, trim_glitches: bool = True, up: str | None = None) -> Motion:
    """Read one motion file of any supported format (metres, Y up; ``up`` names a BVH file's up axis, which
    is otherwise detected from the body).

    A Kinect recording split by time gaps gives its longest segment, with a warning naming the others;
    use :func:`load_segments` for all of them. ``units`` overrides the length unit of BVH and AMC files.
    """
    segments = load_segments(path, asf=asf, units=units, trim_glitches=trim_glitches, up=up)
    if len(segments) == 1:
        return segments[0]
    longest = max(range(len(segments)), key=lambda i: segments[i].n_frames)
    chosen = segments[longest]
    others = ", ".join(f"#{i + 1} ({m.n_frames} frames)" for i, m in enumerate(segments) if i != longest)
    chosen.warnings.append(f"recording has {len(segments)} segments separated by time gaps; using the longest "
                           f"(#{longest + 1}, {chosen.n_frames} frames), not {others}")
    return chosen


def load_segments(path: str | PathLike, *, asf: str | PathLike | AsfSkeleton | None = None,
                  units: str | float | None = None, trim_glitches: bool = True,
                  up: str | None = None) -> list[Motion]:
    """Every continuous segment of a motion file (one for BVH and AMC; Kinect time gaps split)."""
    fmt = detect_format(path)
    if fmt == "bvh":
        return [read_bvh(path, units=units, trim_glitches=trim_glitches, up=up)]
    if fmt == "amc":
        skeleton = asf if isinstance(asf, AsfSkeleton) else read_asf(asf if asf is not None else find_asf(path))
        if units is not None:
            skeleton = skeleton.scaled(unit_scale(units)[1] / skeleton.length_scale)
        return [read_amc(path, skeleton)]
    if fmt == "video":
        return read_video(path)
    segments = _kinect().read_kinect(path)
    if not segments:
        raise MotionFormatError("no joint data found", path)
    return segments


def find_asf(amc_path: str | PathLike) -> Path:
    """The ASF skeleton for an AMC file: the only ``.asf`` in its folder, or the only one named after the
    take's subject (CMU ``SS_TT.amc`` → ``SS.asf``)."""
    amc_path = Path(amc_path)
    candidates = sorted(p for p in amc_path.parent.iterdir() if p.suffix.lower() == ".asf" and p.is_file())
    if len(candidates) == 1:
        return candidates[0]
    subject = amc_path.stem.split("_")[0].lower()
    named = [p for p in candidates if p.stem.lower() == subject]
    if len(named) == 1:
        return named[0]
    if not candidates:
        raise MotionFormatError("no .asf skeleton in the same folder; name the skeleton file with --asf", amc_path)
    raise MotionFormatError(f"{len(candidates)} .asf skeletons in the folder ({', '.join(p.name for p in candidates)})"
                            "; name the skeleton file with --asf", amc_path)


#: Writers by extension: ``save`` dispatches on these the way ``load`` dispatches on :data:`FORMATS`.
WRITABLE = {".bvh": "bvh", ".csv": "kinect-csv", ".json": "kinect-json"}


def save(path: str | PathLike, motion: Motion) -> None:
    """Write ``motion`` to ``path`` in the format its extension names (:data:`WRITABLE`), atomically: BVH
    for a rotational motion; a wide Kinect CSV table or Kinect JSON for joint positions (a rotational
    motion is written as its joint positions)."""
    path = Path(path)
    kind = WRITABLE.get(path.suffix.lower())
    if kind is None:
        raise MotionFormatError(f"cannot write motion files with extension {path.suffix or 'none'!r} "
                                f"(writable: {', '.join(WRITABLE)})", path)
    if kind == "bvh":
        if not motion.is_rotational:
            raise MotionFormatError("BVH needs joint rotations and this motion has only positions; "
                                    "retarget it first (motion.retarget) or write .csv/.json", path)
        write_bvh(motion, path)
        return
    from .noise import write_kinect_csv, write_kinect_json  # the Kinect writers, imported on first use

    (write_kinect_json if kind == "kinect-json" else write_kinect_csv)(motion, path)


def save_bvh(motion: Motion, path: str | PathLike) -> None:
    """Write ``motion`` as BVH atomically: a temporary file in the same folder, then a rename."""
    write_bvh(motion, path)


def _head(path: Path) -> str:
    """The first :data:`SNIFF_BYTES` of a file as text (see :func:`motion.formats.read_text`)."""
    if not path.is_file():
        raise MotionFormatError("no such file" if not path.exists() else "not a regular file", path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(SNIFF_BYTES)
    except OSError as err:
        raise MotionFormatError(f"cannot read file: {err.strerror or err}", path) from err
    return decode_text(raw, path, truncated=True)


def _kinect():
    """The Kinect readers, imported on first use (they live in their own module)."""
    from .formats import kinect

    return kinect


__all__ = ["FORMATS", "WRITABLE", "FormatInfo", "detect_format", "find_asf", "load", "load_segments", "save",
           "save_bvh"]
