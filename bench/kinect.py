"""Benchmark: reading Kinect recordings, ours against pandas in the same process.

Times, over a long synthetic Kinect v2 capture (25 joints with tracking states, default 9,000 frames =
5 minutes at 30 Hz, written to a temporary TSV in the GaitKinect layout) and over every real file in
../shared/data/kinect when present:
  * pandas:  ``pd.read_csv`` of the table (parsing only: no name mapping, no checks) — the baseline
  * parse:   ``read_kinect(path, clean=False, walker_frame=False)`` (parse, map by name, segments)
  * full:    ``read_kinect(path)`` (also pathology detection, gap filling and the walker frame)
and prints seconds (best of ``--repeat``) and each ratio to the pandas baseline.

Run: ``.venv/bin/python bench/kinect.py [--frames 9000] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

_HERE = Path(__file__).resolve().parent
sys.path[:] = [str(_HERE.parent)] + [p for p in sys.path if Path(p or ".").resolve() != _HERE]

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from motion.formats.kinect import read_kinect  # noqa: E402
from motion.noise import KINECT_V2_JOINTS  # noqa: E402

V2 = [name for name, _ in KINECT_V2_JOINTS]


def synthetic_capture(path: Path, frames: int) -> Path:
    """A walker-like capture: a pelvis going back and forth across the view, limbs swinging, jitter."""
    rng = np.random.default_rng(0)
    t = np.arange(frames) / 30.0
    columns: dict[str, np.ndarray] = {"timestamp": (t * 1e7).astype(np.int64) + 1234567890}
    pelvis = np.stack([1.5 * np.sin(2 * np.pi * t / 8), 0.0 * t - 0.1, 3.0 + 0.0 * t], axis=1)
    base = rng.normal(0, 0.3, (len(V2), 3)) * [1, 2, 0.2]
    base[V2.index("FootLeft")] = base[V2.index("FootRight")] = [0, -0.85, 0]
    for j, name in enumerate(V2):
        swing = 0.1 * np.sin(2 * np.pi * t / 1.1 + j)[:, None] * [0, 0.2, 1]
        xyz = pelvis + base[j] + swing + rng.normal(0, 0.005, (frames, 3))
        for a, axis in enumerate("XYZ"):
            columns[f"{name}_{axis}"] = xyz[:, a]
        columns[f"{name}_tracked"] = rng.choice([1, 2], frames, p=[0.1, 0.9])
    pd.DataFrame(columns).to_csv(path, sep="\t", index=False)
    return path


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def row(label: str, files: list[Path], repeat: int) -> None:
    def baseline():
        for f in files:
            sep = "\t" if f.suffix == ".skl" else ";" if f.suffix == ".txt" else ","
            pd.read_csv(f, sep=sep, header=None if f.suffix == ".txt" else "infer")

    pandas = best(baseline, repeat)
    parse = best(lambda: [read_kinect(f, clean=False, walker_frame=False) for f in files], repeat)
    full = best(lambda: [read_kinect(f) for f in files], repeat)
    print(
        f"{label:38s} pandas {pandas:7.3f} s | parse {parse:7.3f} s ({parse / pandas:5.1f}x) | "
        f"full {full:7.3f} s ({full / pandas:5.1f}x)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=9000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = synthetic_capture(Path(tmp) / "capture.skl", args.frames)
        row(f"synthetic v2, {args.frames} frames x 25 joints", [path], args.repeat)
    real = _HERE.parent.parent / "shared" / "data" / "kinect"
    if real.is_dir():
        files = sorted(
            [
                *real.glob("andersson_kinectgait/Person*/*.txt"),
                *real.glob("ucalgary_btlabs/*/*/*.csv"),
                *real.glob("gaitkinect_ranbernstein/*/*.skl"),
            ]
        )
        row(f"{len(files)} real Kinect files", files, args.repeat)


if __name__ == "__main__":
    main()
