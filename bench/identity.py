"""Cost of the descriptor kinds on the real Kinect walks: milliseconds per walk for ``describe`` (every
segment's cycles found once, beforehand), each kind against the ``robust`` baseline timed in the same run.

Rank-1 identification of the kinds is measured by ``tests/test_real_identity.py -s`` (docs/identity.md).

Run: ``.venv/bin/python bench/identity.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

_HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE.parent))

from analysis.descriptor import DescriptorError  # noqa: E402
from analysis.descriptors import DESCRIPTOR_KINDS, describe  # noqa: E402
from motion.cycles import recording_cycles  # noqa: E402
from motion.io import load_segments  # noqa: E402

DATA = _HERE.parent.parent / "shared" / "data" / "kinect"
WALKS = ("andersson_kinectgait/Person*/[12].txt", "ucalgary_btlabs/sub*/Run*/*_N.csv")
BASELINE = "robust"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timing repeats; the fastest counts")
    args = parser.parse_args()
    paths = [p for pattern in WALKS for p in sorted(DATA.glob(pattern))]
    started = time.perf_counter()
    recordings = [recording_cycles(load_segments(p), source=p.name) for p in paths]
    usable = []
    for recording in recordings:
        try:
            describe(recording, BASELINE)
            usable.append(recording)
        except DescriptorError:
            pass
    print(f"{len(usable)} of {len(paths)} Kinect walks with a cycle (read and searched in "
          f"{time.perf_counter() - started:.1f} s)")
    cost = {}
    for kind in DESCRIPTOR_KINDS:
        best = float("inf")
        for _ in range(args.repeats):
            t = time.perf_counter()
            for recording in usable:
                describe(recording, kind)
            best = min(best, time.perf_counter() - t)
        cost[kind] = 1000 * best / len(usable)
    for kind, ms in cost.items():
        print(f"  {kind:16} {ms:7.1f} ms/walk   ×{ms / cost[BASELINE]:.2f} of {BASELINE}")


if __name__ == "__main__":
    main()
