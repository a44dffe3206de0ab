"""`gaitweb demo`: a whole study on procedural walkers, and with ``--simulate`` the pipeline end to end.

Steps (each reuses what an earlier run left in the demo folder):

1. walks — one procedural walker per participant (``--motions DIR`` uses real recordings instead);
2. study — participants with avatars (MakeHuman bodies where MakeHuman's data is installed, as ``make setup``
   does, else the capsule figure; ``--body`` chooses), walks checked and attached (one participant's walk and avatar
   captured from a rendered video of their walk, as a phone recording would be), trials planned;
3. stimuli — every pair video rendered through the renderer's cache, with a progress bar;
4. access — an admin account (the password is printed once, at creation) and participant links;
5. ``--simulate`` — simulated participants answer through the real participant API, then the gait-web
   is exported, analysed and used to train a model (when its answers hold both labels: a small demo's
   may all say "dissimilar", and then the gait is blended without a model, as the demo says), and a noisy
   capture of a new walker is turned into a personalized gait and rendered;
6. the server, on 127.0.0.1 (unless ``--no-serve``).
"""

from __future__ import annotations

import json
import secrets
import shutil
import threading
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from urllib.parse import urlsplit

import click
import numpy as np
from sqlalchemy import select
from tqdm import tqdm

from analysis import simulate
from motion.errors import GaitwebError

from . import db, exports, jobs, operations
from .models import Job, Participant, Researcher, Study, TrialEvent
from .security import page_csrf_token

STUDY_NAME = "gaitweb demo"
ADMIN = "admin"
WALK_SECONDS = 8.0
FILMED_WALK_SECONDS = 14.0
SIMULATED_VIEWING = timedelta(minutes=1)  # longer than any stimulus
MOTION_SUFFIXES = (".bvh", ".amc", ".csv", ".tsv", ".txt", ".json")


@dataclass
class DemoResult:
    """Where the demo put everything (printed at the end, returned for tests)."""

    folder: Path
    links: dict[str, str] = field(default_factory=dict)
    outputs: dict[str, Path] = field(default_factory=dict)


def _demo_gaits(n: int, seed: int) -> simulate.SimulatedGaits:
    """The demo's participants as the simulation's gait pool, so simulated judges see real differences."""
    return simulate.make_gaits(n, seed, source="walker")


def write_walks(gaits: simulate.SimulatedGaits, folder: Path) -> dict[str, Path]:
    """One BVH walk per participant (kept when already there)."""
    from motion.io import save_bvh
    from motion.walker import generate_walker

    folder.mkdir(parents=True, exist_ok=True)
    walks = {}
    for code, params in zip(gaits.ids, gaits.params, strict=True):
        path = folder / f"{code}.bvh"
        if not path.exists():
            save_bvh(generate_walker(params, duration_s=WALK_SECONDS), path)
        walks[code] = path
    return walks


def filmed_walk(params, walk: Path, height: float) -> Path:
    """A video of the walker ``params`` as a phone on a tripod would film it (a panning side view of an
    avatar, 640×360), for the participant whose walk the demo captures from video; kept when already there.
    It walks FILMED_WALK_SECONDS: capture from video keeps only cleanly alternating strides, and the study's
    clips need 3 cycles of one foot."""
    from motion.walker import generate_walker
    from renderer.avatar import default_avatar
    from renderer.clips import render_clip
    from renderer.scene import RenderSettings

    video = walk.with_name(f"{walk.stem}-filmed.mp4")
    if not video.exists():
        render_clip(generate_walker(params, duration_s=FILMED_WALK_SECONDS),
                    default_avatar({"height": height, "top": "#b03a2e"}), video,
                    RenderSettings(width=640, height=360, camera="pan"), poster=None)
    return video


def captured_walks(app, study_id: int, walks: dict[str, Path]) -> dict[str, Path]:
    """``walks`` with each uploaded video replaced by the walk captured from it (what the study keeps)."""
    with app.app_context():
        stored = {p.code: Path(p.walk_path) for p in db.session().get(Study, study_id).participants if p.walk_path}
    return {code: stored.get(code, path) if operations.is_video(path) else path for code, path in walks.items()}


