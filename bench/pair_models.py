"""Grouped-CV macro F1 of every pair-model candidate on simulated studies, several studies per size (run:
.venv/bin/python bench/pair_models.py [--sizes 25 100] [--studies 5] [--repeats 3] [--scenarios ...]).

For each study size and scenario, ``--studies`` simulated studies (analysis/simulate.py, seeds ``seed``,
``seed + 1`` …) are cross-validated with folds over gaits (no gait of a test pair seen in training): every
candidate beside the majority class and the nested selection that ``gaitweb train`` runs by default, all on
the same folds; the threshold's cut, like every candidate's parameters, is fitted on the training folds
only. Printed per study: each row's macro F1 with its 95 % bootstrap interval over pairs and the seconds
taken; then per row the mean ± sd over the studies and in how many studies it beat the threshold.
Scenarios:

* ``default judges, style parameters``: the simulation's default judges (unequal perceptual weights,
  own-gait salience, individual criteria); the models see the walkers' style parameters (+ N(0, 0.3) noise);
* ``default judges, paper descriptor``: the same judges; the models see the paper's 24 numbers of each
  walker, as ``gaitweb train`` does by default;
* ``equal judges, style parameters``: the judges before issue 11 (`analysis.simulate.equal_perception`):
  their rule is an equal-weight distance on the style parameters, so the threshold is already optimal;
* ``selective judges, style parameters``: judges who perceive 7 of the 21 parameters
  (`analysis.simulate.selective_perception`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from analysis.classifier import PAPER_NAME, THRESHOLD_NAME, PairClassifier, baseline_models  # noqa: E402
from analysis.evaluation import SELECTED_NAME, PairData, evaluate  # noqa: E402
from analysis.simulate import (  # noqa: E402
    PERCEPTUAL_PARAMETERS,
    ParticipantModel,
    equal_perception,
    make_gaits,
    selective_perception,
    simulate_study,
    study_pairs,
)

JUDGES = {"default": ParticipantModel, "equal": equal_perception,
          "selective": lambda: selective_perception(PERCEPTUAL_PARAMETERS[:7])}
SCENARIOS = ("default judges, style parameters", "default judges, paper descriptor",
             "equal judges, style parameters", "selective judges, style parameters")


def scenario_data(name: str, n: int, seed: int) -> PairData:
    """The labelled pairs of one simulated study and the per-gait features the models see."""
    judges = JUDGES[name.split(" judges")[0]]()
    study = simulate_study(n, seed=seed, model=judges, gaits=make_gaits(n, seed, model=judges))
    pairs, labels = study_pairs(study)
    kind = "descriptor" if name.endswith("paper descriptor") else "params"
    return PairData(study.gaits.features(kind, seed=seed), pairs, labels, study.gaits.ids)


def print_study(n: int, scenario: str, seed: int, repeats: int, mlp: bool = True) -> dict[str, float]:
    """One simulated study's table (without the paper's MLP unless ``mlp``); returns each row's macro F1."""
    start = time.perf_counter()
    data = scenario_data(scenario, n, seed)
    features_s = time.perf_counter() - start
    start = time.perf_counter()
    models = baseline_models(PairClassifier())
    if not mlp:
        del models[PAPER_NAME]
    reports = evaluate(data, models, protocols=("grouped",), n_repeats=repeats, seed=seed, n_boot=1000,
                       nested=True)["grouped"]
    cv_s = time.perf_counter() - start
    similar = int((data.labels == -1).sum())
    print(f"\n{n} gaits, {scenario}, study seed {seed}: {len(data.labels)} labelled pairs ({similar} similar), grouped "
          f"4-fold over gaits x {repeats} trials; features {features_s:.1f} s, CV {cv_s:.1f} s", flush=True)
    threshold = reports[THRESHOLD_NAME].loc["macro avg", "f1"]
    for name, table in reports.items():
        row = table.loc["macro avg"]
        mark = "  <- beats the threshold" if name != THRESHOLD_NAME and row["f1"] > threshold else ""
        print(f"  {name:34} macro F1 {row['f1']:.3f} [{row['f1_lo']:.3f}, {row['f1_hi']:.3f}]{mark}", flush=True)
    return {name: float(table.loc["macro avg", "f1"]) for name, table in reports.items()}


def print_summary(n: int, scenario: str, runs: list[dict[str, float]]) -> None:
    """Mean ± sd over the studies per row, and how often each row beat the threshold of its own study."""
    print(f"\n== {n} gaits, {scenario}: over {len(runs)} studies, macro F1 mean ± sd (studies above the threshold)")
    for name in runs[0]:
        values = np.array([r[name] for r in runs])
        wins = sum(r[name] > r[THRESHOLD_NAME] for r in runs)
        spread = f" ± {values.std(ddof=1):.3f}" if len(values) > 1 else ""
        print(f"   {name:32} {values.mean():.3f}{spread}  ({wins}/{len(runs)})  "
              f"[{', '.join(f'{v:.2f}' for v in values)}]")
    gain = np.array([r[SELECTED_NAME] - r[THRESHOLD_NAME] for r in runs])
    verdict = "beats" if gain.mean() > 0 else "does NOT beat"
    print(f"   default model (nested selection) {verdict} the distance threshold: {gain.mean():+.3f} on average",
          flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[25, 100])
    parser.add_argument("--repeats", type=int, default=3, help="grouped-CV trials")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS, metavar="SCENARIO")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--studies", type=int, default=5, help="simulated studies per size and scenario")
    parser.add_argument("--no-mlp", action="store_true", help="leave the paper's MLP out (its fits dominate at 100 gaits)")
    args = parser.parse_args()
    for n in args.sizes:
        for scenario in args.scenarios:
            runs = [print_study(n, scenario, seed, args.repeats, not args.no_mlp) for seed in range(args.seed, args.seed + args.studies)]
            print_summary(n, scenario, runs)


if __name__ == "__main__":
    main()
