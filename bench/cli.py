"""Start-up cost of the ``gaitweb`` command (run: .venv/bin/python bench/cli.py [--repeats N]).

Each command runs as a fresh process N times; the median wall and CPU seconds are printed beside the
baseline of ``python -c pass`` (the interpreter's own start-up) in the same run, with the ratio and the
figure the command must stay under (1 s on a 2-core machine); ``import numpy`` is the floor of any command
that reads a motion. A loaded machine slows every row alike: compare CPU seconds there.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 1.0


def timed(argv: list[str], repeats: int) -> tuple[float, float]:
    """Median wall seconds and median CPU seconds (user + system of the child) of ``argv``."""
    walls, cpus = [], []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True, cwd=ROOT)
        walls.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return statistics.median(walls), statistics.median(cpus)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    gaitweb = [sys.executable, "-c", "from study.cli import main; main()"]
    with tempfile.TemporaryDirectory() as tmp:
        walk = Path(tmp) / "walk.bvh"
        subprocess.run([*gaitweb, "motion", "walker", "--seed", "3", "--duration", "6", "-o", str(walk)],
                       check=True, capture_output=True, cwd=ROOT)
        rows = [("python -c pass (baseline)", [sys.executable, "-c", "pass"]),
                ("python -c 'import numpy' (floor)", [sys.executable, "-c", "import numpy"]),
                ("gaitweb --help", [*gaitweb, "--help"]),
                ("gaitweb motion info walk.bvh", [*gaitweb, "motion", "info", str(walk)]),
                ("gaitweb study --help", [*gaitweb, "study", "--help"])]
        base_wall = None
        print(f"load average {os.getloadavg()[0]:.1f}; median of {args.repeats} runs")
        print(f"{'command':34} {'wall s':>7} {'cpu s':>7} {'x baseline':>10}  goal")
        for name, argv in rows:
            wall, cpu = timed(argv, args.repeats)
            base_wall = base_wall or wall
            goal = "" if base_wall == wall else ("ok" if wall <= GOAL_S else f"over {GOAL_S:.0f} s")
            print(f"{name:34} {wall:7.3f} {cpu:7.3f} {wall / base_wall:10.1f}  {goal}")


if __name__ == "__main__":
    main()
