"""Command-line commands of the study wing: ``gaitweb study …`` and ``gaitweb serve`` (``demo``: study/demo.py).

Every command works on the app's database (instance folder, or ``GAITWEB_DATABASE_URL``); user errors
are ``GaitwebError``s, which the ``gaitweb`` shell prints on one line with exit code 2.
"""

from __future__ import annotations

import functools
import os
import signal
import threading
from collections.abc import Callable
from pathlib import Path

import click
from flask import Flask
from sqlalchemy import select
from sqlalchemy.engine import make_url
from sqlalchemy.exc import SQLAlchemyError

from motion.atomic import atomic_path
from motion.errors import GaitwebError

from . import db, exports, jobs, operations
from .models import Participant, Study

INSTANCE_HELP = "Instance folder (database, uploads, secrets); default ./instance."


def open_app(instance: str | None, *, migrate: bool = False, need_database: bool = True) -> Flask:
    """The study app of ``instance`` for one command, built without side effects a command did not ask for:
    ``migrate`` brings the database to this version's schema (creating it) and says so on stderr; otherwise
    the database must exist at the current schema (``need_database``), or the command is refused on one
    line — a mistyped ``--instance`` never creates a new, empty study database."""
    from .app import create_app

    folder = Path(instance or Path.cwd() / "instance")
    if need_database and not migrate and not folder.is_dir() and "GAITWEB_DATABASE_URL" not in os.environ:
        raise GaitwebError(f"no instance folder at {folder}: check --instance, or create the database with "
                           "'gaitweb study migrate' (or 'gaitweb study create')")
    app = create_app({"INSTANCE_PATH": str(folder), "RESUME_JOBS": False, "AUTO_MIGRATE": False})
    url = app.config["DATABASE_URL"]
    shown = make_url(url).render_as_string()
    if migrate:
        before = db.schema_revision(url)
        db.upgrade(url, lock=Path(app.instance_path) / "migrate.lock")
        after = db.head_revision()
        if before != after:  # an up-to-date database says nothing
            click.echo(f"database {shown}: {'created' if before is None else f'migrated from {before}'} "
                       f"(schema {after})", err=True)
    elif need_database:
        try:
            found, wanted = db.schema_revision(url), db.head_revision()
        except SQLAlchemyError as err:
            reason = str(getattr(err, "orig", err)).splitlines()[0]
            raise GaitwebError(f"database {shown} cannot be read ({reason}): repair it with "
                               "'gaitweb study restore BACKUP'") from None
        if found is None:
            raise GaitwebError(f"no study database at {shown}: create it with 'gaitweb study migrate' "
                               "(or 'gaitweb study create')")
        if found != wanted:
            raise GaitwebError(f"database {shown} has schema {found}, this version needs {wanted}: "
                               "run 'gaitweb study migrate' (after 'gaitweb study backup')")
    return app


def with_app(*, migrate: bool = False, need_database: bool = True) -> Callable:
    """Decorator of a ``study`` subcommand: adds ``--instance`` (also accepted after the subcommand) and
    passes the command the app from :func:`open_app`, made only when the command runs (never for
    ``--help`` or a usage error)."""

    def decorate(command: Callable) -> Callable:
        @click.option("--instance", "instance_here", type=click.Path(file_okay=False), default=None,
                      help=INSTANCE_HELP)
        @click.pass_context
        @functools.wraps(command)
        def run(ctx: click.Context, instance_here: str | None, *args, **kwargs):
            given = ctx.obj if isinstance(ctx.obj, str) else None
            if given and instance_here and Path(given).resolve() != Path(instance_here).resolve():
                raise click.UsageError(f"--instance given twice: {given} and {instance_here}")
            app = open_app(instance_here or given, migrate=migrate, need_database=need_database)
            return command(app, *args, **kwargs)

        return run

    return decorate


def _study(session, name: str) -> Study:
    study = session.scalar(select(Study).where(Study.name == name))
    if study is None:
        raise GaitwebError(f"no study called {name!r}")
    return study


@click.group("study")
@click.option("--instance", type=click.Path(file_okay=False), envvar="GAITWEB_INSTANCE_PATH", help=INSTANCE_HELP)
@click.pass_context
def study_group(ctx: click.Context, instance: str | None) -> None:
    """Run a perceptual study: accounts, participants, walks, stimuli, invitations, exports."""
    ctx.obj = instance  # the app is made by each subcommand when it runs (with_app)


@study_group.command("migrate")
@with_app(migrate=True)
def migrate(app: Flask) -> None:
    """Create the study database or bring it to this version's schema (idempotent; back up first)."""
    click.echo(f"database {make_url(app.config['DATABASE_URL']).render_as_string()}: schema {db.head_revision()}")


