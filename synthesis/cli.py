"""Command-line commands of the synthesis wing (gathered into `gaitweb` by study/cli.py):
``gaitweb synthesize``, ``gaitweb family`` and ``gaitweb crowd``."""

from __future__ import annotations

import json
from pathlib import Path

import click

from motion.errors import GaitwebError


def _database(folder: str):
    from .database import GaitDatabase

    return GaitDatabase.open(folder, progress=lambda rel: click.echo(f"caching {rel}", err=True))


def _model(path: str | None, database):
    if path is None:
        from .pipeline import DescriptorDistanceModel

        return DescriptorDistanceModel(database)
    from analysis.models import load_model

    return load_model(path)


def _skeleton(path: str | None):
    if path is None:
        return None
    from motion.io import load

    motion = load(path)
    return motion.skeleton


def _write_json(path: Path, report: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2, default=float))


def _output_folder(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise GaitwebError(f"{out}: output must be a folder")
    out.mkdir(parents=True, exist_ok=True)
    return out


@click.command()
@click.argument("query", type=click.Path(exists=True, dir_okay=False))
@click.option("--database", "database_dir", required=True, type=click.Path(exists=True, file_okay=False),
              help="Folder of clean walks (cached in DB/.gaitweb-cache).")
@click.option("--model", "model_path", type=click.Path(exists=True),
              help="Trained pair classifier (used as a filter only when its card says it beat the distance "
                   "threshold under grouped CV). Default: gaitweb fits over every walk; paper takes the nearest.")
@click.option("--method", type=click.Choice(["gaitweb", "paper"]), default="gaitweb", show_default=True,
              help="gaitweb: weights fitted to the query's features, then the cycle edited to its robust figures; "
                   "paper: the 5 nearest similar walks by inverse distance.")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="BVH file to write.")
@click.option("--cycles", "n_cycles", default=4, show_default=True, type=int, help="Gait cycles to write.")
@click.option("--report", "report_path", type=click.Path(dir_okay=False), help="JSON report to write.")
@click.option("--skeleton", "skeleton_path", type=click.Path(exists=True, dir_okay=False),
              help="BVH whose skeleton the output uses (default: fitted to the capture's bone lengths).")
@click.option("--dissimilar", is_flag=True, help="Write the most dissimilar gait instead.")
def synthesize(query, database_dir, model_path, method, output, n_cycles, report_path, skeleton_path, dissimilar):
    """A personalized gait for the capture QUERY, blended from database walks and edited to its gait."""
    from .feet import describe_skate
    from .pipeline import synthesize as run

    database = _database(database_dir)
    model = _model(model_path, database) if model_path or method == "paper" else None
    _, report = run(query, database, model, method=method, n_cycles=n_cycles, dissimilar=dissimilar,
                    skeleton=_skeleton(skeleton_path), output=output)
    if report_path:
        _write_json(Path(report_path), report)
    q = report["quality"]
    gate = "" if report["model"]["used_as_filter"] else f"; model not used as a filter ({report['model']['reason']})"
    click.echo(f"{output}: {report['method']} method, {report['mode']} blend of {len(report['blend'])} walks "
               f"({report['database']['similar']} similar of {report['database']['gaits']}{gate}), "
               f"{report['timings_s']['total'] * 1000:.0f} ms; descriptor distance to the query "
               f"{q['descriptor_distance_to_query']:.2f} (the query's to the nearest walk "
               f"{q['query_to_nearest_database_walk']:.2f}, median {q['query_to_median_database_walk']:.2f}), "
               f"foot skate {describe_skate(q['foot_skate'])}")


def _save_all(motions, folder: Path, stem: str) -> list[str]:
    from motion.io import save_bvh

    paths = []
    for k, motion in enumerate(motions):
        path = folder / f"{stem}_{k:03d}.bvh"
        save_bvh(motion, path)
        paths.append(str(path))
    return paths


@click.command()
@click.argument("query", type=click.Path(exists=True, dir_okay=False))
@click.option("--database", "database_dir", required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--model", "model_path", type=click.Path(exists=True),
              help="Trained pair classifier (a filter only when its card says it beat the distance threshold).")
@click.option("--count", default=8, show_default=True, type=int, help="Members of the family.")
@click.option("--epsilon", default=0.3, show_default=True, type=float,
              help="The family's spread (median pairwise distance) as a share of the database's.")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--cycles", "n_cycles", default=4, show_default=True, type=int)
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False), help="Folder for the members.")
def family(query, database_dir, model_path, count, epsilon, seed, n_cycles, output):
    """A family of visibly different gaits, all near the capture QUERY (paper section 5.4)."""
    from .family import family as run

    database = _database(database_dir)
    folder = _output_folder(output)
    model = _model(model_path, database) if model_path else None
    motions, report = run(query, database, model, count=count, epsilon=epsilon, seed=seed, n_cycles=n_cycles)
    report["files"] = _save_all(motions, folder, "member")
    _write_json(folder / "family.json", report)
    spread, kin = report["spread"], report["kinematic_spread"]
    kinematic = (f"; kinematic {kin['median_pairwise']:.2f} against {kin['database_median_pairwise']:.2f}"
                 if "median_pairwise" in kin else "")
    click.echo(f"{folder}: {len(motions)} members, spread {spread['family_median_pairwise']:.2f} = "
               f"{spread['share_of_database']:.2f} of the database's {spread['database_median_pairwise']:.2f}"
               f"{kinematic}; all nearer the query than the median walk: {report['all_nearer_query_than_median_walk']}")


@click.command()
@click.option("--database", "database_dir", required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--model", "model_path", type=click.Path(exists=True),
              help="Trained pair classifier: mixes each seed with walks it calls similar (when it may filter).")
@click.option("--count", default=12, show_default=True, type=int, help="Walkers in the crowd.")
@click.option("--floor", default=0.1, show_default=True, type=float,
              help="No two walkers nearer than this share of the database's spread.")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--cycles", "n_cycles", default=4, show_default=True, type=int)
@click.option("--render", "video", type=click.Path(dir_okay=False), help="Also render the crowd scene (MP4).")
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False))
def crowd(database_dir, model_path, count, floor, seed, n_cycles, video, output):
    """N distinct walkers from a database: as many distinct seed walks as it holds, on one floor."""
    from .crowd import crowd as run
    from .crowd import render_crowd_scene

    database = _database(database_dir)
    folder = _output_folder(output)
    model = _model(model_path, database) if model_path else None
    motions, report = run(database, model, count=count, floor=floor, seed=seed, n_cycles=n_cycles)
    report["classifier"] = model_path or "none (seeds mixed with their nearest walks)"
    report["files"] = _save_all(motions, folder, "walker")
    if video:
        report["render"] = render_crowd_scene(motions, video, seed=seed)
    _write_json(folder / "crowd.json", report)
    spread = report["spread"]
    click.echo(f"{folder}: {len(motions)} walkers from {report['distinct_seeds']} distinct seeds, min pairwise "
               f"distance {spread['min_pairwise'] or 0:.2f} (floor {spread['floor']:.2f}, database spread "
               f"{spread['database_median_pairwise']:.2f})")


commands: list[click.Command] = [synthesize, family, crowd]
