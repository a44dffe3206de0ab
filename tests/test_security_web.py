"""Hostile input to the web app, one test per rule (each listed by ``make reliability``): path traversal in
video and static URLs and in uploaded file names, HTML/JS in participant codes, study texts and file names
(escaped everywhere, no inline script, CSP forbids it), mislabelled uploads, answers and form values out of
range, of the wrong type or for another participant's trial (400 and nothing stored), IDOR on trials; and
the attack tools, offline on 127.0.0.1: sqlmap, and wapiti logged out, as a participant and as a researcher
(tests/scan_support.py)."""

from __future__ import annotations

import io
import json
import re
import shutil
import subprocess
import sys
import threading
from html.parser import HTMLParser
from pathlib import Path

import pytest
import scan_support
from flask import redirect, request
from markupsafe import Markup
from sqlalchemy import event, func, select
from study_support import build_study, csrf_of, enter, make_config, stored_answers, trial_of
from werkzeug.serving import make_server

from study import create_app, db, operations, security
from study.models import Participant, Study

XSS = '<script>alert("gw")</script><img src=x onerror=alert(1)>'
TRAVERSALS = ("../../../../etc/passwd", "..%2f..%2f..%2fetc%2fpasswd", "%2e%2e/%2e%2e/%2e%2e/etc/passwd",
              "%2e%2e%2f%2e%2e%2fetc%2fpasswd", "....//....//etc/passwd", "%252e%252e%252fetc%252fpasswd",
              "..\\..\\..\\etc\\passwd", "/etc/passwd", "%00../../etc/passwd")


@pytest.fixture
def links(app):
    return build_study(app, [("A", "female"), ("B", "female"), ("C", "female")], n_2afc_pairs=1)[1]


def url(app, endpoint: str, **values) -> str:
    with app.test_request_context():
        from flask import url_for

        return url_for(endpoint, **values)


def researcher(app):
    client = app.test_client()
    with app.app_context():
        operations.create_admin(db.session(), "mallory-check", "a long enough password")
    login = url(app, "researcher.login")
    token = csrf_of(client.get(login).text)
    assert client.post(login, data={"username": "mallory-check", "password": "a long enough password",
                                    "csrf_token": token}).status_code == 302
    return client


def one_participant_study(app, name: str, code: str) -> tuple[int, int]:
    """A study with one male participant and no walk yet: (participant id, study id)."""
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": name})
        operations.import_participants(s, study, f"code,gender\n{code},male\n", "p.csv")
        return study.participants[0].id, study.id


class _ScriptFinder(HTMLParser):
    """Collects what would run as inline script: <script> without src, on* handlers, javascript: URLs."""

    def __init__(self):
        super().__init__()
        self.found: list[str] = []

    def handle_starttag(self, tag: str, attrs: list) -> None:
        names = dict(attrs)
        if tag == "script" and not names.get("src"):
            self.found.append("inline <script>")
        self.found += [f"{tag} {name}=" for name, _ in attrs if name.startswith("on")]
        self.found += [f"{tag} {name}=javascript:" for name, value in attrs
                       if (value or "").strip().lower().startswith("javascript:")]


def no_inline_script(html: str) -> None:
    """Pages load scripts from files only (the CSP would block anything else; here the markup is checked)."""
    finder = _ScriptFinder()
    finder.feed(html)
    assert finder.found == []


def test_path_traversal_in_video_and_static_urls(app, links):
    client = app.test_client()
    enter(client, links["A"])
    for attack in TRAVERSALS:
        for prefix in ("/p/video/", "/static/", "/p/"):
            response = client.get(prefix + attack, follow_redirects=True)  # /static//etc → /static/etc
            assert response.status_code in (400, 404), (prefix, attack, response.status_code)
            assert b"root:" not in response.data and b"import" not in response.data


