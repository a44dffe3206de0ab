"""Paired synthesis latency of two source trees at 25 gaits, for a machine whose speed drifts within minutes.

    .venv/bin/python bench/synthesis_ab.py BASELINE_TREE [CANDIDATE_TREE] [--rounds 40] [--batch 3] [--queries 1]

e.g. a baseline checked out with ``git worktree add --detach /tmp/base <commit>``; the candidate defaults to
this checkout. One long-lived worker process per tree imports that tree, builds the bench's proxy-label
MLP and ``--queries`` 6 s Kinect-v2-like queries (as ``bench/synthesis.py``'s), opens the 25-gait bench database from
``--cache`` (``bench/synthesis.py`` builds it) and synthesizes once per method to warm up. Then, for
``--rounds`` rounds, each worker in turn runs ``--batch`` syntheses of each query by each method (the paper's and the
gaitweb one; BVH written, no quality figures). Printed: per tree and method the median, quartiles and
minimum CPU ms over all runs, and the median of the per-round ratios candidate / baseline, which cancels
the machine's drift (the two batches of a round run seconds apart).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

METHODS = ("gaitweb", "paper")


def worker(tree: Path, database: Path, n_queries: int) -> None:
    """Serve lines ``<method> <n>`` on stdin: run ``synthesize`` n times on each query, print the CPU ms of
    each run."""
    sys.path.insert(0, str(tree))
    from motion.noise import kinect_capture, write_kinect_csv
    from motion.walker import generate_walker
    from synthesis.database import GaitDatabase
    from synthesis.evaluate import train_pair_model, walker_walks
    from synthesis.pipeline import synthesize

    db = GaitDatabase.load_packed(database)
    walks, distance_fn = walker_walks(200, seed=42)
    train = GaitDatabase.from_motions([m for _, m in walks], ids=[s for s, _ in walks])
    model = train_pair_model(train.descriptors, distance_fn(train), train.ids)
    work = Path(tempfile.mkdtemp(prefix="gaitweb-ab-"))
    queries, out = [work / f"query_kinect_{k}.csv" for k in range(n_queries)], work / "out.bvh"
    for k, query in enumerate(queries):
        write_kinect_csv(kinect_capture(generate_walker(987_654 + k, duration_s=6.0), seed=1), query)
    for method in METHODS:
        synthesize(queries[0], db, model, method=method, output=out, quality=False)
    print("ready", flush=True)
    for line in sys.stdin:
        method, n = line.split()
        cpu = []
        for query in queries * int(n):
            start = time.process_time()
            synthesize(query, db, model, method=method, output=out, quality=False)
            cpu.append(1000 * (time.process_time() - start))
        print(" ".join(f"{c:.3f}" for c in cpu), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", type=Path)
    parser.add_argument("candidate", type=Path, nargs="?", default=Path(__file__).resolve().parents[1])
    parser.add_argument("--rounds", type=int, default=40)
    parser.add_argument("--batch", type=int, default=3, help="runs of each query per round")
    parser.add_argument("--queries", type=int, default=1,
                        help="query walkers (as bench/synthesis.py's), each run --batch times per round")
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "gaitweb-bench")
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    database = args.cache / "gaits-25-of-200"
    if args.worker:
        worker(args.worker, database, args.queries)
        return
    if not database.is_dir():
        sys.exit(f"{database}: no bench database; run bench/synthesis.py --sizes 25 --distinct 200 first")
    trees = [args.baseline.resolve(), args.candidate.resolve()]
    workers = [subprocess.Popen([sys.executable, __file__, str(trees[0]), "--cache", str(args.cache), "--queries",
                                 str(args.queries), "--worker", str(tree)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
               for tree in trees]
    for w in workers:
        if w.stdout.readline().strip() != "ready":
            sys.exit("a worker failed to start")
    runs = {(k, m): [] for k in range(2) for m in METHODS}
    ratios = {m: [] for m in METHODS}
    for _ in range(args.rounds):
        for method in METHODS:
            medians = []
            for k, w in enumerate(workers):
                w.stdin.write(f"{method} {args.batch}\n")
                w.stdin.flush()
                batch = [float(x) for x in w.stdout.readline().split()]
                runs[(k, method)] += batch
                medians.append(statistics.median(batch))
            ratios[method].append(medians[1] / medians[0])
    for w in workers:
        w.stdin.close()
        w.wait()
    print(f"25 gaits, {args.rounds} rounds × {args.batch} runs × {args.queries} queries, CPU ms; baseline {trees[0]}, candidate {trees[1]}")
    for (k, method), values in runs.items():
        q1, _, q3 = statistics.quantiles(values, n=4)
        print(f"  {('baseline', 'candidate')[k]:9s} {method:8s} median {statistics.median(values):6.1f}  "
              f"quartiles {q1:6.1f}–{q3:6.1f}  min {min(values):6.1f}")
    for method, values in ratios.items():
        q1, _, q3 = statistics.quantiles(values, n=4)
        print(f"  {method:8s} candidate / baseline, paired per round: {statistics.median(values):.2f} "
              f"(quartiles {q1:.2f}–{q3:.2f})")


if __name__ == "__main__":
    main()
