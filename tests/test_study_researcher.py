"""The researcher's side through the web pages: studies, participant import with a report naming every
bad row, walk upload with preview and refusal (real recordings), exclusion, background stimulus jobs
(resumable), invitations, recruitment-platform entry, progress and exports."""

from __future__ import annotations

import csv
import io
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest
from sqlalchemy import func, select
from study_support import build_study, csrf_of, enter, fake_renderer, make_config, watched

from analysis.gaitweb import GaitWeb
from study import create_app, db, exports, jobs, operations
from study.models import Job, Participant, Response, Study, Trial
from study.participant import withdraw_participant

CMU = "mocap/cmu_mb_bvh_01-09"


@pytest.fixture
def app(tmp_path):
    return create_app(make_config(tmp_path))


@pytest.fixture
def client(app):
    return logged_in(app)


def logged_in(app):
    """A test client logged in as a new researcher of ``app``."""
    client = app.test_client()
    with app.app_context():
        operations.create_admin(db.session(), "alice", "correct horse battery")
    token = csrf_of(client.get("/researcher/login").text)
    client.post("/researcher/login", data={"username": "alice", "password": "correct horse battery", "csrf_token": token})
    return client


def token_of(client, path: str = "/researcher/") -> str:
    return csrf_of(client.get(path).text)


def new_study(client, **fields) -> int:
    response = client.post("/researcher/studies", data={"name": "pilot", "seed": "4", "csrf_token": token_of(client), **fields})
    assert response.status_code == 302, response.text
    return int(response.headers["Location"].rsplit("/", 1)[1])


def upload(client, study_id: int, url: str, files: dict):
    token = token_of(client, f"/researcher/studies/{study_id}")
    data = {"csrf_token": token, **{k: (io.BytesIO(Path(p).read_bytes()), Path(p).name) for k, p in files.items()}}
    return client.post(url, data=data, content_type="multipart/form-data")


def participants(app) -> dict[str, Participant]:
    with app.app_context():
        return {p.code: p for p in db.session().scalars(select(Participant))}


def test_create_study_and_bad_settings_name_the_field(app, client):
    study_id = new_study(client, n_2afc_pairs="6", same_gender="on", catch_trials="1")
    unticked = client.post("/researcher/studies", data={"name": "mixed", "csrf_token": token_of(client)})
    with app.app_context():
        study = db.session().get(Study, study_id)
        assert (study.seed, study.n_2afc_pairs, study.catch_trials, study.same_gender) == (4, 6, 1, True)
        mixed = db.session().get(Study, int(unticked.headers["Location"].rsplit("/", 1)[1]))
        assert mixed.same_gender is False
    bad = client.post("/researcher/studies", data={"name": "other", "seed": "abc", "csrf_token": token_of(client)})
    assert bad.status_code == 400 and "seed: &#39;abc&#39; is not a whole number" in bad.text
    again = client.post("/researcher/studies", data={"name": "pilot", "csrf_token": token_of(client)})
    assert again.status_code == 400 and "exists" in again.text


def test_import_reports_every_bad_row_and_stores_nothing(app, client, tmp_path):
    study_id = new_study(client)
    bad = tmp_path / "people.csv"
    bad.write_text("code,gender,age,avatar_height,avatar_top\nP1,female,34,1.62,#ff0000\nP2,robot,30,,\n"
                   "P1,male,40,,\nP4,male,old,,\nP5,female,22,3.5,\n")
    response = upload(client, study_id, f"/researcher/studies/{study_id}/participants", {"csv": bad})
    assert response.status_code == 400
    for expected in ("line 3: gender &#39;robot&#39;", "line 4: code &#39;P1&#39; appears twice",
                     "line 5: age &#39;old&#39;", "line 6: avatar attribute height=3.5"):
        assert expected in response.text
    assert participants(app) == {}