def recorded_walks(folder: Path) -> dict[str, Path]:
    """Real recordings for ``--motions``: every motion file in the folder, one participant each."""
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in MOTION_SUFFIXES and p.is_file())
    if len(files) < 2:
        raise GaitwebError(f"{folder}: --motions needs at least 2 motion files, found {len(files)}")
    return {f"R{i + 1:03d}": path for i, path in enumerate(files)}


def demo_body(requested: str | None) -> str:
    """The demo avatars' figure: ``requested``, else a MakeHuman body where its data is installed (said so)."""
    from renderer.avatar import AvatarError
    from renderer.makehuman import makehuman_data

    if requested is None:
        try:
            makehuman_data()
            requested = "makehuman"
        except AvatarError as err:
            click.echo(f"avatars: capsule figures ({err})")
            return "capsule"
    click.echo(f"avatars: {'MakeHuman bodies' if requested == 'makehuman' else 'capsule figures'}")
    return requested


def _participants_csv(codes: list[str], genders: list[str], heights: list[float], body: str) -> str:
    rng = np.random.default_rng(7)
    skins = ("#f1c27d", "#e0ac69", "#c68642", "#8d5524", "#ffdbac")
    tops = ("#4a6fa5", "#a54a4a", "#4aa56f", "#a5944a", "#7a4aa5")
    lines = ["code,gender,age,avatar_height,avatar_build,avatar_skin,avatar_top,avatar_body"]
    for i, (code, gender, height) in enumerate(zip(codes, genders, heights, strict=True)):
        lines.append(f"{code},{gender},{int(rng.integers(19, 60))},{height:.2f},{rng.uniform(0.3, 0.7):.2f},"
                     f"{skins[i % len(skins)]},{tops[i % len(tops)]},{body}")
    return "\n".join(lines) + "\n"


def prepare_study(app, walks: dict[str, Path], genders: dict[str, str], heights: dict[str, float],
                  body: str = "capsule") -> int:
    """Create (or find) the demo study with its participants and walks, and plan it; returns its id."""
    with app.app_context():
        s = db.session()
        study = s.scalar(select(Study).where(Study.name == STUDY_NAME))
        if study is None:
            study = operations.create_study(s, {"name": STUDY_NAME, "seed": 2017, "n_2afc_pairs": 2,
                                                "cycles_per_clip": 3, "completion_code": "GAITWEB-DEMO"})
        if not study.participants:
            codes = list(walks)
            operations.import_participants(s, study, _participants_csv(
                codes, [genders[c] for c in codes], [heights[c] for c in codes], body), "demo participants")
            s.refresh(study)
        for person in study.participants:
            if person.walk_path is None and study.planned_at is None:
                operations.attach_walk(s, person, walks[person.code], Path(app.config["DATA_DIR"]))
        operations.plan(s, study)
        return study.id


def render_stimuli(app, study_id: int) -> None:
    """Run the stimuli job in this process with a progress bar (a rerun renders only what is missing)."""
    with app.app_context():
        s = db.session()
        job = jobs.create_stimuli_job(s, s.get(Study, study_id))
        job_id = job.id
    worker = threading.Thread(target=jobs.run, args=(app, job_id), daemon=True)
    worker.start()
    with tqdm(desc="stimuli", unit="video") as bar:
        while True:
            worker.join(timeout=0.5)
            with db.new_session(app) as s:
                job = s.get(Job, job_id)
                bar.total, bar.n = job.total or None, job.done or 0
                bar.refresh()
                status, message = job.status, job.message
            if not worker.is_alive():
                break
    if status != "done":
        raise GaitwebError(f"rendering the demo stimuli failed: {message or status}")


def ensure_admin(app) -> str | None:
    """Create the admin account on the first run; returns its new password (shown once) or None."""
    with app.app_context():
        s = db.session()
        if s.scalar(select(Researcher).where(Researcher.username == ADMIN)) is not None:
            return None
        password = secrets.token_urlsafe(12)
        operations.create_admin(s, ADMIN, password)
        return password


