"""Command-line commands of the motion wing (gathered into ``gaitweb`` by study/cli.py).

``gaitweb motion info FILE…``     format, joints and their canonical names, frames, rate, units, warnings and
                                  every gait cycle (``--json`` for a machine-readable list)
``gaitweb motion convert IN OUT`` any readable motion to BVH (rotational motions), Kinect JSON or a wide CSV
``gaitweb motion walker``         a procedural walker as BVH, optionally with a noisy Kinect capture
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from .cycles import FEET, recording_cycles
from .errors import GaitwebError, MotionFormatError
from .formats import UNIT_SCALES
from .io import load, load_segments, save_bvh
from .motion import Motion
from .names import GENDERS

UNIT_CHOICES = ("auto", *UNIT_SCALES)
UP_CHOICES = ("auto", "x", "y", "z", "-x", "-y", "-z")


def _auto(value: str | None) -> str | None:
    """A ``--units``/``--up`` choice as the readers take it ("auto" → None: detect)."""
    return None if value in (None, "auto") else value


def describe_file(path: str | Path, *, asf: str | None = None, units: str | None = None,
                  up: str | None = None) -> dict:
    """Everything ``motion info`` reports about one file, as JSON-ready data. A Kinect recording split by
    time gaps is described segment by segment: frames are summed, every cycle carries its ``segment``, its
    frames (and event times) count within that segment and its ``start_s`` from the recording's start."""
    segments = load_segments(path, asf=asf, units=_auto(units), up=_auto(up))
    first = segments[0]
    sk = first.skeleton
    warnings: list[str] = []
    for segment in segments:
        warnings.extend(w for w in segment.warnings if w not in warnings)
    recording = recording_cycles(segments, source=str(path))
    cycles, rejected = [], {}
    for part in recording.segments:
        offset = float(part.motion.meta.get("start_s", 0.0)) if len(segments) > 1 else 0.0
        for cycle in part.cycles():
            entry = cycle.as_dict()
            entry.update(segment=part.index, start_s=offset + cycle.start_s)
            cycles.append(entry)
        for reason, count in (part.search.rejection_counts() if part.search else {}).items():
            rejected[reason] = rejected.get(reason, 0) + count
    notes = [f"segment {part.index}: {part.note}" if len(segments) > 1 else part.note
             for part in recording.segments if part.note]
    frames = sum(s.n_frames for s in segments)
    return {
        "file": str(path),
        "format": first.format,
        "frames": frames,
        "fps": first.fps,
        "duration_s": sum(s.duration for s in segments),
        "units": first.meta.get("units", "m"),
        "rotational": first.is_rotational,
        "segments": len(segments),
        "joints": [{"name": name, "canonical": canonical} for name, canonical in zip(sk.names, sk.canonical_of,
                                                                                      strict=True)],
        "warnings": warnings,
        "flags": sorted({f for s in segments for f in s.meta.get("flags", [])}),
        "cycles": cycles,
        "rejected_cycles": rejected,
        "cycle_notes": notes,
    }


def _print_info(info: dict) -> None:
    echo = click.echo
    echo(info["file"])
    seg = f", {info['segments']} segments" if info["segments"] > 1 else ""
    kind = "rotations" if info["rotational"] else "positions only"
    echo(f"  format {info['format']} ({kind}), {info['frames']} frames at {info['fps']:.6g} Hz "
         f"({info['duration_s']:.2f} s{seg}), source units {info['units']}")
    joints = ", ".join(j["name"] + (f"→{j['canonical']}" if j["canonical"] else "") for j in info["joints"])
    echo(f"  joints ({len(info['joints'])}): {joints}")
    for warning in info["warnings"]:
        echo(f"  warning: {warning}")
    cycles = info["cycles"]
    per_foot = ", ".join(f"{sum(c['foot'] == foot for c in cycles)} {foot}" for foot in FEET)
    echo(f"  gait cycles: {len(cycles)}" + (f" ({per_foot})" if cycles else ""))
    for c in cycles:
        where = f" [segment {c['segment']}]" if info["segments"] > 1 else ""
        echo(f"    {c['foot']:<5} toe-off {c['start_s']:7.3f} s  frames {c['start_frame']:8.2f}–{c['end_frame']:8.2f}"
             f"  {c['duration_s']:.3f} s{where}")
    for note in info["cycle_notes"]:
        echo(f"  no gait cycles: {note}")
    if info["rejected_cycles"]:
        left_out = ", ".join(f"{reason} {n}" for reason, n in sorted(info["rejected_cycles"].items()))
        echo(f"  left out: {left_out}")


@click.group("motion")
def motion_group() -> None:
    """Motion files: inspect, convert, generate procedural walkers."""


@motion_group.command("info")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list, one object per file.")
@click.option("--asf", type=click.Path(exists=True, dir_okay=False),
              help="Skeleton for .amc files (default: the only .asf in the same folder).")