def test_import_with_avatar_attributes_and_a_glb(app, client, tmp_path, shared_data):
    study_id = new_study(client)
    good = tmp_path / "people.csv"
    glb = shared_data / "avatars" / "CesiumMan.glb"
    good.write_text(f"code,gender,age,platform_id,glb,avatar_height,avatar_body\nP1,female,34,PRO-1,,1.62,\n"
                    f"P2,male,30,,{glb},,\nP3,male,58,,,1.80,MakeHuman\n")
    assert upload(client, study_id, f"/researcher/studies/{study_id}/participants", {"csv": good}).status_code == 302
    people = participants(app)
    assert people["P1"].avatar == {"height": 1.62, "build": 0.5, "gender": "female", "skin": "#d8a98a",
                                   "hair": "#3b2a20", "top": "#4a6fa5", "bottom": "#2e3440", "shoes": "#1e1e1e",
                                   "body": "capsule"}
    assert people["P3"].avatar["body"] == "makehuman" and people["P3"].avatar["age"] == 58.0  # shapes the body
    assert people["P1"].platform_id == "PRO-1" and people["P2"].avatar == {"glb": str(glb.resolve())}


def test_walk_upload_previews_real_recordings_and_refuses_unusable_ones(app, client, tmp_path, shared_data):
    study_id = new_study(client)
    people = tmp_path / "people.csv"
    people.write_text("code,gender\nS07,male\nS16,male\nK1,male\nBAD,male\n")
    upload(client, study_id, f"/researcher/studies/{study_id}/participants", {"csv": people})
    ids = {code: p.id for code, p in participants(app).items()}
    walk = f"/researcher/studies/{study_id}/participants/{{}}/walk"
    bvh = upload(client, study_id, walk.format(ids["S07"]), {"walk": shared_data / CMU / "07_01.bvh"})
    assert bvh.status_code == 200 and "Accepted: 2 gait cycles" in bvh.text and "T-pose" in bvh.text
    amc = upload(client, study_id, walk.format(ids["S16"]),
                 {"walk": shared_data / "mocap/cmu_asfamc/S16/16_15.amc", "asf": shared_data / "mocap/cmu_asfamc/S16/16.asf"})
    assert amc.status_code == 200 and "Accepted: 4 gait cycles" in amc.text
    kinect = upload(client, study_id, walk.format(ids["K1"]),
                    {"walk": shared_data / "kinect/andersson_kinectgait/Person001/1.txt"})
    assert kinect.status_code == 200 and "Accepted:" in kinect.text
    rest = upload(client, study_id, walk.format(ids["BAD"]), {"walk": shared_data / "edge/deep-motion-editing/rest.bvh"})
    assert rest.status_code == 400 and "Refused" in rest.text and "too few" in rest.text
    junk = tmp_path / "junk.bvh"
    junk.write_text("HIERARCHY\nROOT Hips\n{\n")
    refused = upload(client, study_id, walk.format(ids["BAD"]), {"walk": junk})
    assert refused.status_code == 400 and "junk.bvh" in refused.text
    stored = participants(app)
    assert stored["S07"].walk_report["cycles"] == 2 and Path(stored["S07"].walk_path).is_file()
    assert stored["S16"].walk_report["asf"].endswith("16.asf")
    assert stored["BAD"].walk_path is None and stored["BAD"].walk_report is None


def wait_for_job(client, job_id: int) -> dict:
    for _ in range(200):
        state = client.get(f"/api/jobs/{job_id}").json
        if state["status"] in ("done", "failed"):
            return state
        time.sleep(0.05)
    raise AssertionError("job did not finish")