def invitation_links(app, study_id: int, base_url: str) -> dict[str, str]:
    """Fresh links for the participants who have not started (earlier links of theirs stop working)."""
    with app.app_context():
        s = db.session()
        return {row["code"]: row["url"] for row in operations.issue_invitations(s, s.get(Study, study_id), base_url)}


def answer_as_simulated(app, links: dict[str, str], gaits: simulate.SimulatedGaits, seed: int) -> int:
    """Every invited participant answers through the participant pages and JSON API, as a browser would;
    the answers come from the simulation's judges (analysis.simulate). Returns the answers saved."""
    index = {code: i for i, code in enumerate(gaits.ids)}
    saved = 0
    for code, url in links.items():
        client = app.test_client()
        page = client.get(urlsplit(url).path, follow_redirects=True)
        token = page_csrf_token(page.text)
        client.post("/p/consent", data={"consent": "agree", "csrf_token": token})
        client.post("/p/demographics", data={"gender": str(gaits.genders[index[code]]), "age": "30",
                                              "csrf_token": token})
        client.post("/p/instructions", data={"csrf_token": token})
        with app.app_context():
            person = db.session().scalar(select(Participant).where(Participant.code == code))
            trials = [(t.id, t.kind, t.own_side, t.other.code if t.other else None) for t in person.trials]
            _simulated_viewing(person, [tid for tid, *_ in trials])
        pairs = [(tid, own, other) for tid, kind, own, other in trials if kind != "2afc" and other in index]
        answers = simulate.answer_trials(gaits, np.array([index[code]] * len(pairs), dtype=int),
                                         np.array([index[o] for _, _, o in pairs], dtype=int),
                                         np.array([own == "left" for _, own, _ in pairs], dtype=bool),
                                         seed=seed + index[code])
        for k, (tid, _, _) in enumerate(pairs):
            for question, column in (("q1", "Q1"), ("q2", "Q2")):
                saved += _post_answer(client, token, tid, question, int(answers[column][k]),
                                      int(answers[f"response_time_s_{column}"][k] * 1000))
        for tid, kind, own, other in trials:
            if kind == "2afc":
                saved += _post_answer(client, token, tid, "choice", 1 if own == "left" else 2, 2500)
            elif other not in index:  # catch trials and repeats: the same gait twice → "No Difference"
                for question in ("q1", "q2"):
                    saved += _post_answer(client, token, tid, question, 4, 3000)
        done = client.post("/api/finish", headers={"X-CSRFToken": token})
        if done.status_code != 200:
            raise GaitwebError(f"simulated participant {code}: finishing failed ({done.status_code})")
    return saved


def _simulated_viewing(person: Participant, trial_ids: list[int]) -> None:
    """The playback events a browser would have sent (each video started, then played through a while
    later), written directly: a simulated participant does not sit through the videos."""
    end = datetime.now(UTC)
    s = db.session()
    for trial_id in trial_ids:
        for event, at in (("play", end - SIMULATED_VIEWING), ("played", end)):
            s.add(TrialEvent(participant_id=person.id, trial_id=trial_id, event=event, detail="simulated", at=at))
    s.commit()


def _post_answer(client, token: str, trial_id: int, question: str, value: int, elapsed_ms: int) -> int:
    reply = client.post("/api/answers", json={"trial_id": trial_id, "question": question, "value": value,
                                              "idempotency_key": secrets.token_hex(8),
                                              "response_time_ms": elapsed_ms},
                        headers={"X-CSRFToken": token})
    if reply.status_code != 200 or not reply.get_json().get("saved"):
        raise GaitwebError(f"an answer to trial {trial_id} was refused: {reply.get_data(as_text=True)[:200]}")
    return 1