def test_path_traversal_in_uploaded_file_names_stays_in_the_data_folder(app, links, tmp_path, shared_data):
    client = researcher(app)
    person_id, study_id = one_participant_study(app, "uploads", "W1")
    page = url(app, "researcher.study_page", study_id=study_id)
    walk = (shared_data / "mocap/cmu_mb_bvh_01-09/07_01.bvh").read_bytes()
    response = client.post(url(app, "researcher.upload_walk", study_id=study_id, participant_id=person_id),
                           data={"csrf_token": csrf_of(client.get(page).text),
                                 "walk": (io.BytesIO(walk), "../../../../../tmp/gaitweb-escape.bvh")},
                           content_type="multipart/form-data")
    assert response.status_code == 200
    assert not Path("/tmp/gaitweb-escape.bvh").exists()
    with app.app_context():
        stored = Path(db.session().get(Participant, person_id).walk_path).resolve()
    assert stored.is_relative_to(Path(app.config["DATA_DIR"]).resolve()) and ".." not in stored.parts
    with app.app_context(), pytest.raises(operations.ParticipantImportError, match="glb"):
        operations.import_participants(db.session(), db.session().get(Study, study_id),
                                       "code,gender,glb\nW2,male,../../../../etc/passwd\n", "p.csv")


def test_html_in_codes_study_texts_and_file_names_is_escaped_everywhere(app, tmp_path):
    client = researcher(app)
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": f"Study {XSS}", "consent_text": f"Consent {XSS}",
                                            "instructions_text": f"Watch {XSS}"})
        operations.import_participants(s, study, f'code,gender\n"{XSS}",female\nB2,female\n', "p.csv")
        study_id = study.id
        token_url = operations.issue_invitations(s, study, "")[0]["url"]
    page = client.get(url(app, "researcher.study_page", study_id=study_id))
    bad_csv = client.post(url(app, "researcher.import_participants", study_id=study_id),
                          data={"csrf_token": csrf_of(page.text),
                                "csv": (io.BytesIO(b"code,gender\nX,unknown\n"), f"{XSS}.csv")},
                          content_type="multipart/form-data")
    dashboard = client.get(url(app, "researcher.dashboard"))
    participant = app.test_client()
    consent = participant.get(token_url, follow_redirects=True)
    pages = {"study page": page, "import error": bad_csv, "dashboard": dashboard, "consent": consent}
    assert bad_csv.status_code == 400
    for name, response in pages.items():
        html = response.text
        assert "<script>alert" not in html and "<img src=x" not in html, name
        no_inline_script(html)
    assert "&lt;script&gt;alert(" in page.text and "&lt;script&gt;alert(" in consent.text
    assert "&lt;script&gt;alert(" in bad_csv.text  # the file name, escaped


def test_csp_forbids_inline_script_on_every_kind_of_response(app, links):
    client = app.test_client()
    enter(client, links["A"])
    answers = client.post("/api/answers", json={})  # no CSRF token: an API error
    responses = {"trial": client.get("/p/trial"), "api error": answers, "not found": client.get("/p/nothing-here"),
                 "login": app.test_client().get(url(app, "researcher.login"))}
    for name, response in responses.items():
        policy = response.headers.get("Content-Security-Policy", "")
        script_src = re.search(r"script-src ([^;]*)", policy) or re.search(r"default-src ([^;]*)", policy)
        assert script_src and script_src.group(1).split() == ["'self'"], (name, policy)
        assert "frame-ancestors 'none'" in policy and "object-src 'none'" in policy, name
        if response.mimetype == "text/html":
            no_inline_script(response.text)


def test_mislabelled_upload_is_refused_with_a_clear_error(app, tmp_path):
    client = researcher(app)
    person_id, study_id = one_participant_study(app, "labels", "M1")
    png = b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8
    page = url(app, "researcher.study_page", study_id=study_id)
    for name in ("walk.bvh", "walk.csv", "walk.amc", "walk.json"):
        response = client.post(url(app, "researcher.upload_walk", study_id=study_id, participant_id=person_id),
                               data={"csrf_token": csrf_of(client.get(page).text), "walk": (io.BytesIO(png), name)},
                               content_type="multipart/form-data")
        assert response.status_code == 400 and name in response.text, name
    csv_png = client.post(url(app, "researcher.import_participants", study_id=study_id),
                          data={"csrf_token": csrf_of(client.get(page).text), "csv": (io.BytesIO(png), "people.csv")},
                          content_type="multipart/form-data")
    assert csv_png.status_code == 400 and "people.csv" in csv_png.text
    with app.app_context():
        assert db.session().get(Participant, person_id).walk_path is None
        assert db.session().scalar(select(func.count()).select_from(Participant)) == 1