def test_exclusion_plan_and_background_stimuli_job(app, client):
    study_id = new_study(client, n_2afc_pairs="2")
    with app.app_context():
        s = db.session()
        study = s.get(Study, study_id)
        operations.import_participants(s, study, "code,gender\nA,female\nB,female\nC,female\nD,female\n", "p.csv")
        for person in study.participants:
            person.walk_path, person.walk_hash = f"/walks/{person.code}.bvh", f"hash-{person.code}"
        s.commit()
        d = next(p for p in study.participants if p.code == "D")
    token = token_of(client, f"/researcher/studies/{study_id}")
    client.post(f"/researcher/studies/{study_id}/participants/{d.id}/exclude", data={"reason": "too noisy", "csrf_token": token})
    assert client.post(f"/researcher/studies/{study_id}/stimuli", data={"csrf_token": token}).status_code == 302
    with app.app_context():
        job_id = db.session().scalar(select(Job.id).where(Job.study_id == study_id))
    state = wait_for_job(client, job_id)
    assert state == {"id": job_id, "status": "done", "done": 12, "total": 12, "message": ""}  # 3 × (2 + 2)
    with app.app_context():
        s = db.session()
        trials = s.scalars(select(Trial)).all()
        assert all(t.video_key and jobs.video_path(app, t.video_key).is_file() for t in trials)
        assert d.id not in {t.participant_id for t in trials} | {t.other_id for t in trials}
    page = client.get(f"/researcher/studies/{study_id}")
    assert "excluded (too noisy)" in page.text and 'data-status="done"' in page.text


def test_a_stopped_job_resumes_and_renders_only_what_is_missing(tmp_path):
    calls = []

    def counting(spec, out, context):
        calls.append(spec)
        fake_renderer(spec, out, context)

    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=counting))
    build_study(app, [("A", "female"), ("B", "female"), ("C", "female")], n_2afc_pairs=1)
    made = len(calls)
    with app.app_context():
        s = db.session()
        keys = sorted({t.video_key for t in s.scalars(select(Trial))})
        assert made == len(keys)  # identical pairs are rendered once (content-addressed)
        for key in keys[:2]:
            jobs.video_path(app, key).unlink()  # the crash lost two videos
        study = s.scalar(select(Study))
        job = jobs.create_stimuli_job(s, study)
        job.status, job.heartbeat_at = "running", datetime.now(UTC) - timedelta(hours=1)  # its runner died
        s.commit()
        job_id = job.id
    for thread in jobs.resume_stale(app):
        thread.join()
    assert len(calls) == made + 2
    with app.app_context():
        assert db.session().get(Job, job_id).status == "done"


def test_a_failing_render_reaches_the_job_message(tmp_path):
    def broken(spec, out, context):
        raise RuntimeError("renderer exploded")

    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=broken))
    build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=0)
    with app.app_context():
        job = db.session().scalar(select(Job))
        assert job.status == "failed" and "renderer exploded" in job.message


def test_invitations_download_and_reissue(app, client):
    study_id, first = build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=0)
    token = token_of(client, f"/researcher/studies/{study_id}")
    response = client.post(f"/researcher/studies/{study_id}/invitations.csv", data={"csrf_token": token})
    assert response.mimetype == "text/csv" and "attachment" in response.headers["Content-Disposition"]
    rows = list(csv.DictReader(io.StringIO(response.text)))
    assert [r["code"] for r in rows] == ["A", "B"] and all(len(r["url"].rsplit("/", 1)[1]) >= 32 for r in rows)
    participant = app.test_client()
    assert participant.get(first["A"].replace("http://localhost", "")).status_code == 404  # replaced
    assert participant.get(rows[0]["url"].replace("http://localhost", "")).status_code == 302


@pytest.mark.parametrize("platform, query", [
    ("prolific", "PROLIFIC_PID=PID-A&STUDY_ID=s1&SESSION_ID=x9"),
    ("mturk", "workerId=PID-A&assignmentId=as1&hitId=h1"),
    ("sona", "id=PID-A"),
])
def test_recruitment_platform_entry_and_completion_redirect(app, platform, query):
    study_id, _ = build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=0, completion_code="CC77",
                              completion_url="https://example.org/done?cc={code}&who={participant}")
    client = app.test_client()
    assert client.get(f"/p/enter/{study_id}/{platform}?{query.replace('PID-A', 'nobody')}").status_code == 404
    assert client.get(f"/p/enter/{study_id}/{platform}?{query}").headers["Location"] == "/p/"
    token = csrf_of(client.get("/p/consent").text)
    client.post("/p/consent", data={"consent": "agree", "csrf_token": token})
    client.post("/p/demographics", data={"gender": "female", "age": "30", "csrf_token": token})
    client.post("/p/instructions", data={"csrf_token": token})
    with app.app_context():
        trials = db.session().scalar(select(Participant).where(Participant.code == "A")).trials
    for trial in trials:
        watched(client, token, trial.id)
        for q in trial.questions:
            client.post("/api/answers", json={"trial_id": trial.id, "question": q, "value": 4,
                                              "idempotency_key": f"platform-{trial.id}-{q}"}, headers={"X-CSRFToken": token})
    done = client.post("/api/finish", headers={"X-CSRFToken": token}).json
    assert done["redirect"] == "https://example.org/done?cc=CC77&who=PID-A"
    with app.app_context():
        person = db.session().scalar(select(Participant).where(Participant.code == "A"))
        assert person.platform_session["platform"] == platform