def run_pipeline(app, study_id: int, folder: Path, walks: dict[str, Path], seed: int,
                 body: str = "capsule") -> dict[str, Path]:
    """Export → analysis report → model → personalized gait from a noisy capture → its video."""
    from analysis.gaitweb import GaitWeb
    from analysis.models import load_model, untrainable_reason
    from analysis.report import build_report, write_report
    from motion.noise import kinect_capture, write_kinect_json
    from motion.walker import WalkerParams, generate_walker
    from renderer.clips import render_clip, render_pair
    from renderer.specs import attributes_avatar
    from synthesis.database import GaitDatabase
    from synthesis.pipeline import synthesize

    out: dict[str, Path] = {}
    results = folder / "results"
    results.mkdir(parents=True, exist_ok=True)
    with app.app_context():
        s = db.session()
        study = s.get(Study, study_id)
        tidy = exports.tidy_responses(s, study)
        out["responses"] = results / "responses.csv"
        tidy.to_csv(out["responses"], index=False)
        out["gaitweb"] = exports.write_gaitweb(s, study, results / "gaitweb.graphml")
        first_video = next((t.video_key for p in study.participants for t in p.trials if t.kind == "pair"), None)
    if first_video:
        out["pair video"] = jobs.video_path(app, first_video)
    report_dir = results / "report"
    web = GaitWeb.read(out["gaitweb"])
    write_report(build_report(web, inputs=[str(out["gaitweb"])]), report_dir)
    out["report"] = report_dir / "report.html"

    motions_dir = results / "walks"
    motions_dir.mkdir(exist_ok=True)
    for code, path in walks.items():
        target = motions_dir / f"{code}{path.suffix}"
        if not target.exists():
            shutil.copyfile(path, target)
    untrainable = untrainable_reason(label for _, _, label in web.labelled_pairs())
    model_dir = None if untrainable else _trained_model(out["gaitweb"], motions_dir, results / "models" / "demo", seed)
    if model_dir is None:
        click.echo(f"model: not trained ({untrainable}); the personalized gait is blended without a similarity filter")
    else:
        out["model card"] = model_dir / "card.json"

    out["noisy capture"] = results / "newcomer_kinect.json"
    out["synthesized BVH"] = results / "newcomer_personalized.bvh"
    out["synthesis report"] = results / "newcomer_synthesis.json"
    out["synthesized video"] = results / "newcomer_personalized.mp4"
    out["comparison video"] = results / "newcomer_clean_vs_personalized.mp4"
    synthesized_with = str(model_dir) if model_dir is not None else "no model"
    if _synthesized_with(out["synthesis report"]) == synthesized_with and out["comparison video"].exists():
        return out
    newcomer = generate_walker(WalkerParams.random(seed + 999, "female"), duration_s=WALK_SECONDS)
    write_kinect_json(kinect_capture(newcomer, seed=seed), out["noisy capture"])
    model = load_model(model_dir) if model_dir is not None else None
    personalized, report = synthesize(out["noisy capture"], GaitDatabase.open(motions_dir), model,
                                      output=out["synthesized BVH"])
    avatar = attributes_avatar({"gender": "female", "height": newcomer.meta["walker"]["height_m"], "body": body})
    render_clip(personalized, avatar, out["synthesized video"])
    render_pair(newcomer, personalized, avatar, out["comparison video"])
    out["synthesis report"].write_text(json.dumps({"model": synthesized_with, **report}, indent=2, default=str))
    return out


def _trained_model(web_path: Path, motions_dir: Path, name_dir: Path, seed: int) -> Path:
    """The latest model version when it was trained on this very gait-web, else a newly trained one."""
    from analysis.models import read_card, train, versions_in
    from motion.atomic import file_sha256

    versions = versions_in(name_dir)
    if versions:
        latest = versions[-1][1]
        trained_on = [web["sha256"] for web in read_card(latest).get("gaitwebs", [])]
        if trained_on == [file_sha256(web_path)]:
            return latest
    return train([web_path], motions_dir, name_dir, n_repeats=2, seed=seed, n_boot=200).model_dir


def _synthesized_with(report_path: Path) -> str | None:
    """The model an earlier run's synthesis report names, if any."""
    try:
        return json.loads(report_path.read_text()).get("model")
    except (OSError, ValueError):
        return None


