"""Synthesis latency: query file read → BVH written, for databases of 25 … 10,000 generated walkers.

    .venv/bin/python bench/synthesis.py [--sizes 25 250 2500 10000] [--repeats 5] [--cache /tmp/gaitweb-bench]

The databases are generated walkers (``motion.walker``), cut and cached once in the database's packed
format under ``--cache`` (built on the first run, reused afterwards; build time is printed but is not part
of the latency). The query is a Kinect-v2-like CSV export of a walker that is in no database
(``motion.noise``). The pair classifier is the analysis wing's MLP fitted on 200 walkers with perceptual
proxy labels. Figures: median wall time of ``synthesize`` over ``--repeats`` runs, per stage, against the
paper's 3–15 s and the goals (≤ 50 ms at 25 gaits, ≤ 1 s at 10,000). Baselines in the same process: the
blend done with scipy's ``Rotation.mean`` per joint and phase sample in a Python loop, and the classifier
called once per database gait instead of once for all.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from motion.noise import kinect_capture, write_kinect_csv  # noqa: E402
from motion.walker import generate_walker  # noqa: E402
from synthesis.blend import blend_arrays  # noqa: E402
from synthesis.database import GaitDatabase, make_entry, reference_skeleton  # noqa: E402
from synthesis.evaluate import train_pair_model, walker_walks  # noqa: E402
from synthesis.pipeline import read_query, select, synthesize  # noqa: E402

PAPER_S = (3.0, 15.0)
GOALS_S = {25: 0.05, 10000: 1.0}
QUERY_SEED = 987_654


def build_databases(sizes: list[int], cache: Path) -> dict[int, GaitDatabase]:
    """Packed databases of the first N walkers (seeds 0 … N−1), built once and reused."""
    databases, missing = {}, []
    for n in sizes:
        folder = cache / f"walkers-{n}"
        try:
            databases[n] = GaitDatabase.load_packed(folder)
        except Exception:
            missing.append(n)
    if missing:
        reference = reference_skeleton()
        start = time.perf_counter()
        entries = []
        for seed in range(max(missing)):
            entries.append(make_entry(generate_walker(seed, duration_s=3.5), reference))
            if (seed + 1) % 500 == 0:
                print(f"  built {seed + 1} walkers ({time.perf_counter() - start:.0f} s)", flush=True)
        for n in missing:
            info = [{"id": f"walker{s:05d}", "source": f"walker(seed={s})", "n_cycles": e.n_cycles}
                    for s, e in enumerate(entries[:n])]
            database = GaitDatabase.from_entries(entries[:n], info, reference)
            database.write_packed(cache / f"walkers-{n}")
            databases[n] = GaitDatabase.load_packed(cache / f"walkers-{n}")
        print(f"database build: {len(entries)} walkers in {time.perf_counter() - start:.1f} s "
              f"({1000 * (time.perf_counter() - start) / len(entries):.1f} ms per walker, not part of the latency)")
    return databases


def timed(fn, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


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
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "gaitweb-bench")
    args = parser.parse_args()

    databases = build_databases(sorted(args.sizes), args.cache)
    walks, distance_fn = walker_walks(200, seed=42)
    train = GaitDatabase.from_motions([m for _, m in walks], ids=[s for s, _ in walks])
    model = train_pair_model(train.descriptors, distance_fn(train), train.ids)
    work = Path(tempfile.mkdtemp(prefix="gaitweb-bench-"))
    query = work / "query_kinect.csv"
    write_kinect_csv(kinect_capture(generate_walker(QUERY_SEED, duration_s=6.0), seed=1), query)
    out = work / "out.bvh"

    print(f"\nquery: {query.name} (Kinect-v2-like export, 6 s); output: 4 cycles BVH at 60 Hz")
    print(f"{'gaits':>7}{'median ms':>11}{'similar':>9}{'blended':>9}   stages (ms)   vs paper 3 s   goal")
    for n in sorted(databases):
        database = databases[n]
        synthesize(query, database, model, output=out, quality=False)  # warm-up (imports, caches)
        seconds, (_, report) = timed(lambda db=database: synthesize(query, db, model, output=out, quality=False),
                                     args.repeats)
        stages = " ".join(f"{k}={1000 * v:.1f}" for k, v in report["timings_s"].items() if k != "total")
        goal = GOALS_S.get(n)
        verdict = "" if goal is None else ("met" if seconds <= goal else "MISSED") + f" (≤ {1000 * goal:.0f} ms)"
        print(f"{n:>7}{1000 * seconds:>11.1f}{report['database']['similar']:>9}{len(report['blend']):>9}   {stages}"
              f"   {PAPER_S[0] / seconds:>6.0f}× faster   {verdict}")

    print("\nbaselines (same process):")
    database = databases[min(databases, key=lambda k: abs(k - 250))]
    q = read_query(query)
    chosen = select(q.descriptor, database, model)
    rows = np.sort(chosen.indices)
    rot, w = np.asarray(database.rotations[rows], dtype=np.float64), chosen.weights[np.argsort(chosen.indices)]
    ours, _ = timed(lambda: blend_arrays(rot, database.roots[rows], database.durations[rows], w), args.repeats)
    naive, _ = timed(lambda: naive_blend(rot, w), max(1, args.repeats // 2))
    print(f"  blend of {len(rows)} cycles: vectorized {1000 * ours:.2f} ms, Rotation.mean loop {1000 * naive:.1f} ms "
          f"({naive / ours:.0f}× slower)")
    vec, _ = timed(lambda: model.predict_similar(q.descriptor, database.descriptors), args.repeats)
    loop, _ = timed(lambda: [model.predict_similar(q.descriptor, x[None]) for x in database.descriptors], 1)
    print(f"  classify against {len(database)} gaits: one call {1000 * vec:.2f} ms, one call per gait "
          f"{1000 * loop:.0f} ms ({loop / vec:.0f}× slower)")


if __name__ == "__main__":
    main()