def test_progress_and_exports(app, client):
    study_id, links = build_study(app, [("A", "female"), ("B", "female"), ("C", "female")], n_2afc_pairs=0)
    for code in ("A", "B"):
        participant = app.test_client()
        token = enter(participant, links[code])
        with app.app_context():
            trials = db.session().scalar(select(Participant).where(Participant.code == code)).trials
        for trial in trials:
            for q, value in (("q1", 2), ("q2", 6 if trial.own_side == "left" else 2)):  # recoded Q2 = 6: similar
                participant.post("/api/answers", json={"trial_id": trial.id, "question": q, "value": value,
                                                       "idempotency_key": f"export-{trial.id}-{q}"},
                                 headers={"X-CSRFToken": token})
        if code == "A":
            assert participant.post("/api/finish", headers={"X-CSRFToken": token}).status_code == 200
    live = client.get(f"/api/studies/{study_id}/progress").json
    assert (live["participants"], live["started"], live["finished"]) == (3, 2, 1)
    assert live["answers"] == {"A": 4, "B": 4, "C": 0} and live["median_time_s"] >= 0
    page = client.get(f"/researcher/studies/{study_id}")
    assert '<span data-field="started">2</span> started' in page.text and 'data-answers-for="A">4<' in page.text
    tidy = client.get(f"/researcher/studies/{study_id}/responses.csv")
    rows = list(csv.DictReader(io.StringIO(tidy.text)))
    with app.app_context():
        assert len(rows) == db.session().scalar(select(func.count()).select_from(Response)) == 8
    assert {r["recoded"] for r in rows if r["question"] == "Q2"} == {"6"}
    assert {r["label"] for r in rows if r["question"] == "Q2"} == {"-1"}
    tidy_path = Path(app.instance_path) / "responses.csv"
    tidy_path.write_bytes(tidy.data)
    expected = [("A", "B", -1), ("A", "C", -1), ("B", "A", -1), ("B", "C", -1)]
    assert sorted(GaitWeb.from_responses_csv(tidy_path).labelled_pairs()) == expected  # analysis reads it as is
    for fmt in ("csv", "json", "graphml"):
        response = client.get(f"/researcher/studies/{study_id}/gaitweb.{fmt}")
        assert response.status_code == 200
        path = Path(app.instance_path) / f"web.{fmt}"
        path.write_bytes(response.data)
        web = GaitWeb.read(path)
        assert sorted(web.labelled_pairs()) == expected
    report = client.get(f"/researcher/studies/{study_id}/report.html")
    assert report.status_code == 200 and report.mimetype == "text/html"
    assert "data:image/png;base64," in report.text and "img-src data:" in report.headers["Content-Security-Policy"]


def test_import_accepts_the_documented_column_aliases(app, tmp_path, shared_data):
    glb = shared_data / "avatars" / "CesiumMan.glb"
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": "aliases"})
        added = operations.import_participants(
            s, study, f"Code,Gender,height,shirt,trousers,avatar\nP1,female,1.70,#112233,#445566,\nP2,male,,,,{glb}\n",
            "aliases.csv")
        people = {p.code: p.avatar for p in study.participants}
    assert added == 2
    assert (people["P1"]["height"], people["P1"]["top"], people["P1"]["bottom"]) == (1.7, "#112233", "#445566")
    assert people["P2"] == {"glb": str(glb.resolve())}
    with app.app_context(), pytest.raises(operations.ParticipantImportError, match="unknown column 'hat'"):
        operations.import_participants(db.session(), study, "code,gender,hat\nP3,male,red\n", "hat.csv")


