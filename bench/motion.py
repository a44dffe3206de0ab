"""Benchmark: parse + forward kinematics of a 5,000-frame, 31-joint BVH, ours against bvhio.

Generates a CMU-style 31-joint skeleton (the cgspeed MotionBuilder hierarchy) with smooth synthetic
joint angles, writes it to a temporary BVH, then times in this process:
  * ours:  ``read_bvh(path)`` + ``world_positions()`` (all joints, all frames)
  * bvhio: ``bvhio.readAsHierarchy(path)`` + ``loadPose(frame)`` and ``PositionWorld`` for every joint
and prints seconds and the ratio. Goal: ours at least 10× faster.

Run: ``.venv/bin/python bench/motion.py [--frames 5000] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

# Run as ``python bench/motion.py``, this file's folder comes first on sys.path and its name would shadow
# the ``motion`` package: put the repository root there instead.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [str(_HERE.parent)] + [p for p in sys.path if Path(p or ".").resolve() != _HERE]

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from motion import Motion, Skeleton  # noqa: E402
from motion.formats.bvh import format_bvh, read_bvh  # noqa: E402

CMU_JOINTS = [
    ("Hips", -1), ("LHipJoint", 0), ("LeftUpLeg", 1), ("LeftLeg", 2), ("LeftFoot", 3), ("LeftToeBase", 4),
    ("RHipJoint", 0), ("RightUpLeg", 6), ("RightLeg", 7), ("RightFoot", 8), ("RightToeBase", 9),
    ("LowerBack", 0), ("Spine", 11), ("Spine1", 12), ("Neck", 13), ("Neck1", 14), ("Head", 15),
    ("LeftShoulder", 13), ("LeftArm", 17), ("LeftForeArm", 18), ("LeftHand", 19), ("LeftFingerBase", 20),
    ("LeftHandIndex1", 21), ("LThumb", 20), ("RightShoulder", 13), ("RightArm", 24), ("RightForeArm", 25),
    ("RightHand", 26), ("RightFingerBase", 27), ("RightHandIndex1", 28), ("RThumb", 27),
]


def synthetic_walk(n_frames: int, fps: float = 120.0, seed: int = 0) -> Motion:
    """A 31-joint motion with smooth sinusoidal joint angles and a forward root path, in centimetre-like
    proportions (the file is written in metres)."""
    rng = np.random.default_rng(seed)
    names = [n for n, _ in CMU_JOINTS]
    parents = np.array([p for _, p in CMU_JOINTS])
    offsets = rng.uniform(-0.15, 0.15, size=(len(names), 3))
    offsets[0] = 0.0
    t = np.arange(n_frames) / fps
    freq = rng.uniform(0.5, 2.0, size=(len(names), 3))
    phase = rng.uniform(0, 2 * np.pi, size=(len(names), 3))
    amplitude = rng.uniform(5, 40, size=(len(names), 3))
    angles = amplitude * np.sin(2 * np.pi * freq * t[:, None, None] + phase)  # (F, J, 3) degrees
    quats = Rotation.from_euler("ZYX", angles.reshape(-1, 3), degrees=True).as_quat().reshape(n_frames, -1, 4)
    root = np.stack([0.02 * np.sin(t), 0.95 + 0.02 * np.sin(4 * np.pi * t), 1.3 * t], axis=1)
    return Motion(Skeleton(names, parents, offsets), fps, rotations=quats, root_positions=root)


def time_ours(path: Path) -> tuple[float, float, np.ndarray]:
    """(parse seconds, FK seconds, world positions)."""
    start = time.perf_counter()
    motion = read_bvh(path, trim_glitches=False)
    parsed = time.perf_counter()
    positions = motion.world_positions()
    return parsed - start, time.perf_counter() - parsed, positions


def time_bvhio(path: Path) -> tuple[float, float, np.ndarray]:
    """(parse seconds, FK seconds, world positions in file units) with bvhio."""
    import bvhio

    start = time.perf_counter()
    root = bvhio.readAsHierarchy(str(path))
    parsed = time.perf_counter()
    joints = [j for j, _, _ in root.layout()]
    n_frames = root.getKeyframeRange()[1] + 1
    positions = np.empty((n_frames, len(joints), 3))
    for frame in range(n_frames):
        root.loadPose(frame)
        positions[frame] = [tuple(j.PositionWorld) for j in joints]
    return parsed - start, time.perf_counter() - parsed, positions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--repeat", type=int, default=5, help="runs of our reader (median reported)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bench.bvh"
        motion = synthetic_walk(args.frames)
        start = time.perf_counter()
        text = format_bvh(motion)
        write_s = time.perf_counter() - start
        path.write_text(text)
        size_mb = path.stat().st_size / 1e6
        print(f"BVH: {args.frames} frames, {motion.skeleton.n_joints} joints, "
              f"{sum(3 + 3 * (j == 0) for j in range(motion.skeleton.n_joints))} channels, {size_mb:.1f} MB "
              f"(format_bvh {write_s:.3f} s)")

        runs = [time_ours(path) for _ in range(args.repeat)]
        ours_parse = statistics.median(r[0] for r in runs)
        ours_fk = statistics.median(r[1] for r in runs)
        ours_total = statistics.median(r[0] + r[1] for r in runs)
        theirs_parse, theirs_fk, reference = time_bvhio(path)
        theirs_total = theirs_parse + theirs_fk

    agreement = np.abs(reference - runs[0][2]).max()
    print(f"ours  : parse {ours_parse:.3f} s + FK {ours_fk:.3f} s = {ours_total:.3f} s (median of {args.repeat})")
    print(f"bvhio : parse {theirs_parse:.3f} s + FK {theirs_fk:.3f} s = {theirs_total:.3f} s")
    print(f"ratio : {theirs_total / ours_total:.1f}x faster (parse {theirs_parse / ours_parse:.1f}x, "
          f"FK {theirs_fk / ours_fk:.1f}x); goal >= 10x")
    extent = np.abs(reference).max()
    print(f"max |ours - bvhio| world position: {agreement:.2e} m over a {extent:.0f} m walk "
          f"({agreement / extent:.1e} relative; bvhio computes in float32)")


if __name__ == "__main__":
    main()
