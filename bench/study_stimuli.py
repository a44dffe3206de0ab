"""Benchmark of a study's stimuli job (run: .venv/bin/python bench/study_stimuli.py [--participants N] [--workers W]).

The demo's study (procedural walkers, half per gender, 2 forced-choice pairs, 2 cycles per clip) is rendered
by ``study.jobs.run`` from an empty instance twice in this process: the baseline with ``RENDER_WORKERS=1``
(every clip in turn in the job's own process, as the one-thread job did), then with W worker processes;
then a rerun that finds every video. Prints wall and CPU-seconds (this process and its children: pool
workers and ffmpeg count once they exit), the ratio, and the load average (other jobs on a shared machine
slow every figure).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from study import create_app, db, demo, jobs  # noqa: E402
from study.models import Job, Study  # noqa: E402


def cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run_job(app, study_id: int) -> tuple[float, float, int]:
    """(wall s, CPU s, videos counted by the job row) of one stimuli job."""
    with app.app_context():
        s = db.session()
        job_id = jobs.create_stimuli_job(s, s.get(Study, study_id)).id
    wall, cpu = time.perf_counter(), cpu_seconds()
    jobs.run(app, job_id)
    wall, cpu = time.perf_counter() - wall, cpu_seconds() - cpu
    with app.app_context():
        job = db.session().get(Job, job_id)
        if job.status != "done":
            raise SystemExit(f"stimuli job failed: {job.message}")
        return wall, cpu, job.total


def study_in(folder: Path, participants: int, workers: int) -> tuple[object, int]:
    """A fresh instance holding the demo's planned study, rendering with ``workers`` processes."""
    gaits = demo._demo_gaits(participants, seed=0)
    walks = demo.write_walks(gaits, folder / "walks")
    genders = dict(zip(gaits.ids, map(str, gaits.genders), strict=True))
    heights = {c: p.height_m for c, p in zip(gaits.ids, gaits.params, strict=True)}
    app = create_app({"INSTANCE_PATH": str(folder / "instance"), "RESUME_JOBS": False, "RENDER_WORKERS": workers})
    return app, demo.prepare_study(app, walks, genders, heights)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=10)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {args.participants} participants")
    with tempfile.TemporaryDirectory(prefix="gaitweb-bench-study-") as scratch:
        figures = {}
        for label, workers in (("baseline: 1 process", 1), (f"{args.workers} worker processes", args.workers)):
            app, study_id = study_in(Path(scratch) / f"w{workers}", args.participants, workers)
            wall, cpu, videos = run_job(app, study_id)
            figures[workers] = wall
            ratio = f"  ×{figures[1] / wall:.2f} vs baseline" if workers != 1 else ""
            print(f"  {label:<22} {wall:7.1f} s wall {cpu:7.1f} CPU-s for {videos} videos (trials' + clips)"
                  f"{ratio}   load {os.getloadavg()[0]:.1f}")
        wall, _, videos = run_job(app, study_id)
        print(f"  rerun                  {wall:7.1f} s wall, job counted {videos} videos")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
