"""Command-line commands of the study wing: ``gaitweb study …`` and ``gaitweb serve``.

Every command works on the app's database (instance folder, or ``GAITWEB_DATABASE_URL``); user errors
are ``GaitwebError``s, which the ``gaitweb`` shell prints on one line with exit code 2.
"""

from __future__ import annotations

import csv
from pathlib import Path

import click
from sqlalchemy import select
from sqlalchemy.engine import make_url

from motion.errors import GaitwebError

from . import db, exports, jobs, operations
from .models import Job, Participant, Researcher, Study


def _app(instance: str | None):
    from .app import create_app

    return create_app({"INSTANCE_PATH": instance, "RESUME_JOBS": False} if instance else {"RESUME_JOBS": False})


def _study(session, name: str) -> Study:
    study = session.scalar(select(Study).where(Study.name == name))
    if study is None:
        raise GaitwebError(f"no study called {name!r}")
    return study


@click.group("study")
@click.option("--instance", type=click.Path(file_okay=False), envvar="GAITWEB_INSTANCE_PATH",
              help="Instance folder (database, uploads, secrets); default ./instance.")
@click.pass_context
def study_group(ctx: click.Context, instance: str | None) -> None:
    """Run a perceptual study: accounts, participants, walks, stimuli, invitations, exports."""
    ctx.obj = _app(instance)


@study_group.command("create-admin")
@click.option("--username", "-u", required=True, help="Login name of the researcher")
@click.password_option(prompt="Password (at least 10 characters)")
@click.pass_obj
def create_admin(app, username: str, password: str) -> None:
    """Create a researcher account."""
    with app.app_context():
        operations.create_admin(db.session(), username, password)
    click.echo(f"created researcher {username}")


@study_group.command("create")
@click.argument("name")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--same-gender/--any-gender", default=True, show_default=True)
@click.option("--afc-pairs", "--pairs", "n_2afc_pairs", type=int, default=4, show_default=True,
              help="2AFC pairs in section 1")
@click.option("--section1", nargs=2, default=("own-gait/own-avatar", "own-gait/generic-avatar"), show_default=True,
              help="The two conditions section 1 compares")
@click.option("--cycles", "--cycles-per-clip", "cycles_per_clip", type=int, default=3, show_default=True,
              help="Gait cycles per clip")
@click.option("--catch-trials", type=int, default=0, show_default=True)
@click.option("--repeat-trials", type=int, default=0, show_default=True)
@click.option("--completion-code", default="")
@click.option("--completion-url", default="")
@click.pass_obj
def create(app, name: str, section1: tuple[str, str], **settings) -> None:
    """Create a study."""
    with app.app_context():
        study = operations.create_study(db.session(), {"name": name, "section1_a": section1[0],
                                                       "section1_b": section1[1], **settings})
        click.echo(f"created study {study.name!r} (id {study.id})")