BAD_ANSWERS = [
    {"question": "q1", "value": 0}, {"question": "q1", "value": 8}, {"question": "q1", "value": -3},
    {"question": "q1", "value": "4"}, {"question": "q1", "value": 4.5}, {"question": "q1", "value": True},
    {"question": "q1", "value": None}, {"question": "q1", "value": [4]}, {"question": "q1", "value": 10**30},
    {"question": "q3", "value": 4}, {"question": None, "value": 4}, {"question": "q1", "value": 4, "trial_id": "1"},
    {"question": "q1", "value": 4, "trial_id": 10**12}, {"question": "q1", "value": 4, "trial_id": None},
    {"question": "q1", "value": 4, "idempotency_key": "short"}, {"question": "q1", "value": 4, "idempotency_key": 12345678},
    {"question": "q1", "value": 4, "idempotency_key": "<script>x</script>"},
    {"question": "q1", "value": 4, "response_time_ms": -1}, {"question": "q1", "value": 4, "response_time_ms": "fast"},
]


def test_answers_out_of_range_of_wrong_type_or_for_others_trials_store_nothing(app, links):
    client = app.test_client()
    token = enter(client, links["A"])
    mine, theirs = trial_of(app, "A"), trial_of(app, "B")
    for bad in BAD_ANSWERS:
        body = {"trial_id": mine.id, "idempotency_key": "valid-key-123", **bad}
        response = client.post("/api/answers", json=body, headers={"X-CSRFToken": token})
        assert response.status_code == 400, bad
        assert response.is_json and response.json["message"], bad
    for body in ([1, 2], "text", 42):
        assert client.post("/api/answers", json=body, headers={"X-CSRFToken": token}).status_code == 400
    idor = client.post("/api/answers", json={"trial_id": theirs.id, "question": "q1", "value": 4,
                                             "idempotency_key": "idor-attempt"}, headers={"X-CSRFToken": token})
    assert idor.status_code == 400
    assert client.post("/api/events", json={"trial_id": theirs.id, "event": "played"},
                       headers={"X-CSRFToken": token}).status_code == 400
    assert stored_answers(app) == 0


def test_demographics_out_of_range_or_wrong_type_store_nothing(app, links):
    client = app.test_client()
    page = client.get(links["A"].replace("http://localhost", ""), follow_redirects=True)
    token = csrf_of(page.text)
    client.post("/p/consent", data={"consent": "agree", "csrf_token": token})
    for form in ({"gender": "female", "age": "abc"}, {"gender": "female", "age": "-5"}, {"gender": "female", "age": "999"},
                 {"gender": XSS, "age": "30"}, {"gender": "female", "age": "3.5"}, {"gender": "female", "age": "1e2"}):
        response = client.post("/p/demographics", data={**form, "csrf_token": token})
        assert response.status_code == 400, form
        no_inline_script(response.text)
    with app.app_context():
        person = db.session().scalar(select(Participant).where(Participant.code == "A"))
        assert person.reported_gender is None and person.reported_age is None


def test_a_consent_other_than_agree_or_decline_stores_nothing(app, links):
    """What wapiti cannot scan (its first submission answers the consent step): hostile consent values are
    refused and the participant can still answer."""
    client = app.test_client()
    token = csrf_of(client.get(links["A"].replace("http://localhost", ""), follow_redirects=True).text)
    for value in (XSS, "agree' OR '1'='1", "../../etc/passwd", "agree\r\nSet-Cookie: x=1", ""):
        response = client.post("/p/consent", data={"consent": value, "csrf_token": token})
        assert response.status_code == 400 and "<script>alert" not in response.text, value
        no_inline_script(response.text)
    with app.app_context():
        assert db.session().scalar(select(Participant).where(Participant.code == "A")).consent is None
    assert client.post("/p/consent", data={"consent": "agree", "csrf_token": token}).status_code == 302


def test_trials_and_videos_of_others_are_404(app, links):
    client = app.test_client()
    enter(client, links["A"])
    theirs = trial_of(app, "B")
    assert client.get(f"/p/video/{theirs.id}").status_code == 404
    assert client.get("/p/trial?position=9999").status_code == 404
    assert client.get("/p/trial?position=-1").status_code == 404
    assert app.test_client().get("/p/trial").status_code == 404  # no session


HUGE_IDS = (2**63, 2**64, 10**30)