def test_a_study_words_its_questions_itself(app, client):
    reworded = new_study(client, question_q2="Whose walk is more like yours?")
    default = new_study(client, name="default wording")
    with app.app_context():
        s = db.session()
        assert s.get(Study, reworded).question_q2 == "Whose walk is more like yours?"
        assert s.get(Study, default).question_q2 == "Which video depicts your gait (walking style)?"
        assert s.get(Study, default).question_choice == "Which video shows a better depiction of yourself?"
    assert "Whose walk is more like yours?" in client.get(f"/researcher/studies/{reworded}").text
    too_long = client.post("/researcher/studies", data={"name": "x", "question_q1": "y" * 301, "csrf_token": token_of(client)})
    assert too_long.status_code == 400 and "question_q1" in too_long.text


def test_demographics_reach_the_researcher(app, client):
    study_id, links = build_study(app, [("A", "female"), ("B", "male")], n_2afc_pairs=1, same_gender=False)
    participant = app.test_client()
    token = csrf_of(participant.get(links["A"].replace("http://localhost", ""), follow_redirects=True).text)
    participant.post("/p/consent", data={"consent": "agree", "csrf_token": token})
    participant.post("/p/demographics", data={"gender": "non-binary", "age": "41", "csrf_token": token})
    page = client.get(f"/researcher/studies/{study_id}").text
    assert '<td data-demographics-of="A">non-binary</td><td>41</td>' in page
    table = client.get(f"/researcher/studies/{study_id}/demographics.csv")
    assert table.status_code == 200 and table.headers["Cache-Control"] == "private, no-store"
    rows = {r["participant"]: r for r in csv.DictReader(io.StringIO(table.text))}
    assert (rows["A"]["reported_gender"], rows["A"]["reported_age"], rows["A"]["consent"]) == ("non-binary", "41", "yes")
    assert (rows["B"]["reported_gender"], rows["B"]["reported_age"], rows["B"]["consent"]) == ("", "", "")
    assert rows["A"]["recorded_gender"] == "female" and rows["A"]["consent_at"]


FORMULAS = ("=HYPERLINK(\"https://evil.example/?\"&B2,\"open\")", "+1+cmd", "-2+3", "@SUM(A1)")


def _formula_cells(text: str) -> list[str]:
    """Cells of a CSV text that a spreadsheet would evaluate as a formula (numbers are fine)."""
    def numeric(cell: str) -> bool:
        try:
            float(cell)
        except ValueError:
            return False
        return True

    return [cell for row in csv.reader(io.StringIO(text)) for cell in row
            if cell[:1] in ("=", "+", "-", "@", "\t", "\r") and not numeric(cell)]


def test_no_csv_export_carries_a_formula(app, client):
    codes = [(f"{formula}{n}", "female") for n, formula in enumerate(FORMULAS)]
    study_id, links = build_study(app, codes, n_2afc_pairs=0, name="=cmd|'/c calc'!A1")
    for code, _ in codes[:2]:
        participant = app.test_client()
        token = enter(participant, links[code])
        with app.app_context():
            trials = db.session().scalar(select(Participant).where(Participant.code == code)).trials
        for trial in trials:
            for q in trial.questions:
                saved = participant.post("/api/answers", json={"trial_id": trial.id, "question": q, "value": 2,
                                                               "idempotency_key": f"formula-{trial.id}-{q}"},
                                         headers={"X-CSRFToken": token})
                assert saved.status_code == 200, saved.json
    base = f"/researcher/studies/{study_id}"
    exported = {"invitations": client.post(f"{base}/invitations.csv", data={"csrf_token": token_of(client, base),
                                                                        "reissue_started": "on"}).text,
                "responses": client.get(f"{base}/responses.csv").text,
                "gaitweb": client.get(f"{base}/gaitweb.csv").text,
                "demographics": client.get(f"{base}/demographics.csv").text}
    for name, text in exported.items():
        assert "=HYPERLINK" in text or "cmd|" in text, name  # the values are there…
        assert _formula_cells(text) == [], name  # …but none starts a formula
    assert "'=HYPERLINK" in exported["invitations"] and "'-2+3" in exported["demographics"]
    for cell in ("=1+1", "+1+cmd", "-2+3", "@SUM(A1)", "\t=1", "\r=1"):
        assert exports.spreadsheet_safe(cell) == "'" + cell
    for cell in ("-0.5", "+3", "1e-3", "plain", "", 7, None):
        assert exports.spreadsheet_safe(cell) == cell