@study_group.command("create-admin")
@click.option("--username", "-u", required=True, help="Login name of the researcher")
@click.password_option(prompt="Password (at least 10 characters)")
@with_app(migrate=True)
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
@with_app(migrate=True)
def create(app, name: str, section1: tuple[str, str], **settings) -> None:
    """Create a study."""
    with app.app_context():
        study = operations.create_study(db.session(), {"name": name, "section1_a": section1[0],
                                                       "section1_b": section1[1], **settings})
        click.echo(f"created study {study.name!r} (id {study.id})")


@study_group.command("import-participants")
@click.argument("study_name")
@click.argument("csv_path", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@with_app()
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
@click.option("--keep-video", is_flag=True, help="keep an uploaded video (by default only what was captured "
              "from it is kept)")
@with_app()
def upload_walk(app, study_name: str, code: str, walk: Path, asf: Path | None, keep_video: bool) -> None:
    """Check and attach a participant's walk (BVH, AMC with --asf, a Kinect export, or a video of them walking:
    the walk and their avatar are captured from it)."""
    with app.app_context():
        s = db.session()
        study = _study(s, study_name)
        person = s.scalar(select(Participant).where(Participant.study_id == study.id, Participant.code == code))
        if person is None:
            raise GaitwebError(f"study {study_name!r} has no participant {code!r}")
        report = operations.attach_walk(s, person, walk, Path(app.config["DATA_DIR"]), asf, keep_video=keep_video)
    click.echo(f"{code}: {report['cycles']} cycles, {report['duration_s']} s, {len(report['warnings'])} warning(s)")
    if "avatar" in report:
        click.echo(f"  avatar from the video: {report['avatar']} (preview {report['avatar_preview']})")
    for warning in report["warnings"]:
        click.echo(f"  warning: {warning}")


@study_group.command("generate-stimuli")
@click.argument("study_name")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local render processes (default: RENDER_WORKERS, else one per CPU, at most 8).")
@click.option("--scheduler", default=None, envvar="GAITWEB_RENDER_SCHEDULER",
              help="Render on the Dask cluster at this address (e.g. tcp://head:8786) instead of local processes.")
@click.option("--shard", "shard_spec", default=None,
              help="K/N (1-based) or 'slurm' (this Slurm array task's part): render only this node's part into "
                   "the shared instance folder; afterwards one run without --shard publishes the rest.")
@with_app()
def generate_stimuli(app, study_name: str, workers: int | None, scheduler: str | None, shard_spec: str | None) -> None:
    """Plan the trials (once) and render every missing pair video (resumable: rerun after a stop)."""
    from renderer.jobs import parse_shard

    shard = parse_shard(shard_spec) if shard_spec else None
    app.config.update({k: v for k, v in (("RENDER_WORKERS", workers), ("RENDER_SCHEDULER", scheduler)) if v})
    with app.app_context():
        s = db.session()
        study = _study(s, study_name)
        n = operations.plan(s, study)
        study_id = study.id
        job = None if shard else jobs.create_stimuli_job(s, study)
    if shard is not None:
        published, missing = jobs.render_shard(app, study_id, shard)
        click.echo(f"shard {shard[0]}/{shard[1]}: {published} videos in place, {missing} left to other shards"
                   + ("; run generate-stimuli without --shard once they are done" if missing else ""))
        return
    jobs.run(app, job.id)
    with app.app_context():
        job = db.session().get(type(job), job.id)
        if job.status != "done":
            raise GaitwebError(f"stimuli of {study_name!r}: {job.message or job.status}")
    click.echo(f"{n} trials, {job.done} videos ready")


@study_group.command("manifest")
@click.argument("study_name")
@click.option("--out", "-o", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="The manifest's render cache (default: the instance's clip cache, which generate-stimuli reads).")
@with_app()
def manifest(app, study_name: str, out: Path, cache_dir: Path | None) -> None:
    """Plan the trials (once) and write them as a manifest for 'gaitweb render study' (cluster rendering)."""
    from .manifest import write_manifest

    with app.app_context():
        s = db.session()
        study = _study(s, study_name)
        trials = operations.plan(s, study)
        pairs = write_manifest(s, study, out, cache_dir or jobs.clip_cache(app), jobs.stimulus_size(app))
    click.echo(f"{trials} trials, {pairs} distinct pairs: wrote {out} (render it with 'gaitweb render study {out}')")


@study_group.command("invite")
@click.argument("study_name")
@click.option("--base-url", required=True, help="Public address of the app, e.g. https://study.example.org")
@click.option("--out", "-o", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option("--reissue-started", is_flag=True, help="Also replace links of participants who started")
@with_app()
def invite(app, study_name: str, base_url: str, out: Path, reissue_started: bool) -> None:
    """Write invitation links (code,url) to a CSV; earlier links of those participants stop working."""
    with app.app_context():
        s = db.session()
        rows = operations.issue_invitations(s, _study(s, study_name), base_url, reissue_started, commit=False)
        with atomic_path(out) as partial:
            partial.write_text(exports.csv_text(rows, ["code", "url"]), newline="")
        s.commit()  # the new tokens replace the old ones only once the file holding them exists
    click.echo(f"{len(rows)} invitation(s) written to {out}")


@study_group.command("export")
@click.argument("study_name")
@click.option("--out", "-o", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option("--what", type=click.Choice(["responses", "gaitweb"]), default="responses", show_default=True)
@with_app()
def export(app, study_name: str, out: Path, what: str) -> None:
    """Export the tidy responses CSV, or the gait-web (.csv, .json or .graphml by OUT's extension)."""
    with app.app_context():
        s = db.session()
        study = _study(s, study_name)
        if what == "responses":
            with atomic_path(out) as partial:
                partial.write_text(exports.tidy_csv(exports.tidy_responses(s, study)), newline="")
        else:
            exports.write_gaitweb(s, study, out)
    click.echo(f"wrote {out}")


@study_group.command("backup")
@click.argument("out", type=click.Path(dir_okay=False, path_type=Path))
@with_app()
def backup_command(app, out: Path) -> None:
    """Write a consistent backup of the study database to OUT while the app runs (SQLite or pg_dump)."""
    from . import backup

    backup.backup(app.config["DATABASE_URL"], out)
    click.echo(f"backed up {make_url(app.config['DATABASE_URL']).render_as_string()} to {out}")


@study_group.command("restore")
@click.argument("source", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--yes", is_flag=True, help="Do not ask before replacing the database.")
@with_app(need_database=False)
def restore_command(app, source: Path, yes: bool) -> None:
    """Replace the study database with the backup SOURCE (then migrate it to this version's schema)."""
    from . import backup

    if not yes:
        click.confirm(f"Replace every study, participant and answer in the database with {source}?", abort=True)
    backup.restore(app.config["DATABASE_URL"], source)
    click.echo(f"restored {source}")


@click.command("serve")
@click.option("--port", type=int, default=5000, show_default=True)
@click.option("--instance", type=click.Path(file_okay=False), envvar="GAITWEB_INSTANCE_PATH")
@click.option("--worker/--no-worker", default=True, show_default=True,
              help="Start a `gaitweb worker` process for the jobs: stimuli, walk previews (else they wait for one).")
def serve(port: int, instance: str | None, worker: bool) -> None:
    """Development server on 127.0.0.1 (production: see docs/study.md for the gunicorn command)."""
    app = open_app(instance, migrate=True)
    app.config["JOB_RUNNER"] = "worker"
    serve_with_worker(app, port, worker)


def serve_with_worker(app: Flask, port: int, worker: bool = True) -> None:
    """Serve ``app`` on 127.0.0.1:``port`` with a ``gaitweb worker`` child process that renders its jobs (the
    web process only answers requests); the worker is stopped when the server stops."""
    child = jobs.spawn_worker(app.instance_path) if worker else None
    try:
        app.run(host="127.0.0.1", port=port, threaded=True, use_reloader=False)
    finally:
        if child is not None:
            child.terminate()
            child.wait(timeout=30)


@click.command("worker")
@click.option("--instance", type=click.Path(file_okay=False), envvar="GAITWEB_INSTANCE_PATH", help=INSTANCE_HELP)
@click.option("--poll", "poll_s", type=click.FloatRange(min=0.05), default=1.0, show_default=True,
              help="Seconds between looks for new jobs.")
@click.option("--once", is_flag=True, help="Run the pending jobs, then exit.")
def worker(instance: str | None, poll_s: float, once: bool) -> None:
    """Run the study app's background jobs (stimuli and walk previews) in this process, apart from the web workers;
    a job it leaves unfinished (killed, restarted) is taken over by the next worker."""
    app = open_app(instance)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    click.echo(f"gaitweb worker: jobs of {app.instance_path}" + ("" if once else " (Ctrl-C stops)"), err=True)
    try:
        ran = jobs.work(app, poll_s=poll_s, once=once, stop=stop)
    except KeyboardInterrupt:
        return
    click.echo(f"gaitweb worker: {ran} job(s) run", err=True)


commands: list[click.Command] = [study_group, serve, worker]
