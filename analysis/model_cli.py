"""``gaitweb features``, ``gaitweb train`` and ``gaitweb models list`` (gathered by analysis/cli.py)."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path

import click
import numpy as np

from motion.cycles import recording_cycles
from motion.errors import GaitwebError
from motion.io import load_segments

from .batch import run_batch
from .classifier import MODEL_CHOICES
from .descriptor_plots import plot_paper_figures
from .descriptors import DESCRIPTOR_KINDS, describe, describe_per_cycle, descriptor_kind, descriptor_names
from .evaluation import DEFAULT_SPLITS
from .gaitweb import read_people
from .models import DESCRIPTOR_KINDS as MODEL_DESCRIPTOR_KINDS
from .models import FeatureSettings, list_models, train
from .robust import ROBUST_NAMES, RepeatabilityWeighting

MOTION_SUFFIXES = (".bvh", ".amc", ".csv", ".tsv", ".txt", ".json", ".skl")


def motion_files(paths: tuple[Path, ...]) -> list[Path]:
    """The files named, with each folder replaced by the motion files directly inside it (sorted)."""
    found: list[Path] = []
    for path in paths:
        if path.is_dir():
            found += sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in MOTION_SUFFIXES)
        else:
            found.append(path)
    return found


def _file_features(path: Path, kind: str, robust: bool, foot: str, plots: Path | None) -> dict:
    """One file's descriptor over every usable segment (and robust features) as a JSON-ready object."""
    recording = recording_cycles(load_segments(path), source=str(path))
    per_cycle = describe_per_cycle(recording, kind, foot=foot)
    spec = descriptor_kind(kind)
    entry = {"file": str(path), "descriptor_kind": kind, "cycles": int(len(per_cycle)),
             "foot": "both" if spec.both_feet else foot,
             "segments": [s.index for s in recording.usable], "n_segments": len(recording.segments),
             "descriptor": [float(v) for v in spec.mean(per_cycle)], "names": list(spec.names)}
    if spec.groups:
        entry["groups"] = list(spec.groups)      # each group weighs as one feature in a distance
    if robust:
        entry["robust"] = [float(v) for v in describe(recording, "robust")]
        entry["robust_names"] = list(ROBUST_NAMES)
    if plots is not None:
        motion = recording.usable[0].motion
        entry["plots"] = [str(p) for p in plot_paper_figures(motion, plots, path.stem, foot=foot)]
    return entry