@study_group.command("import-participants")
@click.argument("study_name")
@click.argument("csv_path", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.pass_obj
def import_participants(app, study_name: str, csv_path: Path) -> None:
    """Import participants from a CSV (all rows or none; every bad row is named)."""
    with app.app_context():
        s = db.session()
        added = operations.import_participants(s, _study(s, study_name), csv_path.read_text(encoding="utf-8-sig"),
                                               str(csv_path), base=csv_path.parent)
    click.echo(f"imported {added} participant(s)")


@study_group.command("upload-walk")
@click.argument("study_name")
@click.argument("code")
@click.argument("walk", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--asf", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.pass_obj
def upload_walk(app, study_name: str, code: str, walk: Path, asf: Path | None) -> None:
    """Check and attach a participant's walk (BVH, AMC with --asf, or a Kinect export)."""
    with app.app_context():
        s = db.session()
        study = _study(s, study_name)
        person = s.scalar(select(Participant).where(Participant.study_id == study.id, Participant.code == code))
        if person is None:
            raise GaitwebError(f"study {study_name!r} has no participant {code!r}")
        report = operations.attach_walk(s, person, walk, Path(app.config["DATA_DIR"]), asf)
    click.echo(f"{code}: {report['cycles']} cycles, {report['duration_s']} s, {len(report['warnings'])} warning(s)")
    for warning in report["warnings"]:
        click.echo(f"  warning: {warning}")


@study_group.command("generate-stimuli")
@click.argument("study_name")
@click.pass_obj
def generate_stimuli(app, study_name: str) -> None:
    """Plan the trials (once) and render every missing pair video (resumable: rerun after a stop)."""
    with app.app_context():
        s = db.session()
        study = _study(s, study_name)
        n = operations.plan(s, study)
        job = jobs.create_stimuli_job(s, study)
    jobs.run(app, job.id)
    with app.app_context():
        job = db.session().get(type(job), job.id)
        if job.status != "done":
            raise GaitwebError(f"stimuli of {study_name!r}: {job.message or job.status}")
    click.echo(f"{n} trials, {job.done} videos ready")


@study_group.command("invite")
@click.argument("study_name")
@click.option("--base-url", required=True, help="Public address of the app, e.g. https://study.example.org")
@click.option("--out", "-o", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option("--reissue-started", is_flag=True, help="Also replace links of participants who started")
@click.pass_obj
def invite(app, study_name: str, base_url: str, out: Path, reissue_started: bool) -> None:
    """Write invitation links (code,url) to a CSV; earlier links of those participants stop working."""
    with app.app_context():
        s = db.session()
        rows = operations.issue_invitations(s, _study(s, study_name), base_url, reissue_started)
    with out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["code", "url"])
        writer.writeheader()
        writer.writerows(rows)
    click.echo(f"{len(rows)} invitation(s) written to {out}")


@study_group.command("export")
@click.argument("study_name")
@click.option("--out", "-o", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option("--what", type=click.Choice(["responses", "gaitweb"]), default="responses", show_default=True)
@click.pass_obj
def export(app, study_name: str, out: Path, what: str) -> None:
    """Export the tidy responses CSV, or the gait-web (.csv, .json or .graphml by OUT's extension)."""
    with app.app_context():
        s = db.session()
        study = _study(s, study_name)
        if what == "responses":
            exports.tidy_responses(s, study).to_csv(out, index=False)
        else:
            exports.write_gaitweb(s, study, out)
    click.echo(f"wrote {out}")


@study_group.command("backup")
@click.argument("out", type=click.Path(dir_okay=False, path_type=Path))
@click.pass_obj
def backup_command(app, out: Path) -> None:
    """Write a consistent backup of the study database to OUT while the app runs (SQLite or pg_dump)."""
    from . import backup

    backup.backup(app.config["DATABASE_URL"], out)
    click.echo(f"backed up {make_url(app.config['DATABASE_URL']).render_as_string()} to {out}")


@study_group.command("restore")
@click.argument("source", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--yes", is_flag=True, help="Do not ask before replacing the database.")
@click.pass_obj
def restore_command(app, source: Path, yes: bool) -> None:
    """Replace the study database with the backup SOURCE (then migrate it to this version's schema)."""
    from . import backup

    if not yes:
        click.confirm(f"Replace every study, participant and answer in the database with {source}?", abort=True)
    app.extensions["gaitweb.engine"].dispose()
    backup.restore(app.config["DATABASE_URL"], source)
    click.echo(f"restored {source}")


@click.command("serve")
@click.option("--port", type=int, default=5000, show_default=True)
@click.option("--instance", type=click.Path(file_okay=False), envvar="GAITWEB_INSTANCE_PATH")
def serve(port: int, instance: str | None) -> None:
    """Development server on 127.0.0.1 (production: see docs/study.md for the gunicorn command)."""
    from .app import create_app

    app = create_app({"INSTANCE_PATH": instance} if instance else None)
    app.run(host="127.0.0.1", port=port, threaded=True)


DEMO_STUDY = "demo"


@click.command("demo")
@click.option("--dir", "folder", type=click.Path(file_okay=False, path_type=Path), default=Path("gaitweb-demo"),
              show_default=True, help="Instance folder of the demo (reused when run again)")
@click.option("--participants", type=click.IntRange(2, 40), default=6, show_default=True,
              help="Procedural walkers, half of each gender")
@click.option("--motions", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Use the walks in this folder (*.bvh, genders alternating) instead of procedural walkers")
@click.option("--serve/--no-serve", default=True, show_default=True)
@click.option("--port", type=int, default=5000, show_default=True)
def demo(folder: Path, participants: int, motions: Path | None, serve: bool, port: int) -> None:
    """Build a demo study (walks, avatars, rendered stimuli, an admin account, links) and serve it."""
    import secrets
    import threading
    import time

    from motion import io, walker

    from .app import create_app

    app = create_app({"INSTANCE_PATH": str(folder.resolve()), "RESUME_JOBS": False})
    with app.app_context():
        s = db.session()
        if not s.scalar(select(Researcher.id)):
            password = secrets.token_urlsafe(12)
            operations.create_admin(s, "admin", password)
            click.echo(f"researcher account: admin / {password}   (shown once)")
        study = s.scalar(select(Study).where(Study.name == DEMO_STUDY))
        if study is None:
            study = operations.create_study(s, {"name": DEMO_STUDY, "seed": 1, "n_2afc_pairs": 2, "cycles_per_clip": 2,
                                                "catch_trials": 1, "completion_code": "GAITWEB-DEMO"})
            walks = _demo_walks(Path(app.config["DATA_DIR"]) / "demo-walks", participants, motions, io, walker)
            rows = "code,gender,age\n" + "".join(f"{code},{gender},30\n" for code, gender, _ in walks)
            operations.import_participants(s, study, rows, "demo participants")
            by_code = {p.code: p for p in study.participants}
            for code, _, path in walks:
                report = operations.attach_walk(s, by_code[code], path, Path(app.config["DATA_DIR"]))
                click.echo(f"{code}: {report['cycles']} gait cycles, {report['duration_s']} s")
        n_trials = operations.plan(s, study)
        job = jobs.create_stimuli_job(s, study)
        job_id, study_id = job.id, study.id
    click.echo(f"{n_trials} trials; rendering the missing pair videos…")
    runner = threading.Thread(target=jobs.run, args=(app, job_id))
    runner.start()
    shown = None
    while runner.is_alive():
        runner.join(2)
        with app.app_context():
            state = db.session().get(Job, job_id)
            if (state.done, state.total) != shown:
                shown = (state.done, state.total)
                click.echo(f"  {state.done}/{state.total} videos", err=True)
    with app.app_context():
        s = db.session()
        state = s.get(Job, job_id)
        if state.status != "done":
            raise GaitwebError(f"demo stimuli: {state.message or state.status}")
        base = f"http://127.0.0.1:{port}"
        for row in operations.issue_invitations(s, s.get(Study, study_id), base):
            click.echo(f"participant {row['code']}: {row['url']}")
    click.echo(f"researcher dashboard: http://127.0.0.1:{port}/researcher/")
    if serve:
        time.sleep(0.1)
        app.run(host="127.0.0.1", port=port, threaded=True)


def _demo_walks(folder: Path, n: int, motions: Path | None, io, walker) -> list[tuple[str, str, Path]]:
    """(code, gender, walk file) of the demo's participants: given BVH files, or procedural walkers."""
    genders = ("female", "male")
    if motions is not None:
        files = sorted(motions.glob("*.bvh"))[:n]
        if len(files) < 2:
            raise GaitwebError(f"{motions}: fewer than 2 .bvh walks")
        return [(f.stem, genders[i % 2], f) for i, f in enumerate(files)]
    folder.mkdir(parents=True, exist_ok=True)
    walks = []
    for i in range(n):
        gender = genders[i % 2]
        path = folder / f"W{i + 1:02d}.bvh"
        if not path.exists():
            io.save_bvh(walker.generate_walker(100 + i, gender=gender, duration_s=5.0), path)
        walks.append((path.stem, gender, path))
    return walks


commands: list[click.Command] = [study_group, serve, demo]