def test_study_names_outside_latin1_download_and_links_change_only_with_their_response(app, client, monkeypatch):
    study_id, links = build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=0, name="Gangstudie – 步态")
    base = f"/researcher/studies/{study_id}"
    responses = client.get(f"{base}/responses.csv")
    assert responses.status_code == 200
    disposition = responses.headers["Content-Disposition"]
    assert "filename*=UTF-8''Gangstudie%20%E2%80%93%20%E6%AD%A5%E6%80%81-responses.csv" in disposition
    assert 'filename="Gangstudie  -responses.csv"' in disposition or "filename=" in disposition.split(";")[1]
    disposition.encode("latin-1")  # a header werkzeug can send
    monkeypatch.setattr("study.researcher.csv_download", lambda *a, **k: 1 / 0)  # the response fails
    with pytest.raises(ZeroDivisionError):
        client.post(f"{base}/invitations.csv", data={"csrf_token": token_of(client, base)})
    monkeypatch.undo()
    assert app.test_client().get(links["A"].replace("http://localhost", "")).status_code == 302  # old link works
    fresh = client.post(f"{base}/invitations.csv", data={"csrf_token": token_of(client, base)})
    assert fresh.status_code == 200 and "filename*=UTF-8''" in fresh.headers["Content-Disposition"]
    new_link = next(csv.DictReader(io.StringIO(fresh.text)))["url"]
    assert app.test_client().get(links["A"].replace("http://localhost", "")).status_code == 404  # replaced
    assert app.test_client().get(new_link.replace("http://localhost", "")).status_code == 302


def test_walks_of_participants_with_similar_codes_never_share_a_file(app, shared_data, tmp_path):
    walks = {"a b": "07_01.bvh", "a_b": "08_01.bvh", "???": "07_02.bvh"}  # "???" sanitizes to nothing
    uploads = {}
    for n, (code, name) in enumerate(walks.items()):  # every browser uploads its file as "walk.bvh"
        uploads[code] = tmp_path / f"upload-{n}" / "walk.bvh"
        uploads[code].parent.mkdir()
        uploads[code].write_bytes((shared_data / CMU / name).read_bytes())
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": "codes"})
        operations.import_participants(s, study, "code,gender\n" + "".join(f"{c},male\n" for c in walks), "p.csv")
        people = {p.code: p for p in study.participants}
        for code in walks:
            operations.attach_walk(s, people[code], uploads[code], Path(app.config["DATA_DIR"]))
        stored = {code: Path(p.walk_path) for code, p in people.items()}
        hashes = {code: p.walk_hash for code, p in people.items()}
    assert len(set(stored.values())) == 3 and len(set(hashes.values())) == 3
    study_folder = Path(app.config["DATA_DIR"]) / "walks" / str(study.id)
    for code, path in stored.items():
        assert path.read_bytes() == (shared_data / CMU / walks[code]).read_bytes(), code  # each kept its own
        assert path.parent != study_folder and path.parent.parent == study_folder, code
    with app.test_request_context():
        withdraw_participant(db.session().get(Participant, people["a b"].id))
    assert not stored["a b"].exists() and stored["a_b"].exists() and stored["???"].exists()


