"""Can a walk's timing measure a person's size? (run: .venv/bin/python bench/height_rulers.py)

A video fixes everything up to one scale, except time: with gravity, a cadence is a length (a pendulum of
period T is g T² / 4π² long). Two rulers a monocular capture could use without being told the height, each
from what a video does measure (the stride relative to the leg, λ = S / L, which needs no scale, and the
cycle duration T):

- dynamic similarity (Alexander): people walk alike at equal Froude number, so the dimensionless cadence
  f·√(L/g) is a function of λ; fitted as a line in logs, then L = g (f̂ / f)²;
- stride from cadence: a population relation of stride (metres) to cadence, fitted as a line in logs; the
  leg is then the predicted stride over λ.

Evaluated on real people's walks in metric data (../shared/data: CMU motion capture S02–S16, UCalgary
Kinect v2 normal walks, Andersson Kinect v1), leave-one-person-out (scikit-learn's LeaveOneGroupOut),
against the baseline of a constant leg length (the population's, as a pose model's prior would give).
Leg length = hip→knee + knee→ankle, median over frames; T and S: medians over the walk's clean cycles.
"""

from __future__ import annotations

import re
import sys
import warnings
from pathlib import Path

import numpy as np
from sklearn.dummy import DummyRegressor
from sklearn.linear_model import LinearRegression
from sklearn.model_selection import LeaveOneGroupOut, cross_val_predict

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from motion.cycles import find_cycles  # noqa: E402
from motion.errors import GaitwebError  # noqa: E402
from motion.io import load  # noqa: E402
from motion.kinematics import stride_lengths  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
GRAVITY = 9.81
SOURCES = {  # glob → (data set, pattern on the path whose group names the person in it)
    "mocap/cmu_mb_bvh_01-09/*.bvh": ("cmu", r"/0*(\d+)_\d+\.bvh$"),
    "mocap/cmu_bvh_misc/*.bvh": ("cmu", r"_0*(\d+)_\d+\w*\.bvh$|/0*(\d+)_\d+\.bvh$"),
    "kinect/ucalgary_btlabs/sub*/Run*/*_N.csv": ("ucalgary", r"/sub(\d+)/"),
    "kinect/andersson_kinectgait/Person*/*.txt": ("andersson", r"Person0*(\d+)"),
}
DUPLICATES = {"kinect/ucalgary_btlabs/sub4"}  # sub4 is sub10 (SOURCES.md)


def measure(path: Path) -> tuple[float, float, float] | None:
    """(leg length m, median cycle duration s, median stride m) of one walk, None without clean cycles."""
    motion = load(path)
    positions, index = motion.world_positions(), motion.skeleton.canonical
    legs = [np.linalg.norm(positions[:, index[f"{s}_hip"]] - positions[:, index[f"{s}_knee"]], axis=1)
            + np.linalg.norm(positions[:, index[f"{s}_knee"]] - positions[:, index[f"{s}_ankle"]], axis=1)
            for s in ("left", "right")]
    durations, strides = [], []
    for foot in ("left", "right"):
        try:
            cycles = find_cycles(motion, foot=foot).cycles
        except GaitwebError:
            continue
        durations += [c.duration_s for c in cycles]
        strides += list(stride_lengths(motion, cycles))
    if not durations:
        return None
    return float(np.nanmedian(np.concatenate(legs))), float(np.median(durations)), float(np.median(strides))


def walks() -> tuple[np.ndarray, np.ndarray]:
    """(walks, 3) leg, cycle duration, stride and the person of each walk."""
    rows, people = [], []
    for pattern, (dataset, person) in SOURCES.items():
        for path in sorted(DATA.glob(pattern)):
            if any(d in str(path) for d in DUPLICATES):
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                measured = measure(path)
            if measured is not None:
                rows.append(measured)
                found = re.search(person, str(path))
                people.append(f"{dataset}:{next(g for g in found.groups() if g)}")
    return np.array(rows), np.array(people)


def main() -> None:
    if not DATA.is_dir():
        sys.exit(f"shared data not found at {DATA}")
    values, people = walks()
    leg, duration, stride = values.T
    relative, cadence = np.log(stride / leg), np.log(1 / duration)   # what a video measures without a scale
    folds = LeaveOneGroupOut()

    def predicted(model, features: np.ndarray, target: np.ndarray) -> np.ndarray:
        return np.exp(cross_val_predict(model, features, target, groups=people, cv=folds))

    rulers = {
        "constant leg length (baseline)": predicted(DummyRegressor(), relative[:, None], np.log(leg)),
        "dynamic similarity": GRAVITY * (predicted(LinearRegression(), relative[:, None],
                                                   cadence + 0.5 * np.log(leg / GRAVITY)) / np.exp(cadence)) ** 2,
        "stride from cadence": predicted(LinearRegression(), cadence[:, None], np.log(stride)) / np.exp(relative),
    }
    print(f"{len(leg)} walks of {len(set(people))} people; leg length {leg.min():.2f}–{leg.max():.2f} m")
    print("| ruler | median leg-length error | walks within 5 % |")
    print("|---|---|---|")
    for name, estimate in rulers.items():
        error = np.abs(estimate / leg - 1)
        print(f"| {name} | {100 * np.median(error):.1f} % | {int((error <= 0.05).sum())}/{len(error)} |")
    dimensionless = cadence + 0.5 * np.log(leg / GRAVITY)
    print(f"correlation of the dimensionless cadence with the relative stride: "
          f"{np.corrcoef(dimensionless, relative)[0, 1]:.2f}")


if __name__ == "__main__":
    main()