@click.option("--units", type=click.Choice(UNIT_CHOICES), default="auto", show_default=True,
              help="Length unit of BVH/AMC files (auto: told from the skeleton's size).")
@click.option("--up", type=click.Choice(UP_CHOICES), default="auto", show_default=True,
              help="Up axis of BVH files (auto: told from the body; others are turned to Y up).")
def info_command(files: tuple[str, ...], as_json: bool, asf: str | None, units: str, up: str) -> None:
    """Format, joints (with their canonical names), frames, rate, units, warnings and gait cycles of FILES."""
    infos = [describe_file(path, asf=asf, units=units, up=up) for path in files]
    if as_json:
        click.echo(json.dumps(infos, indent=2))
        return
    for info in infos:
        _print_info(info)


@motion_group.command("convert")
@click.argument("source", metavar="IN", type=click.Path(dir_okay=False))
@click.argument("target", metavar="OUT", type=click.Path(dir_okay=False, writable=True))
@click.option("--asf", type=click.Path(exists=True, dir_okay=False), help="Skeleton for an .amc input.")
@click.option("--units", type=click.Choice(UNIT_CHOICES), default="auto", show_default=True,
              help="Length unit of a BVH/AMC input.")
@click.option("--up", type=click.Choice(UP_CHOICES), default="auto", show_default=True,
              help="Up axis of a BVH input (auto: told from the body).")
def convert_command(source: str, target: str, asf: str | None, units: str, up: str) -> None:
    """Read IN (any supported format) and write OUT: .bvh (rotational motions, metres), .json (joint positions
    in the Kinect JSON form, walker frame) or .csv (joint positions as a Kinect wide table; readers take a
    table for camera space, so prefer .json for what was read from a file)."""
    suffix = Path(target).suffix.lower()
    if suffix not in (".bvh", ".csv", ".json"):
        raise GaitwebError(f"{target}: output must be .bvh, .csv or .json, not {suffix or 'no extension'!r}")
    motion = load(source, asf=asf, units=_auto(units), up=_auto(up))
    if suffix == ".bvh":
        if not motion.is_rotational:
            raise MotionFormatError("has joint positions only (a Kinect-class recording); BVH needs joint "
                                    "rotations: convert it to .csv, or retarget it onto a skeleton first", source)
        save_bvh(motion, target)
    else:
        from .formats.kinect import write_capture  # pandas: only for this command

        write_capture(motion, target)
    click.echo(f"{target}: {motion.n_frames} frames at {motion.fps:.6g} Hz from {source}")


@motion_group.command("walker")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the walker's parameters.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True, help="BVH file to write.")
@click.option("--duration", type=click.FloatRange(min=0.5, max=600), default=6.0, show_default=True,
              help="Seconds of walking.")
@click.option("--fps", type=click.FloatRange(min=10, max=1000), default=60.0, show_default=True)
@click.option("--gender", type=click.Choice(GENDERS), default=None,
              help="Presentation the parameters are drawn for (default: drawn from the seed).")
@click.option("--kinect", "kinect_path", type=click.Path(dir_okay=False),
              help="Also write a noisy Kinect v2 capture of the walk: a wide CSV table, or Kinect JSON for .json.")
@click.option("--camera", type=click.Choice(["side", "front", "oblique", "none"]), default="side", show_default=True,
              help="Where the simulated sensor stands (none: walker-frame coordinates).")
@click.option("--noise-seed", type=int, default=None, help="Seed of the sensor noise (default: --seed).")
def walker_command(seed: int, output: str, duration: float, fps: float, gender: str | None,
                   kinect_path: str | None, camera: str, noise_seed: int | None) -> None:
    """Generate a procedural walker (BVH) and, with --kinect, what a Kinect v2 would have recorded of it."""
    from .formats.kinect import write_capture
    from .noise import kinect_capture
    from .walker import generate_walker

    motion = generate_walker(seed, duration_s=duration, fps=fps, gender=gender)
    save_bvh(motion, output)
    params = motion.meta["walker"]
    click.echo(f"{output}: walker seed {seed} ({params['gender']}, {params['height_m']:.2f} m, "
               f"{params['speed_m_s']:.2f} m/s, cycle {2 / params['cadence_steps_s']:.3f} s), "
               f"{motion.n_frames} frames at {fps:g} Hz")
    if kinect_path:
        capture = kinect_capture(motion, seed=seed if noise_seed is None else noise_seed,
                                 camera=None if camera == "none" else camera)
        write_capture(capture, kinect_path)
        click.echo(f"{kinect_path}: Kinect v2 capture ({camera} camera), {capture.n_frames} frames at "
                   f"{capture.fps:g} Hz, {_untracked_share(capture):.1%} joint samples not tracked")


def _untracked_share(motion: Motion) -> float:
    return float((motion.tracking == 0).mean()) if motion.tracking is not None else 0.0


commands: list[click.Command] = [motion_group]