def run_demo(folder: Path, *, participants: int = 10, simulate_answers: bool = False, serve: bool = True,
             motions: Path | None = None, port: int = 5000, seed: int = 0, body: str | None = None) -> DemoResult:
    """The whole demo (see the module docstring); returns where everything is. ``body``: the avatars'
    figure (None: a MakeHuman body where its data is installed, else the capsule)."""
    from .app import create_app

    if participants < 4 or participants % 2:
        raise GaitwebError(f"--participants must be an even number of at least 4, got {participants}")
    folder = folder.resolve()
    result = DemoResult(folder)
    gaits = _demo_gaits(participants, seed)
    if motions is not None:
        walks = recorded_walks(motions)
        codes = list(walks)
        genders = {c: ("female", "male")[i % 2] for i, c in enumerate(codes)}
        heights = {c: 1.7 for c in codes}
        if simulate_answers:
            gaits = simulate.make_gaits(len(codes), seed, source="latent")
            gaits.ids = codes
            gaits.genders = np.array([genders[c] for c in codes])
    else:
        walks = write_walks(gaits, folder / "walks")
        genders = dict(zip(gaits.ids, map(str, gaits.genders), strict=True))
        heights = {c: p.height_m for c, p in zip(gaits.ids, gaits.params, strict=True)}
        first = gaits.ids[0]  # this participant's walk comes through a video and `capture`, avatar included
        walks[first] = filmed_walk(gaits.params[0], walks[first], heights[first])
        click.echo(f"filmed walk of {first} (captured from video): {walks[first]}")
    app = create_app({"INSTANCE_PATH": str(folder / "instance"), "RESUME_JOBS": False})
    click.echo(f"demo folder: {folder}")
    body = demo_body(body)
    study_id = prepare_study(app, walks, genders, heights, body)
    walks = captured_walks(app, study_id, walks)
    render_stimuli(app, study_id)
    password = ensure_admin(app)
    base_url = f"http://127.0.0.1:{port}"
    if password:
        click.echo(f"researcher login: {base_url}/researcher/  user {ADMIN}  password {password}  (shown once)")
    else:
        click.echo(f"researcher login: {base_url}/researcher/  user {ADMIN}  (password shown at the first run)")
    result.links = invitation_links(app, study_id, base_url)
    if simulate_answers:
        started = time.perf_counter()
        saved = answer_as_simulated(app, result.links, gaits, seed)
        click.echo(f"simulated participants saved {saved} answers through the participant API "
                   f"({time.perf_counter() - started:.1f} s)")
        result.outputs = run_pipeline(app, study_id, folder, walks, seed, body)
        result.links = invitation_links(app, study_id, base_url)
    if result.links:
        click.echo("participant links (each works for one participant):")
        for code, url in result.links.items():
            click.echo(f"  {code}: {url}")
    for name, path in result.outputs.items():
        click.echo(f"{name}: {path}")
    if serve:
        click.echo(f"serving the study on {base_url} (Ctrl-C stops)")
        from .commands import serve_with_worker

        app.config["JOB_RUNNER"] = "worker"
        serve_with_worker(app, port)
    return result


@click.command("demo")
@click.option("--dir", "folder", type=click.Path(file_okay=False, path_type=Path), default=Path("gaitweb-demo"),
              show_default=True, help="Folder for the demo's walks, database, videos and results.")
@click.option("--participants", type=int, default=10, show_default=True, help="Procedural walkers, half per gender.")
@click.option("--simulate", "simulate_answers", is_flag=True,
              help="Answer with simulated participants and run analysis, training and synthesis.")
@click.option("--no-serve", is_flag=True, help="Do not start the server at the end.")
@click.option("--motions", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Build the study from the real recordings in this folder instead.")
@click.option("--port", type=int, default=5000, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--body", type=click.Choice(["capsule", "makehuman"]), default=None,
              help="The avatars' figure (default: MakeHuman bodies where MakeHuman's data is installed).")
def demo_command(folder: Path, participants: int, simulate_answers: bool, no_serve: bool, motions: Path | None,
                 port: int, seed: int, body: str | None) -> None:
    """A study of procedural walkers: stimuli, admin account, participant links, and the server."""
    run_demo(folder, participants=participants, simulate_answers=simulate_answers, serve=not no_serve,
             motions=motions, port=port, seed=seed, body=body)


commands = [demo_command]
