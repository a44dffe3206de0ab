"""The participant's path through the survey with Flask's test client: link → consent → demographics →
instructions → trials → completion; idempotent saves, audit of changes, resume, decline, withdrawal."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from sqlalchemy import func, select
from study_support import build_study, csrf_of, enter, make_config, watched

from study import create_app, db, exports, jobs
from study.models import Participant, Response, ResponseAudit, Study, Trial


@pytest.fixture
def app(tmp_path):
    return create_app(make_config(tmp_path))


@pytest.fixture
def study(app):
    return build_study(app, [("A", "female"), ("B", "female"), ("C", "female")], n_2afc_pairs=2,
                       completion_code="DONE-123", completion_url="https://app.prolific.com/submissions/complete?cc={code}")


def trials_of(app, code: str) -> list[Trial]:
    with app.app_context():
        person = db.session().scalar(select(Participant).where(Participant.code == code))
        return list(person.trials)


def answer(client, token: str, trial: Trial, question: str, value: int, key: str):
    return client.post("/api/answers", json={"trial_id": trial.id, "question": question, "value": value,
                                             "idempotency_key": key, "response_time_ms": 1500},
                       headers={"X-CSRFToken": token})


def count(app, table) -> int:
    with app.app_context():
        return db.session().scalar(select(func.count()).select_from(table))


def test_link_is_exchanged_for_a_session_and_a_clean_url(app, study):
    _, links = study
    client = app.test_client()
    response = client.get(links["A"].replace("http://localhost", ""))
    assert response.status_code == 302 and response.headers["Location"] == "/p/"
    assert "session=" in response.headers["Set-Cookie"]
    assert client.get("/p/").headers["Location"] == "/p/consent"


def test_full_path_to_completion(app, study):
    _, links = study
    client = app.test_client()
    token = enter(client, links["A"])
    trials = trials_of(app, "A")
    assert [t.kind for t in trials].count("2afc") == 2 and len(trials) == 4
    early = client.post("/api/finish", headers={"X-CSRFToken": token})
    assert early.status_code == 400 and "missing" in early.json["message"]
    assert client.get("/p/complete").headers["Location"] == "/p/trial"
    for n, trial in enumerate(trials):
        page = client.get("/p/trial")
        assert f"Video {n + 1} of 4" in page.text and f'data-trial-id="{trial.id}"' in page.text
        for question in trial.questions:
            value = 2 if question == "choice" else 6
            assert answer(client, token, trial, question, value, f"key-{trial.id}-{question}").status_code == 200
    assert "All 4 videos answered" in client.get("/p/trial").text
    done = client.post("/api/finish", headers={"X-CSRFToken": token})
    assert done.json == {"finished": True, "completion_code": "DONE-123",
                         "redirect": "https://app.prolific.com/submissions/complete?cc=DONE-123"}
    assert "DONE-123" in client.get("/p/complete").text
    assert count(app, Response) == 2 + 2 * 2


def test_double_submit_and_retries_never_duplicate_and_changes_are_audited(app, study):
    _, links = study
    client = app.test_client()
    token = enter(client, links["B"])
    pair = next(t for t in trials_of(app, "B") if t.kind == "pair")
    for _ in range(3):  # retries of one answer carry the same key
        assert answer(client, token, pair, "q1", 3, "same-key-1").status_code == 200
    assert count(app, Response) == 1 and count(app, ResponseAudit) == 0
    assert answer(client, token, pair, "q1", 5, "second-key").json["value"] == 5  # changed on going back
    assert answer(client, token, pair, "q1", 5, "second-key").status_code == 200
    with app.app_context():
        s = db.session()
        assert s.scalar(select(Response.value)) == 5
        audit = s.scalars(select(ResponseAudit)).all()
        assert [(a.old_value, a.new_value, a.question) for a in audit] == [(3, 5, "q1")]


def test_resume_exactly_where_stopped_from_another_device(app, study):
    _, links = study
    first = app.test_client()
    token = enter(first, links["C"])
    trials = trials_of(app, "C")
    for trial, question, value in ((trials[0], "choice", 1), (trials[1], "choice", 2), (trials[2], "q1", 4)):
        assert answer(first, token, trial, question, value, f"resume-{trial.id}").status_code == 200
    other_device = app.test_client()
    page = other_device.get(links["C"].replace("http://localhost", ""), follow_redirects=True)
    assert f'data-trial-id="{trials[2].id}"' in page.text
    assert 'name="q1" value="4" checked' in page.text  # the saved answer is shown again
    back = other_device.get("/p/trial?position=0")
    assert f'data-trial-id="{trials[0].id}"' in back.text
    skip_ahead = other_device.get("/p/trial?position=3")
    assert f'data-trial-id="{trials[2].id}"' in skip_ahead.text
    assert other_device.get("/p/trial?position=99").status_code == 404


def test_declining_consent_stores_only_the_refusal(app, study):
    _, links = study
    client = app.test_client()
    page = client.get(links["A"].replace("http://localhost", ""), follow_redirects=True)
    response = client.post("/p/consent", data={"consent": "decline", "csrf_token": csrf_of(page.text)})
    assert "chose not to take part" in response.text
    with app.app_context():
        person = db.session().scalar(select(Participant).where(Participant.code == "A"))
        assert person.consent is False and person.reported_gender is None and person.reported_age is None
    assert client.get("/p/").status_code == 404  # the session is gone
    assert client.get(links["A"].replace("http://localhost", "")).status_code == 404


def test_demographics_are_validated(app, study):
    _, links = study
    client = app.test_client()
    token = csrf_of(client.get(links["A"].replace("http://localhost", ""), follow_redirects=True).text)
    client.post("/p/consent", data={"consent": "agree", "csrf_token": token})
    bad = client.post("/p/demographics", data={"gender": "robot", "age": "7", "csrf_token": token})
    assert bad.status_code == 400 and "choose one of the options" in bad.text and "18 to 120" in bad.text
    with app.app_context():
        assert db.session().scalar(select(Participant.reported_age).where(Participant.code == "A")) is None


def test_withdrawal_needs_confirmation(app, study):
    _, links = study
    client = app.test_client()
    token = enter(client, links["A"])
    trial_page = client.get("/p/trial").text
    assert 'action="/p/withdraw"' not in trial_page and 'href="/p/withdraw"' in trial_page  # a link, not a button
    confirm = client.get("/p/withdraw")
    assert confirm.status_code == 200 and 'name="confirm" value="yes"' in confirm.text
    unconfirmed = client.post("/p/withdraw", data={"csrf_token": token})
    assert unconfirmed.status_code == 400 and "Withdraw from the study?" in unconfirmed.text
    with app.app_context():
        assert db.session().scalar(select(Participant.withdrawn_at).where(Participant.code == "A")) is None
    assert client.post("/p/withdraw", data={"csrf_token": token, "confirm": "yes"}).status_code == 200
    with app.app_context():
        assert db.session().scalar(select(Participant.withdrawn_at).where(Participant.code == "A")) is not None


def test_withdrawal_deletes_own_data_and_keeps_others_answers_about_the_gait_marked(app, study):
    study_id, links = study
    a, b = app.test_client(), app.test_client()
    token_a, token_b = enter(a, links["A"]), enter(b, links["B"])
    for trial in trials_of(app, "A"):
        for q in trial.questions:
            assert answer(a, token_a, trial, q, 2 if q == "choice" else 3, f"withdraw-{trial.id}-{q}").status_code == 200
    with app.app_context():
        ids = dict(db.session().execute(select(Participant.code, Participant.id)).all())
    b_about_a = next(t for t in trials_of(app, "B") if t.kind == "pair" and t.other_id == ids["A"])
    b_about_c = next(t for t in trials_of(app, "B") if t.kind == "pair" and t.other_id == ids["C"])
    c_about_a = next(t for t in trials_of(app, "C") if t.kind == "pair" and t.other_id == ids["A"])
    assert answer(b, token_b, b_about_a, "q2", 6, "b-about-a").status_code == 200
    assert answer(b, token_b, b_about_c, "q2", 6, "b-about-c").status_code == 200
    assert count(app, Response) == 2 + 2 * 2 + 2
    with app.app_context():
        a_walk = db.session().scalar(select(Participant.walk_path).where(Participant.code == "A"))
        a_videos = {t.video_key for t in trials_of(app, "A")} | {b_about_a.video_key}
    assert a.post("/p/withdraw", data={"csrf_token": token_a, "confirm": "yes"}).status_code == 200
    assert c_about_a.id not in {t.id for t in trials_of(app, "C")}  # C, who had not answered it, is not asked
    assert not any(jobs.video_path(app, key).exists() for key in a_videos) and not Path(a_walk).exists()
    assert all(jobs.video_path(app, t.video_key).exists() for t in trials_of(app, "B") if t.video_key)
    with app.app_context():
        s = db.session()
        left = s.execute(select(Response.participant_id, Response.trial_id)).all()
        person = s.scalar(select(Participant).where(Participant.code == "A"))
        assert person.withdrawn_at is not None and person.token_hash is None
        default = exports.tidy_responses(s, s.get(Study, study_id))
        everything = exports.tidy_responses(s, s.get(Study, study_id), include_withdrawn=True)
        progress = exports.progress(s, s.get(Study, study_id))
    assert sorted(trial for _, trial in left) == sorted([b_about_a.id, b_about_c.id])  # B's answer about A kept
    assert set(default["reference"]) == {"C"} and not default["reference_withdrawn"].any()
    assert everything.loc[everything["reference"] == "A", "reference_withdrawn"].tolist() == [True]
    assert progress["answers_about_withdrawn"] == 1
    assert a.get("/p/").status_code == 404
    for trial in trials_of(app, "B"):  # B goes on and finishes; the trial about A asks nothing more
        for q in trial.questions:
            if trial.id not in (b_about_a.id, b_about_c.id):
                assert answer(b, token_b, trial, q, 2 if q == "choice" else 4, f"b-{trial.id}-{q}").status_code == 200
    assert answer(b, token_b, b_about_c, "q1", 4, "b-about-c-q1").status_code == 200
    assert b.post("/api/finish", headers={"X-CSRFToken": token_b}).status_code == 200


def test_playback_failures_are_kept_with_the_trial_data(app, study):
    study_id, links = study
    client = app.test_client()
    token = enter(client, links["A"])
    mine, theirs = trials_of(app, "A")[0], trials_of(app, "B")[0]
    for event in ("error", "replay", "error"):
        assert client.post("/api/events", json={"trial_id": mine.id, "event": event, "detail": "4"},
                           headers={"X-CSRFToken": token}).status_code == 200
    assert client.post("/api/events", json={"trial_id": theirs.id, "event": "error"},
                       headers={"X-CSRFToken": token}).status_code == 400
    assert client.post("/api/events", json={"trial_id": mine.id, "event": "hacked"},
                       headers={"X-CSRFToken": token}).status_code == 400
    assert answer(client, token, mine, "choice", 1, "after-errors").status_code == 200
    with app.app_context():
        s = db.session()
        tidy = exports.tidy_responses(s, s.get(Study, study_id))
    assert tidy.loc[tidy["position"] == 0, "playback_errors"].tolist() == [2]


def test_an_answer_before_the_video_played_through_is_refused(app, study):
    _, links = study
    client = app.test_client()
    token = enter(client, links["A"], watch=False)
    trial = trials_of(app, "A")[0]
    began = time.monotonic()
    early = answer(client, token, trial, "choice", 1, "too-early-1")  # the video paused at 0.05 s
    assert early.status_code == 409 and "watch the whole video" in early.json["message"]
    for event in ("play", "played"):  # "played" at once: less time passed than the 1 s video lasts
        client.post("/api/events", json={"trial_id": trial.id, "event": event}, headers={"X-CSRFToken": token})
    assert answer(client, token, trial, "choice", 1, "too-early-2").status_code == 409
    assert count(app, Response) == 0
    watched(client, token, trial.id, seconds=42)  # every start moved 42 s back, the first one included
    elapsed = time.monotonic() - began
    assert answer(client, token, trial, "choice", 1, "watched-key").status_code == 200
    with app.app_context():
        s = db.session()
        tidy = exports.tidy_responses(s, s.get(Study, study[0]))
    # the server's watch time is exported: first start to last play-through, 42 s plus the test's own time
    assert len(tidy) == 1 and 42 <= tidy["watched_s"].iloc[0] <= 42 + elapsed + 0.01


def test_the_trial_page_asks_the_studys_questions(app, study):
    _, links = study
    client = app.test_client()
    token = enter(client, links["A"])
    trials = trials_of(app, "A")
    assert "Which video shows a better depiction of yourself?" in client.get("/p/trial").text  # 2AFC first
    for trial in trials[:2]:
        assert answer(client, token, trial, "choice", 1, f"wording-{trial.id}").status_code == 200
    pair = client.get("/p/trial").text
    assert "Which video shows a better depiction of yourself?" in pair
    assert "Which video depicts your gait (walking style)?" in pair
    with app.app_context():
        s = db.session()
        s.get(Study, study[0]).question_q2 = "Whose walk is more like yours?"
        s.commit()
    assert "Whose walk is more like yours?" in client.get("/p/trial").text


def test_instructions_say_what_each_section_shows(app, study):
    _, links = study
    client = app.test_client()
    token = csrf_of(client.get(links["A"].replace("http://localhost", ""), follow_redirects=True).text)
    client.post("/p/consent", data={"consent": "agree", "csrf_token": token})
    client.post("/p/demographics", data={"gender": "female", "age": "30", "csrf_token": token})
    text = " ".join(client.get("/p/instructions").text.split())
    assert "with your appearance walking side by side" not in text  # not true of section 1
    assert "In the first 2 videos the two avatars walk the same way but may look different" in text
    assert "In the other 2 videos both avatars have your appearance but walk differently" in text


def test_stimuli_jobs_after_a_withdrawal_never_render_the_withdrawn_gait(app, study):
    study_id, links = study
    b = app.test_client()
    token_b = enter(b, links["B"])
    with app.app_context():
        a_id = db.session().scalar(select(Participant.id).where(Participant.code == "A"))
    b_about_a = next(t for t in trials_of(app, "B") if t.other_id == a_id)
    assert answer(b, token_b, b_about_a, "q1", 3, "b-about-a-q1").status_code == 200
    a = app.test_client()
    assert a.post("/p/withdraw", data={"csrf_token": enter(a, links["A"]), "confirm": "yes"}).status_code == 200
    with app.app_context():
        s = db.session()
        job = jobs.create_stimuli_job(s, s.get(Study, study_id))
    jobs.run(app, job.id)  # "Resume / re-check stimuli" after the withdrawal
    with app.app_context():
        job = db.session().get(jobs.Job, job.id)
        assert job.status == "done", job.message
        assert db.session().get(Trial, b_about_a.id).video_key is None  # A's gait stays deleted