def _weights_from(table: Path, kind: str, foot: str) -> RepeatabilityWeighting:
    """Repeatability weights learned on the walks of a ``subject,file`` CSV (file paths relative to it)."""
    try:
        rows = list(csv.DictReader(table.open(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise GaitwebError(f"{table}: cannot read the subjects table ({err})") from err
    if not rows or not {"subject", "file"} <= set(rows[0]):
        raise GaitwebError(f"{table}: expected a CSV with columns subject,file")
    X = [describe(recording_cycles(load_segments(table.parent / r["file"])), kind, foot=foot) for r in rows]
    subjects = [r["subject"] for r in rows]
    if len(set(subjects)) < 2 or len(subjects) == len(set(subjects)):
        raise GaitwebError(f"{table}: repeatability weights need two or more people with two or more walks")
    return RepeatabilityWeighting().fit(np.array(X), np.array(subjects))


@click.command("features")
@click.argument("files", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="A JSON list, one object per file.")
@click.option("--csv", "as_csv", is_flag=True, help="CSV, one row per file.")
@click.option("--descriptor", "kind", type=click.Choice(list(DESCRIPTOR_KINDS)), default="paper", show_default=True,
              help="paper: the paper's 24 numbers; robust: 19 noise-robust features over both feet's cycles; "
                   "robust-body: those plus cadence, stride, step width and leg length (partly body size); "
                   "robust-curves: the 19 plus hip, knee and arm curves over the cycle, stride, step width and "
                   "trunk lean, to compare by group (the best gait descriptor for telling people apart, "
                   "docs/identity.md); robust-weighted: the 19 weighted by repeatability (needs --weights-from).")
@click.option("--robust", is_flag=True, help="Also add the robust features (both feet).")
@click.option("--weights-from", "weights_table", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="subject,file CSV of labelled walks (paths relative to it): learn repeatability weights on "
                   "them and add each file's standardized, weighted descriptor.")
@click.option("--foot", type=click.Choice(["left", "right"]), default="left", show_default=True,
              help="Reference foot: cycles run from its toe-off to its next toe-off (phase 0).")
@click.option("--strict", is_flag=True, help="Stop at the first unusable file instead of reporting it and going on.")
@click.option("--plots", type=click.Path(file_okay=False, path_type=Path),
              help="Also write the paper's Figures 5 (hips) and 7 (forearms) per file into this folder.")
def features_command(files: tuple[Path, ...], as_json: bool, as_csv: bool, kind: str, robust: bool,
                     weights_table: Path | None, foot: str, strict: bool, plots: Path | None) -> None:
    """The gait descriptor of each motion FILE (or of every motion file in a folder): the mean over the gait
    cycles of all its segments. Unusable files are reported and skipped (exit 2 at the end).

    Units (paper): amplitudes, phases and offsets in radians (phase 0 at the reference foot's toe-off), hand
    distances in metres, root speeds in m/s.
    """
    if as_json and as_csv:
        raise click.UsageError("choose one of --json and --csv")
    if descriptor_kind(kind).weighted and weights_table is None:
        raise click.UsageError(f"--descriptor {kind} learns its weights from labelled walks: add --weights-from")
    weights = _weights_from(weights_table, kind, foot) if weights_table else None
    done, failed = run_batch(motion_files(files), lambda p: _file_features(p, kind, robust, foot, plots),
                             strict=strict)
    entries = [entry for _, entry in done]
    if weights is not None and entries:
        weighted = weights.transform(np.array([e["descriptor"] for e in entries]))
        for entry, row in zip(entries, weighted, strict=True):
            entry["weighted"] = [float(v) for v in row]
    names = list(descriptor_names(kind)) + ([f"robust_{n}" for n in ROBUST_NAMES] if robust else []) + (
        [f"weighted_{n}" for n in descriptor_names(kind)] if weights is not None else [])
    for failure in failed:
        click.echo(f"{failure.message}", err=True)
    if as_json:
        errors = [{"file": str(f.item), "error": f.message} for f in failed]
        click.echo(json.dumps(entries + errors, indent=2))
    elif as_csv:
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        error = ["error"] if failed else []          # the column exists only when a file failed
        writer.writerow(["file", "cycles", *names, *error])
        for e in entries:
            values = e["descriptor"] + e.get("robust", []) + e.get("weighted", [])
            writer.writerow([e["file"], e["cycles"], *(f"{v:.6g}" for v in values), *([""] if failed else [])])
        for f in failed:
            writer.writerow([str(f.item), 0, *([""] * len(names)), f.message])
        sys.stdout.write(out.getvalue())
    else:
        for e in entries:
            seg = f", segments {e['segments']} of {e['n_segments']}" if e["n_segments"] > 1 else ""
            which = "cycles of both feet" if e["foot"] == "both" else f"{e['foot']}-foot cycles"
            click.echo(f"{e['file']}  ({e['cycles']} {which}{seg}, {kind})")
            values = e["descriptor"] + e.get("robust", []) + e.get("weighted", [])
            for name, value in zip(names, values, strict=True):
                click.echo(f"  {name:36} {value:>10.4f}")
    if failed:
        if len(failed) + len(entries) > 1:
            click.echo(f"{len(failed)} of {len(failed) + len(entries)} files unusable", err=True)
        sys.exit(2)


@click.command("train")
@click.argument("gaitwebs", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--motions", "motions_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder with each gait's motion file (the vertex's motion attribute, or SUBJECT.*), looked up in "
                   "its STUDY/ subfolder first.")
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Model NAME folder, e.g. models/NAME; each training adds a version v1, v2, ….")
@click.option("--previous", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Model to compare against in the card (default: the latest version in the NAME folder).")
@click.option("--descriptor", type=click.Choice(MODEL_DESCRIPTOR_KINDS), default="paper", show_default=True,
              help="Per-gait features: the paper's 24 numbers, the robust features (both feet), the robust "
                   "features weighted by their within-walk repeatability, or robust-curves (the robust features "
                   "plus hip, knee and arm curves, stride, step width and trunk lean; docs/identity.md).")
@click.option("--model", "model_name", type=click.Choice(list(MODEL_CHOICES)), default="auto", show_default=True,
              help="auto: the best candidate under grouped CV (chosen by a nested CV); paper-mlp: the paper's MLP; "
                   "or one candidate.")
@click.option("--pair-mode", type=click.Choice(["concat", "symmetric"]), default="concat", show_default=True,
              help="concat: PCA(x_i) ⊕ PCA(x_j) as in the paper; symmetric: |a−b| ⊕ a∘b.")
@click.option("--components", type=int, default=6, show_default=True, help="PCA components per gait.")
@click.option("--hidden", type=int, default=16, show_default=True, help="Hidden ReLU units of the MLP.")
@click.option("--people", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="CSV study,code,person naming the same person across studies (else: same motion content hash).")
@click.option("--repeats", type=int, default=6, show_default=True, help="Cross-validation trials.")
@click.option("--seed", type=int, default=0, show_default=True)
def train_command(gaitwebs: tuple[Path, ...], motions_dir: Path, out: Path, previous: Path | None, descriptor: str,
                  model_name: str, pair_mode: str, components: int, hidden: int, people: Path | None, repeats: int,
                  seed: int) -> None:
    """Train the similar/dissimilar pair classifier on the merged GAITWEBS (gait-web files or responses
    CSVs, several studies may repeat participant codes); print repeated-CV and grouped-CV tables of every
    candidate against the majority class; write the chosen model and its card."""
    settings = FeatureSettings(descriptor=descriptor, model=model_name, pair_mode=pair_mode, n_components=components,
                               hidden=hidden)
    result = train(list(gaitwebs), motions_dir, out, settings=settings, previous=previous, n_repeats=repeats,
                   seed=seed, people=read_people(people) if people else None)
    click.echo(result.tables)
    click.echo(f"\nfolds: repeated {DEFAULT_SPLITS['repeated']}-fold stratified over pairs; grouped "
               f"{DEFAULT_SPLITS['grouped']}-fold over gaits (no test gait seen in training); "
               "intervals: 95 % bootstrap over pairs")
    selection = result.card["selection"]
    click.echo(f"chosen: {selection['chosen']} ({selection['selection_note']})")
    click.echo(f"usable as a filter: {'yes' if selection['beats_threshold'] else 'no'}: {selection['reason']}")
    click.echo(f"model written to {result.model_dir}")
    changes = result.card.get("changes")
    if changes:
        click.echo(f"changes against {changes['previous']}:")
        for key, value in changes.items():
            if key != "previous" and value:
                click.echo(f"  {key}: {json.dumps(value)}")


@click.group("models")
def models_group() -> None:
    """Trained similarity models."""


@models_group.command("list")
@click.argument("root", required=False, default="models", type=click.Path(path_type=Path))
def list_command(root: Path) -> None:
    """List the model versions under ROOT (default: ./models)."""
    rows = list_models(root)
    if not rows:
        click.echo(f"no models under {root}")
        return
    click.echo(f"{'name':20} {'ver':>4} {'created':26} {'gaits':>6} {'pairs':>6} {'features':15} "
               f"{'model':24} {'grouped F1':>10}  studies")
    for r in rows:
        if "error" in r:
            click.echo(f"{r['name']:20} {r['version']:>4} unreadable: {r['error']}")
            continue
        f1 = "-" if r["grouped_f1_macro"] is None else f"{r['grouped_f1_macro']:.3f}"
        click.echo(f"{r['name']:20} {r['version']:>4} {r['created'] or '-':26} {r['gaits'] or 0:>6} "
                   f"{r['pairs'] or 0:>6} {r['descriptor']:15} {r['chosen']:24} {f1:>10}  "
                   f"{', '.join(r['studies'])}")


model_commands: list[click.Command] = [features_command, train_command, models_group]