def test_ids_too_large_for_the_database_are_404_not_500(app, links):
    client = researcher(app)
    enter(client, links["A"])  # a participant session in the same client, so participant routes get that far
    token = csrf_of(client.get("/p/trial").text)
    for rule in app.url_map.iter_rules():
        ids = [name for name in rule.arguments if name.endswith("_id")]
        if not ids:
            continue
        for huge in HUGE_IDS:
            path = rule.build({name: huge if name in ids else "csv" if name == "fmt" else "prolific"
                               for name in rule.arguments})[1]
            for method in sorted(rule.methods & {"GET", "POST"}):
                response = client.open(path, method=method, data={"csrf_token": token})
                assert response.status_code == 404, (method, path, response.status_code)
    for url in ("/api/answers", "/api/events"):
        for huge in HUGE_IDS:
            body = {"trial_id": huge, "question": "q1", "value": 4, "idempotency_key": "huge-id-key", "event": "play"}
            response = client.post(url, json=body, headers={"X-CSRFToken": token})
            assert response.status_code == 400 and response.is_json, (url, huge)
    assert stored_answers(app) == 0


def test_deeply_nested_json_is_a_400(app, links):
    client = app.test_client()
    token = enter(client, links["A"])
    for depth in (1500, 1800):  # a few kB: within the API's body limit
        for path in ("/api/answers", "/api/events", "/api/finish"):
            response = client.post(path, data="[" * depth + "]" * depth, content_type="application/json",
                                   headers={"X-CSRFToken": token})
            assert response.status_code == 400 and response.is_json, (path, depth)


def test_a_walk_with_an_absurd_frame_time_is_refused_with_its_reason(app, links, shared_data):
    client = researcher(app)
    person_id, study_id = one_participant_study(app, "frame times", "F1")
    walk = (shared_data / "mocap/cmu_mb_bvh_01-09/07_01.bvh").read_text()
    frame_time = re.search(r"Frame Time:\s*(\S+)", walk).group(1)
    page = url(app, "researcher.study_page", study_id=study_id)
    for absurd in ("1e-300", "1e300"):
        upload = walk.replace(f"Frame Time: {frame_time}", f"Frame Time: {absurd}", 1)
        assert absurd in upload
        response = client.post(url(app, "researcher.upload_walk", study_id=study_id, participant_id=person_id),
                               data={"csrf_token": csrf_of(client.get(page).text),
                                     "walk": (io.BytesIO(upload.encode()), "walk.bvh")},
                               content_type="multipart/form-data")
        assert response.status_code == 400 and "Frame Time" in response.text, absurd
    with app.app_context():
        assert db.session().get(Participant, person_id).walk_path is None


def test_the_api_takes_only_small_bodies(app, links):
    client = app.test_client()
    token = enter(client, links["A"])
    pair = trial_of(app, "A")
    padded = {"trial_id": pair.id, "question": "q1", "value": 4, "idempotency_key": "padded-answer", "pad": "x" * 64_000}
    assert client.post("/api/answers", json=padded, headers={"X-CSRFToken": token}).status_code == 413
    form = client.post("/api/events", data={"csrf_token": token, "pad": "x" * 64_000})
    assert form.status_code == 413
    assert stored_answers(app) == 0
    small = {**padded, "pad": "x" * 100}
    assert client.post("/api/answers", json=small, headers={"X-CSRFToken": token}).status_code == 200


def test_an_import_error_page_stays_small(app):
    client = researcher(app)
    with app.app_context():
        study_id = operations.create_study(db.session(), {"name": "big header"}).id
    page = url(app, "researcher.study_page", study_id=study_id)
    header = "code,gender," + ",".join(f"bad{n}" for n in range(20_000))  # ~130 kB of unknown columns
    response = client.post(url(app, "researcher.import_participants", study_id=study_id),
                           data={"csrf_token": csrf_of(client.get(page).text),
                                 "csv": (io.BytesIO((header + "\nP1,female\n").encode()), "people.csv")},
                           content_type="multipart/form-data")
    assert response.status_code == 400 and "unknown column" in response.text
    assert len(response.data) < 60_000 and "more" in response.text


def test_the_dashboard_counts_participants_without_loading_them(app):
    client = researcher(app)
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": "crowd"})
        operations.import_participants(s, study, "code,gender\n" + "".join(f"P{n},female\n" for n in range(40)), "p.csv")
    loaded = []

    def count(target, _context) -> None:
        loaded.append(target)

    event.listen(Participant, "load", count)
    try:
        page = client.get(url(app, "researcher.dashboard"))
    finally:
        event.remove(Participant, "load", count)
    assert "crowd</a>\n    (40 participants)" in page.text
    assert loaded == []