def test_a_walk_too_short_for_the_studys_clips_is_flagged_and_stops_the_plan(app, shared_data):
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": "three cycles"})  # the default: 3 cycles per clip
        operations.import_participants(s, study, "code,gender\nS1,male\nS2,male\n", "p.csv")
        for person, name in zip(study.participants, ("05_01.bvh", "07_01.bvh"), strict=True):
            report = operations.attach_walk(s, person, shared_data / CMU / name, Path(app.config["DATA_DIR"]))
            assert report["cycles_one_foot"] == (3 if name == "05_01.bvh" else 1)
        with pytest.raises(operations.StudyError, match=r"S2 \(1\)") as refused:
            operations.plan(s, study)
        assert "S1" not in str(refused.value) and study.planned_at is None


def test_every_stimulus_previews_in_the_page_and_one_re_renders(app, client, monkeypatch):
    rendered = []

    def counting(spec, out_path, context):
        rendered.append(spec)
        fake_renderer(spec, out_path, context)

    app.config["STIMULUS_RENDERER"] = counting
    study_id, _ = build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=1)
    with app.app_context():
        trials = db.session().scalars(select(Trial).order_by(Trial.id)).all()
    page = client.get(f"/researcher/studies/{study_id}").text
    for trial in trials:
        src = f"/researcher/studies/{study_id}/trials/{trial.id}/video"
        assert f'src="{src}"' in page
        video = client.get(src)
        assert video.status_code == 200 and video.mimetype == "video/mp4" and video.data[4:8] == b"ftyp"
    assert client.get(f"/researcher/studies/{study_id + 1}/trials/{trials[0].id}/video").status_code == 404
    before = len(rendered)
    monkeypatch.setattr(jobs, "start", lambda app, job_id: jobs.run(app, job_id))  # the job, in this thread
    again = client.post(f"/researcher/studies/{study_id}/trials/{trials[0].id}/rerender",
                        data={"csrf_token": token_of(client, f"/researcher/studies/{study_id}")})
    assert again.status_code == 302
    assert len(rendered) == before + 1  # that one stimulus, rendered again
    assert client.get(f"/researcher/studies/{study_id}/trials/{trials[0].id}/video").status_code == 200


def _preview_study(client, app, shared_data, tmp_path) -> tuple[int, Participant]:
    """A study with one participant whose real walk was uploaded through the dashboard."""
    study_id = new_study(client)
    people = tmp_path / "people.csv"
    people.write_text("code,gender\nW1,male\n")
    upload(client, study_id, f"/researcher/studies/{study_id}/participants", {"csv": people})
    person = participants(app)["W1"]
    report = upload(client, study_id, f"/researcher/studies/{study_id}/participants/{person.id}/walk",
                    {"walk": shared_data / CMU / "05_01.bvh"})
    assert report.status_code == 200 and "gait cycles" in report.text
    return study_id, person


