"""The table of gait cycles found in every real walking recording of ../shared/data, with timings.

For each file: format, frames, frame rate, number of clean gait cycles (toe-off to toe-off, both feet),
their duration range, what was left out and the reader's sensor flags. Timing: reading the file
(``motion.io.load_segments``) is the baseline; event detection and cycle checks (``find_cycles``) are
reported against it, and as frames per second on a long generated walk.

Run: ``.venv/bin/python bench/cycles_table.py [--write docs/cycles-table.md]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

_HERE = Path(__file__).resolve().parent
sys.path[:] = [str(_HERE.parent)] + [p for p in sys.path if Path(p or ".").resolve() != _HERE]

from motion.cycles import find_cycles  # noqa: E402
from motion.errors import GaitwebError  # noqa: E402
from motion.io import load_segments  # noqa: E402
from motion.walker import generate_walker  # noqa: E402

DATA = _HERE.parent.parent / "shared" / "data"
WALKS = (
    ("CMU (MotionBuilder BVH)", "mocap/cmu_mb_bvh_01-09/*.bvh"),
    ("CMU (other BVH conversions)", "mocap/cmu_bvh_misc/*.bvh"),
    ("CMU (ASF/AMC)", "mocap/cmu_asfamc/*/*.amc"),
    ("Bandai-Namco stylised walks", "mocap/bandai_namco/*.bvh"),
    ("Xia style walks", "mocap/xia_style/*.bvh"),
    ("PyMO figure-8 walk", "mocap/pymo_emotional/*.bvh"),
    ("UCalgary Kinect v2 (front view)", "kinect/ucalgary_btlabs/*/*/*.csv"),
    ("Andersson Kinect v1 (turntable)", "kinect/andersson_kinectgait/*/*.txt"),
    ("GaitKinect (Kinect v1/v2)", "kinect/gaitkinect_ranbernstein/*/*.skl"),
)


def row(path: Path) -> tuple[dict, float, float]:
    """The table row of one file, with the seconds spent reading it and finding its cycles."""
    start = time.perf_counter()
    segments = load_segments(path)
    read_s = time.perf_counter() - start
    start = time.perf_counter()
    searches = [find_cycles(s) for s in segments]
    detect_s = time.perf_counter() - start
    durations = [c.duration_s for s in searches for c in s.cycles]
    left_out: dict[str, int] = {}
    for s in searches:
        for reason, n in s.rejection_counts().items():
            left_out[reason] = left_out.get(reason, 0) + n
    flags = sorted({f for s in segments for f in s.meta.get("flags", [])})
    return ({"file": str(path.relative_to(DATA)), "format": segments[0].format,
             "frames": sum(s.n_frames for s in segments), "fps": segments[0].fps, "segments": len(segments),
             "cycles": len(durations), "durations": (min(durations), max(durations)) if durations else None,
             "left_out": left_out, "flags": flags, "warnings": sum(len(s.warnings) for s in segments)},
            read_s, detect_s)


def markdown(groups: list[tuple[str, list[dict]]]) -> str:
    lines = ["# Gait cycles found per real recording", "",
             "Written by `bench/cycles_table.py` (cycles: toe-off to toe-off of one foot, both feet counted; "
             "'left out' names why candidate strides were rejected; flags are the reader's sensor warnings).", ""]
    for title, rows in groups:
        lines += [f"## {title}", "", "| file | format | frames | fps | cycles | durations (s) | left out | flags |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in rows:
            span = f"{r['durations'][0]:.2f}–{r['durations'][1]:.2f}" if r["durations"] else "—"
            left = ", ".join(f"{k} {v}" for k, v in sorted(r["left_out"].items())) or "—"
            seg = f" ({r['segments']} seg.)" if r["segments"] > 1 else ""
            lines.append(f"| `{r['file']}` | {r['format']} | {r['frames']}{seg} | {r['fps']:.4g} | {r['cycles']} | "
                         f"{span} | {left} | {', '.join(r['flags']) or '—'} |")
        lines.append("")
    rows = [r for _, group in groups for r in group]
    without = [r for r in rows if not r["durations"]]
    lines += [f"{len(rows) - len(without)} of {len(rows)} files have at least one clean cycle. Without one:", ""]
    for r in without:
        why = ", ".join(f"{k} {v}" for k, v in sorted(r["left_out"].items())) or "no full toe-off to toe-off stride"
        lines.append(f"- `{r['file']}` ({r['frames']} frames): {why}; flags: {', '.join(r['flags']) or 'none'}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", type=Path, help="also write the table as Markdown to this file")
    args = parser.parse_args()
    if not DATA.is_dir():
        sys.exit(f"no real recordings at {DATA}")
    groups, read_total, detect_total, frames_total = [], 0.0, 0.0, 0
    for title, pattern in WALKS:
        rows = []
        for path in sorted(DATA.glob(pattern)):
            try:
                r, read_s, detect_s = row(path)
            except GaitwebError as err:
                print(f"{path}: {err}")
                continue
            rows.append(r)
            read_total += read_s
            detect_total += detect_s
            frames_total += r["frames"]
        groups.append((title, rows))
    table = markdown(groups)
    print(table)
    n_files = sum(len(rows) for _, rows in groups)
    print(f"reading {n_files} files: {read_total:.2f} s; finding their cycles: {detect_total:.2f} s "
          f"({detect_total / read_total:.2f} × the reading time, {frames_total / detect_total:,.0f} frames/s)")
    long_walk = generate_walker(1, duration_s=300.0, fps=120.0)
    start = time.perf_counter()
    found = find_cycles(long_walk)
    elapsed = time.perf_counter() - start
    print(f"5-minute walker at 120 Hz ({long_walk.n_frames} frames): {len(found.cycles)} cycles in {elapsed:.3f} s "
          f"({long_walk.n_frames / elapsed:,.0f} frames/s)")
    if args.write:
        args.write.write_text(table + "\n")
        print(f"wrote {args.write}")


if __name__ == "__main__":
    main()