SQLMAP = shutil.which("sqlmap") or str(Path(sys.executable).with_name("sqlmap"))


@pytest.mark.slow
def test_sqlmap_finds_no_injection_in_login_entry_urls_and_the_api(tmp_path):
    """sqlmap (offline, against this app on 127.0.0.1) on the login form, the invitation and platform entry
    URLs and the answer and event APIs: boolean, error and UNION techniques at level 1. Its tamper script
    gives each request a random X-Forwarded-For, which the app honours here (``PROXY_FIX_X_FOR``), so the
    login limiter does not turn the scan into 429s."""
    if not Path(SQLMAP).is_file():
        pytest.skip("sqlmap is not installed (pip install sqlmap)")
    app = create_app(make_config(tmp_path, PROXY_FIX_X_FOR=1))
    _, links = build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=1)
    client = app.test_client()
    token = enter(client, links["A"])  # a participant who watched every video, for the API scans
    cookie = f"session={client.get_cookie('session').value}"
    pair = trial_of(app, "A")
    server = make_server("127.0.0.1", 0, app, threaded=True)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    base = f"http://127.0.0.1:{server.server_port}"
    answer = json.dumps({"trial_id": pair.id, "question": "q1", "value": 4, "idempotency_key": "sqlmap-key-1"})
    scans = {
        "login": ["-u", f"{base}/researcher/login", "--data", "username=alice&password=x&csrf_token=t",
                  "--csrf-token=csrf_token", f"--csrf-url={base}/researcher/login", "-p", "username,password"],
        "invitation": ["-u", f"{base}/p/{'x' * 31}*"],
        "platform": ["-u", f"{base}/p/enter/1/prolific?PROLIFIC_PID=PID-B&STUDY_ID=s&SESSION_ID=x"],
        "answers": ["-u", f"{base}/api/answers", "--data", answer, "--cookie", cookie,
                    "--headers", f"X-CSRFToken: {token}\nContent-Type: application/json"],
        "events": ["-u", f"{base}/api/events", "--data", json.dumps({"trial_id": pair.id, "event": "replay"}),
                   "--cookie", cookie, "--headers", f"X-CSRFToken: {token}\nContent-Type: application/json"],
    }
    try:
        for name, target in scans.items():
            run = subprocess.run([sys.executable, SQLMAP, "--batch", *target, "--technique=BEU", "--level=1", "--risk=1",
                                  "--tamper=xforwardedfor", "--ignore-code=400,401,404,409,429", "--skip-waf",
                                  "--flush-session", "--disable-coloring", "--output-dir", str(tmp_path / "sqlmap")],
                                 capture_output=True, text=True, timeout=300)
            assert run.returncode == 0, (name, run.stdout[-2000:])
            assert "do not appear to be injectable" in run.stdout or "not injectable" in run.stdout, (name, run.stdout[-2000:])
            assert "is vulnerable" not in run.stdout and "appears to be injectable" not in run.stdout.replace(
                "do not appear to be injectable", ""), (name, run.stdout[-3000:])
    finally:
        server.shutdown()
    assert stored_answers(app) <= 1  # at most the scanner's one honest answer


def _session_cookie(client) -> str:
    return f"session={client.get_cookie('session').value}"


def _wapiti_researcher(app, study_id: int, links: dict, base: str) -> dict:
    """Logged in as a researcher: the session cookie of a login through the form (same address and browser
    name as the scanner, which Flask-Login's strong session protection checks); the logout is left out."""
    client = app.test_client()
    client.environ_base["HTTP_USER_AGENT"] = SCANNER_AGENT
    with app.app_context():
        operations.create_admin(db.session(), "wapiti-check", "a long enough password")
    login = url(app, "researcher.login")
    assert client.post(login, data={"username": "wapiti-check", "password": "a long enough password",
                                    "csrf_token": csrf_of(client.get(login).text)}).status_code == 302
    return {"start": f"{base}/researcher/", "cookie": _session_cookie(client), "user_agent": SCANNER_AGENT,
            "excludes": (f"{base}{url(app, 'researcher.logout')}",), "must_attack": f"GET {base}/researcher/studies/{study_id}"}


