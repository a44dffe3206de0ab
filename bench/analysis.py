"""Benchmarks of the analysis wing (run: .venv/bin/python bench/analysis.py [--quick]).

1. Descriptor extraction per walk (ms) on real files, against a baseline in the same process that fits
   every cycle's sinusoids with ``scipy.optimize.curve_fit`` in a Python loop (what DESIGN.md warns of).
2. Training with cross-validation — both protocols, the MLP and the three baselines, 6 trials, then the
   final fit — for 114 pairs (the paper's size) and 10,000 pairs, against the same run with BLAS free to
   use every thread (scikit-learn's default behaviour) for the 114-pair case.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.optimize import curve_fit

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sklearn.pipeline import Pipeline  # noqa: E402
from sklearn.preprocessing import StandardScaler  # noqa: E402

from analysis.classifier import PairClassifier, PairEncoder, split_pairs, stack_pairs  # noqa: E402
from analysis.descriptor import ANGLES, describe, detect_cycles, sample_cycles  # noqa: E402
from analysis.evaluation import PairData, evaluate  # noqa: E402
from analysis.robust import robust_features  # noqa: E402
from motion.io import load  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
WALKS = ["mocap/cmu_mb_bvh_01-09/07_01.bvh", "mocap/cmu_asfamc/S16/16_15.amc",
         "kinect/andersson_kinectgait/Person003/1.txt",
         "kinect/ucalgary_btlabs/sub1/Run1/subject1_Seq_1_Gen_F_GeometricPositions_N.csv"]


def best_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * min(times)


def curve_fit_baseline(motion, cycles) -> np.ndarray:
    """The slow way: per cycle and angle, a nonlinear fit of the raw frames with curve_fit."""
    samples = sample_cycles(motion, cycles=cycles)
    out = []
    for angle in ANGLES:
        for series in samples.angles[angle]:
            def model(t, a, phi, c):
                return a * np.sin(2 * np.pi * t + phi) + c
            out.append(curve_fit(model, samples.phase, series, p0=(0.3, 0.0, float(series.mean())))[0])
    return np.array(out)


def bench_descriptor(repeats: int) -> None:
    print(f"descriptor extraction per walk (best of {repeats}; file reading not included). 'fit' is everything "
          "after cycle detection (motion.cycles); the baseline fits each cycle with curve_fit in a loop")
    print(f"{'walk':44}{'frames':>7}{'cycles':>7}{'detect ms':>10}{'fit ms':>8}{'curve_fit ms':>13}{'ratio':>7}"
          f"{'paper ms':>10}{'robust ms':>10}")
    for rel in WALKS:
        path = DATA / rel
        if not path.is_file():
            print(f"{rel:44} (missing)")
            continue
        motion = load(path)
        cycles = detect_cycles(motion, "left")
        detect_ms = best_ms(lambda m=motion: detect_cycles(m, "left"), repeats)
        fit_ms = best_ms(lambda m=motion, c=cycles: describe(m, cycles=c), repeats)
        slow_ms = best_ms(lambda m=motion, c=cycles: curve_fit_baseline(m, c), repeats)
        paper_ms = best_ms(lambda m=motion: describe(m), repeats)
        robust_ms = best_ms(lambda m=motion: robust_features(m), repeats)
        print(f"{Path(rel).name[:43]:44}{motion.n_frames:>7}{len(cycles):>7}{detect_ms:>10.2f}{fit_ms:>8.2f}"
              f"{slow_ms:>13.2f}{slow_ms / fit_ms:>6.1f}×{paper_ms:>10.2f}{robust_ms:>10.2f}")


def pair_study(n_pairs: int, n_gaits: int, seed: int = 0) -> PairData:
    """Labelled pairs over random 24-number gaits; the label is a noisy threshold on a hidden distance."""
    rng = np.random.default_rng(seed)
    table = rng.normal(size=(n_gaits, 24))
    i = rng.integers(0, n_gaits, n_pairs)
    j = (i + rng.integers(1, n_gaits, n_pairs)) % n_gaits
    hidden = np.linalg.norm((table[i] - table[j])[:, :6], axis=1) + rng.normal(0, 0.5, n_pairs)
    labels = np.where(hidden > np.quantile(hidden, 0.35), 1, -1)
    return PairData(table, np.column_stack([i, j]), labels)


def train_with_cv(data: PairData) -> None:
    evaluate(data, PairClassifier(), n_repeats=6, n_boot=1000)
    PairClassifier().fit(stack_pairs(data.table, data.pairs), data.labels)


def bench_training(sizes: list[tuple[int, int]]) -> None:
    print("\ntraining with cross-validation: repeated 5-fold + grouped 4-fold, 6 trials each, MLP + 3 baselines, "
          "bootstrap intervals, final fit")
    for n_pairs, n_gaits in sizes:
        data = pair_study(n_pairs, n_gaits)
        start = time.perf_counter()
        train_with_cv(data)
        seconds = time.perf_counter() - start
        print(f"{n_pairs:>6} pairs over {n_gaits:>4} gaits: {seconds:8.2f} s")
    data = pair_study(114, 25)
    X, y = stack_pairs(data.table, data.pairs), data.labels
    single = best_ms(lambda: PairClassifier().fit(X, y), 3)
    threaded = best_ms(lambda: _fit_threaded(X, y), 3)
    print(f"one MLP fit on 114 pairs: {single:.1f} ms with single-threaded BLAS (ours) vs {threaded:.1f} ms with "
          f"BLAS threads (default) — {threaded / single:.1f}×")


def _fit_threaded(X: np.ndarray, y: np.ndarray) -> None:
    """The same fit as PairClassifier (swapped-pair augmentation, same pipeline) without its thread limit."""
    model = PairClassifier()
    a, b = split_pairs(X)
    pipeline = Pipeline([("pairs", PairEncoder()), ("scale", StandardScaler()), ("head", model._head())])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pipeline.fit(np.vstack([X, np.hstack([b, a])]), np.concatenate([y, y]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats, skip the 10,000-pair run")
    args = parser.parse_args()
    bench_descriptor(repeats=3 if args.quick else 10)
    bench_training([(114, 25)] if args.quick else [(114, 25), (10_000, 400)])


if __name__ == "__main__":
    main()
