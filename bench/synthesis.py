"""Synthesis latency, both methods: query file read → BVH written, for databases of 25 … 10,000 generated walkers.

    .venv/bin/python bench/synthesis.py [--sizes 25 250 2500 10000] [--repeats 5] [--queries 5] [--cache /tmp/gaitweb-bench]

The databases hold generated walkers (``motion.walker``; the first ``--distinct``, 1,000 by default) and,
beyond that, random blends of three of them (as a crowd would make), cut and cached once in the database's
packed format under ``--cache`` (built on the first run, reused afterwards; not part of the latency). The
latency depends on the number of gaits and on the similar set, not on how the gaits were made. The queries are Kinect-v2-like CSV exports of ``--queries`` walkers that are in no
database (``motion.noise``; walker seeds 987,654 onwards), taken in turn, each ``--repeats`` times: one query
alone is not the typical case (of the first ten, only the first needs the planting's second contact height,
which doubles that stage). The pair classifier is the analysis wing's MLP fitted on 200 walkers with perceptual
proxy labels. Figures: median wall and CPU time of ``synthesize`` over ``--repeats`` runs for the paper's
method (the in-process baseline) and the gaitweb method (weight fit and cycle edit), stages, against the
paper's 3–15 s and the goals (≤ 50 ms at 25 gaits, ≤ 1 s at 10,000; judged on CPU time, which a busy
shared machine inflates far less than wall time), with the median CPU ms of every stage (the report's
``cpu_timings_s``) and the load average. The first gaitweb call on a database computes its fit tables (not
part of the latency, like the database's cache; shown as "first CPU ms"). Baselines in the same process: the
blend done with scipy's ``Rotation.mean`` per joint and phase sample in a Python loop, and the classifier
called once per database gait instead of once for all.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from analysis.descriptor import SimpleCycle, describe  # noqa: E402
from motion.noise import kinect_capture, write_kinect_csv  # noqa: E402
from motion.walker import generate_walker  # noqa: E402
from synthesis.blend import blend_arrays  # noqa: E402
from synthesis.cycle import PhaseCycle  # noqa: E402
from synthesis.database import Entry, GaitDatabase, make_entry, reference_skeleton  # noqa: E402
from synthesis.evaluate import train_pair_model, walker_walks  # noqa: E402
from synthesis.pipeline import read_query, select, synthesize  # noqa: E402

PAPER_S = (3.0, 15.0)
GOALS_S = {25: 0.05, 10000: 1.0}
QUERY_SEED = 987_654


def blended_entry(entries: list[Entry], rng: np.random.Generator, reference) -> Entry:
    """A crowd member: a random blend of three generated walkers, described like any database walk."""
    picks = np.sort(rng.choice(len(entries), 3, replace=False))
    weights = rng.dirichlet(np.ones(3))
    rot, root, duration = blend_arrays(np.stack([entries[i].rotations for i in picks]),
                                       np.stack([entries[i].root for i in picks]),
                                       np.array([entries[i].duration_s for i in picks]), weights)
    cycle = PhaseCycle(reference, rot, root * reference.leg_length(), duration).closed()
    motion = cycle.to_motion(2, 60.0)
    per_cycle = cycle.frames_per_cycle(60.0)
    x = describe(motion, cycles=[SimpleCycle("left", 0, per_cycle), SimpleCycle("left", per_cycle, 2 * per_cycle)])
    return Entry(x, cycle.rotations.astype(np.float32), (cycle.root / reference.leg_length()).astype(np.float32),
                 duration, 2, x)


def build_databases(sizes: list[int], cache: Path, distinct: int) -> dict[int, GaitDatabase]:
    """Packed databases of N gaits: the first ``distinct`` are generated walkers (seeds 0, 1, …), the rest
    random blends of three of them; built once (each size saved as soon as it is reached) and reused."""
    databases, missing = {}, []
    for n in sizes:
        try:
            databases[n] = GaitDatabase.load_packed(cache / f"gaits-{n}-of-{distinct}")
        except Exception:
            missing.append(n)
    if not missing:
        return databases
    reference = reference_skeleton()
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    entries, info = [], []
    while len(entries) < max(missing):
        k = len(entries)
        if k < distinct:
            entries.append(make_entry(generate_walker(k, duration_s=3.5), reference))
            info.append({"id": f"walker{k:05d}", "source": f"walker(seed={k})", "n_cycles": entries[-1].n_cycles})
        else:
            entries.append(blended_entry(entries[:distinct], rng, reference))
            info.append({"id": f"blend{k:05d}", "source": "blend of 3 walkers", "n_cycles": 2})
        if len(entries) in missing:
            folder = cache / f"gaits-{len(entries)}-of-{distinct}"
            GaitDatabase.from_entries(entries, list(info), reference).write_packed(folder)
            databases[len(entries)] = GaitDatabase.load_packed(folder)
            print(f"  database of {len(entries)} gaits built and cached ({time.perf_counter() - start:.0f} s)",
                  flush=True)
    print(f"database build: {len(entries)} gaits in {time.perf_counter() - start:.0f} s (not part of the latency)")
    return databases


def timed(fn, repeats: int) -> tuple[float, float, list]:
    """Median wall-clock and median CPU seconds of ``fn`` over ``repeats`` runs, and its results. On a
    shared machine the CPU time is the better estimate of the latency on an idle one."""
    wall, cpu, results = [], [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        results.append(fn())
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu), results


def naive_blend(rotations: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Baseline: scipy's weighted Rotation.mean per phase sample and joint."""
    _, S, J, _ = rotations.shape
    out = np.empty((S, J, 4))
    for s in range(S):
        for j in range(J):
            out[s, j] = Rotation.from_quat(rotations[:, s, j]).mean(weights=weights).as_quat()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[25, 250, 2500, 10000])
    parser.add_argument("--repeats", type=int, default=5, help="runs of each query")
    parser.add_argument("--queries", type=int, default=5, help="different query walkers, taken in turn")
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "gaitweb-bench")
    parser.add_argument("--distinct", type=int, default=1000,
                        help="generated walkers; larger databases are filled with blends of three of them "
                             "(generating is ~0.2 s per walker, so all 10,000 distinct takes over half an hour)")
    args = parser.parse_args()

    databases = build_databases(sorted(args.sizes), args.cache, args.distinct)
    walks, distance_fn = walker_walks(200, seed=42)
    train = GaitDatabase.from_motions([m for _, m in walks], ids=[s for s, _ in walks])
    model = train_pair_model(train.descriptors, distance_fn(train), train.ids)
    work = Path(tempfile.mkdtemp(prefix="gaitweb-bench-"))
    queries = [work / f"query_kinect_{k}.csv" for k in range(args.queries)]
    for k, path in enumerate(queries):
        write_kinect_csv(kinect_capture(generate_walker(QUERY_SEED + k, duration_s=6.0), seed=1), path)
    query = queries[0]
    out = work / "out.bvh"

    print(f"\nqueries: {len(queries)} Kinect-v2-like exports (6 s each), each run {args.repeats} times, taken in turn; "
          "output: 4 cycles BVH at 60 Hz")
    load = os.getloadavg()[0]
    print(f"load average {load:.1f} on {os.cpu_count()} CPUs (wall times inflate on a busy machine; CPU ms does not)")
    print(f"{'gaits':>7} {'method':>8}{'wall ms':>9}{'CPU ms':>8}{'similar':>9}{'blended':>9}{'first CPU ms':>14}"
          f"   stages, median CPU ms   vs paper 3 s   goal (CPU)   CPU vs paper method")
    for n in sorted(databases):
        database = databases[n]
        baseline = None
        for method in ("paper", "gaitweb"):
            order = itertools.cycle(queries)

            def run(db=database, m=method, order=order):
                return synthesize(next(order), db, model, method=m, output=out, quality=False)

            _, first, _ = timed(run, 1)  # warm-up (imports, caches, the gaitweb method's fit tables)
            seconds, cpu, reports = timed(run, args.repeats * len(queries))
            report = reports[-1][1]
            baseline = baseline or cpu
            stages = " ".join(f"{k}={1000 * statistics.median(r[1]['cpu_timings_s'][k] for r in reports):.1f}"
                              for k in report["cpu_timings_s"] if k != "total")
            goal = GOALS_S.get(n)
            verdict = "" if goal is None else ("met" if cpu <= goal else "MISSED") + f" (≤ {1000 * goal:.0f} ms)"
            print(f"{n:>7} {method:>8}{1000 * seconds:>9.1f}{1000 * cpu:>8.1f}{report['database']['similar']:>9}"
                  f"{len(report['blend']):>9}{1000 * first:>14.0f}   {stages}   "
                  f"{PAPER_S[0] / seconds:>5.0f}–{PAPER_S[1] / seconds:.0f}× faster   {verdict}   {cpu / baseline:.2f}×",
                  flush=True)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")

    print("\nbaselines (same process):")
    database = databases[min(databases, key=lambda k: abs(k - 250))]
    q = read_query(query)
    chosen = select(q, database, model)
    rows = np.sort(chosen.indices)
    rot, w = np.asarray(database.rotations[rows], dtype=np.float64), chosen.weights[np.argsort(chosen.indices)]
    ours, _, _ = timed(lambda: blend_arrays(rot, database.roots[rows], database.durations[rows], w), args.repeats)
    naive, _, _ = timed(lambda: naive_blend(rot, w), max(1, args.repeats // 2))
    print(f"  blend of {len(rows)} cycles: vectorized {1000 * ours:.2f} ms, Rotation.mean loop {1000 * naive:.1f} ms "
          f"({naive / ours:.0f}× slower)")
    vec, _, _ = timed(lambda: model.predict_similar(q.descriptor, database.descriptors), args.repeats)
    loop, _, _ = timed(lambda: [model.predict_similar(q.descriptor, x[None]) for x in database.descriptors], 1)
    print(f"  classify against {len(database)} gaits: one call {1000 * vec:.2f} ms, one call per gait "
          f"{1000 * loop:.0f} ms ({loop / vec:.0f}× slower)")


if __name__ == "__main__":
    main()