def test_an_uploaded_walk_previews_on_the_avatar_through_the_worker(tmp_path, shared_data):
    """The upload only queues a preview job (the request renders nothing); the job survives a restart of the
    app and the worker's loop renders it; the page then plays it; withdrawal deletes it."""
    rendered = []

    def counting(spec, out_path, context):
        rendered.append(spec)
        fake_renderer(spec, out_path, context)

    config = make_config(tmp_path, STIMULUS_RENDERER=counting, JOB_RUNNER="worker")
    app = create_app(config)
    client = logged_in(app)
    study_id, person = _preview_study(client, app, shared_data, tmp_path)
    assert rendered == []  # the web request returned without rendering
    with app.app_context():
        job = db.session().scalar(select(Job).where(Job.kind == jobs.PREVIEW))
        assert (job.status, job.participant_id, job.study_id) == ("queued", person.id, study_id)
    page = client.get(f"/researcher/studies/{study_id}").text
    src = f"/researcher/studies/{study_id}/participants/{person.id}/preview.mp4"
    assert f'data-preview-job="/api/jobs/{job.id}"' in page and f'data-preview-src="{src}"' in page
    assert f' src="{src}"' not in page and client.get(src).status_code == 404  # no <video> yet
    assert 'id="job"' not in page  # a preview is not the study's stimuli job

    restarted = create_app(config)  # the web process restarted before any worker ran: the job waits
    assert jobs.pending(restarted) == [job.id]
    assert jobs.work(restarted, once=True) == 1  # the `gaitweb worker` loop, until nothing is pending
    assert [(r["kind"], r["left"]["avatar"], r["right"]["avatar"]) for r in rendered] == [("preview", "W1", "generic")]
    assert client.get(f"/api/jobs/{job.id}").json == {"id": job.id, "status": "done", "done": 1, "total": 1, "message": ""}
    page = client.get(f"/researcher/studies/{study_id}").text
    assert f' src="{src}"' in page and "Walk on their avatar" in page and "data-preview-job" not in page
    video = client.get(src)
    assert video.status_code == 200 and video.data[4:8] == b"ftyp"

    again = client.post(f"/researcher/studies/{study_id}/participants/{person.id}/preview",
                        data={"csrf_token": token_of(client, f"/researcher/studies/{study_id}")})
    assert again.status_code == 302 and jobs.work(restarted, once=True) == 1
    assert len(rendered) == 1  # the same walk's preview exists: not rendered twice
    client.post(f"/researcher/studies/{study_id}/participants/{person.id}/withdraw",
                data={"csrf_token": token_of(client, f"/researcher/studies/{study_id}")})
    assert not jobs.preview_folder(app, person.id).exists()  # it showed their gait


def test_an_orphaned_preview_job_is_taken_over_and_a_failure_reaches_the_page(tmp_path, shared_data):
    def broken(spec, out_path, context):
        raise RuntimeError("no GL context")

    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=broken, JOB_RUNNER="worker", JOB_STALE_AFTER_S=1))
    client = logged_in(app)
    study_id, person = _preview_study(client, app, shared_data, tmp_path)
    with app.app_context():
        s = db.session()
        job = s.scalar(select(Job).where(Job.kind == jobs.PREVIEW))
        job.status, job.heartbeat_at = "running", datetime.now(UTC) - timedelta(minutes=5)  # its worker died
        s.commit()
        job_id = job.id
    assert "Preview rendering" in client.get(f"/researcher/studies/{study_id}").text
    assert jobs.pending(app) == [job_id] and jobs.work(app, once=True) == 1
    page = client.get(f"/researcher/studies/{study_id}").text
    assert "Preview failed: RuntimeError: no GL context" in page and "Preview on their avatar" in page


def test_progress_counts_drop_outs_and_draws_the_gaitweb(app, client):
    study_id, links = build_study(app, [("A", "female"), ("B", "female"), ("C", "female")], n_2afc_pairs=0)
    assert client.get(f"/researcher/studies/{study_id}/gaitweb.png").status_code == 404  # no answers yet
    quiet = app.test_client()
    enter(quiet, links["C"])
    with app.app_context():
        s = db.session()
        gone = s.scalar(select(Participant).where(Participant.code == "C"))
        gone.consent_at = datetime.now(UTC) - timedelta(hours=2)
        s.commit()
    participant = app.test_client()
    token = enter(participant, links["A"])
    with app.app_context():
        trials = db.session().scalar(select(Participant).where(Participant.code == "A")).trials
    for trial in trials:
        for q in trial.questions:
            participant.post("/api/answers", json={"trial_id": trial.id, "question": q, "value": 2,
                                                   "idempotency_key": f"drop-{trial.id}-{q}"}, headers={"X-CSRFToken": token})
    live = client.get(f"/api/studies/{study_id}/progress").json
    assert live["dropped_out"] == 1 and live["dropped_out_codes"] == ["C"] and live["answers"]["A"] == 4
    picture = client.get(f"/researcher/studies/{study_id}/gaitweb.png")
    assert picture.status_code == 200 and picture.data[:8] == b"\x89PNG\r\n\x1a\n"
    assert 'id="gaitweb-picture"' in client.get(f"/researcher/studies/{study_id}").text