def _wapiti_participant(app, study_id: int, links: dict, base: str) -> dict:
    """A participant who followed their invitation link (token URL) and consented: the scan starts from the
    link with their session, so the demographics form (which shows its values back on an error) is
    attacked; the withdrawal is left out (it would end the session). The consent form is not scanned: its
    one field takes two values, and the first answer (wapiti's own submission) ends that step."""
    client = app.test_client()
    page = client.get(links["B"].replace("http://localhost", ""), follow_redirects=True)
    client.post("/p/consent", data={"consent": "agree", "csrf_token": csrf_of(page.text)})
    return {"start": f"{base}/p/", "starts": (links["B"].replace("http://localhost", base),),
            "cookie": _session_cookie(client), "excludes": (f"{base}/p/withdraw",),
            "must_attack": f"POST {base}/p/demographics"}


def _wapiti_logged_out(app, study_id: int, links: dict, base: str) -> dict:
    """No account and no invitation: the login form (with the session a browser gets from the login page,
    whose CSRF token the form carries), an unknown invitation token and a recruitment-platform entry URL
    with an unknown id."""
    client = app.test_client()
    client.get(url(app, "researcher.login"))
    platform = f"{base}/p/enter/{study_id}/prolific?PROLIFIC_PID=nobody&STUDY_ID=s1&SESSION_ID=x1"
    return {"start": f"{base}/", "starts": (f"{base}/p/{'x' * 32}", platform), "cookie": _session_cookie(client),
            "must_attack": f"POST {base}/researcher/login"}


SCANNER_AGENT = "gaitweb-wapiti-check"


def needs_wapiti() -> None:
    if not Path(scan_support.WAPITI).is_file():
        pytest.skip("wapiti is not installed (make reliability installs it into .venv-wapiti)")
WAPITI_ROLES = {"logged out": _wapiti_logged_out, "participant": _wapiti_participant, "researcher": _wapiti_researcher}


@pytest.mark.slow
@pytest.mark.parametrize("role", list(WAPITI_ROLES))
def test_wapiti_finds_no_vulnerability(role, tmp_path, monkeypatch):
    """wapiti (offline, against this app on 127.0.0.1) crawls what ``role`` can reach and attacks every URL
    and form found for SQL injection, reflected and stored XSS, path traversal, open redirect and CRLF
    injection, each module bounded in time; any vulnerability, or an internal server error (wapiti's
    anomaly), fails. The login budget is widened for the scan (the limiter has its own tests), so the
    attacks on the login form reach the login code instead of a 429."""
    needs_wapiti()
    monkeypatch.setattr(security, "LOGIN_FREE_FAILURES", 10**6)
    app = create_app(make_config(tmp_path))
    study_id, links = build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=1)
    with scan_support.served(app) as target:
        scan = WAPITI_ROLES[role](app, study_id, links, target.base)
        must_attack = scan.pop("must_attack")
        found = scan_support.wapiti_scan(role.replace(" ", "-"), target, **scan,
                                         reports=scan_support.reports_folder(tmp_path))
    assert found["returncode"] == 0, found["output_tail"]
    assert found["modules_run"] == list(scan_support.WAPITI_MODULES), found["output_tail"]
    assert must_attack in found["attacked"], found["attacked"]  # the role's own pages were reached
    assert found["vulnerabilities"] == {} and found["anomalies"] == {}, found["report"]


@pytest.mark.slow
def test_the_wapiti_scan_fails_on_a_planted_reflected_xss_and_open_redirect(tmp_path):
    """The harness can fail: a page added to the app that echoes a parameter unescaped and redirects to
    any URL is reported (so a clean report of the real app means something)."""
    needs_wapiti()
    app = create_app(make_config(tmp_path))

    @app.get("/planted")
    def planted():
        if request.args.get("to"):
            return redirect(request.args["to"])
        return Markup(f"<p>Hello {request.args.get('name', '')}</p><a href='/planted?to=/'>home</a>")

    with scan_support.served(app) as target:
        found = scan_support.wapiti_scan("planted", target, f"{target.base}/planted?name=bob", reports=tmp_path,
                                         modules=("xss", "redirect"))
    assert {"Reflected Cross Site Scripting", "Open Redirect"} <= set(found["vulnerabilities"]), found["output_tail"]
