"""The database layer on SQLite and on a real PostgreSQL server started by the test session: Alembic
migrations match the models, the uniqueness that makes saves idempotent holds, concurrent retries of one
answer leave one row, and the export reads back exactly what was saved."""

from __future__ import annotations

import threading
import uuid

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import create_engine, func, inspect, select
from sqlalchemy.exc import IntegrityError
from study_support import build_study, create_database, enter, make_config, postgres_server

from study import create_app, db, exports
from study.models import Base, Participant, Response, Study, Trial


@pytest.fixture(scope="session")
def pg_template():
    with postgres_server() as template:
        yield template


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def database_url(request, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'study.sqlite3'}"
    return create_database(request.getfixturevalue("pg_template"), f"t_{uuid.uuid4().hex[:12]}")


@pytest.fixture
def app(tmp_path, database_url):
    return create_app(make_config(tmp_path, database_url))


def test_migrations_create_exactly_the_models_schema(app, database_url):
    engine = create_engine(database_url)
    with engine.connect() as connection:
        diff = compare_metadata(MigrationContext.configure(connection), Base.metadata)
        tables = set(inspect(connection).get_table_names())
    engine.dispose()
    assert diff == []
    assert {"studies", "participants", "trials", "responses", "response_audit", "jobs"} <= tables


def test_sqlite_runs_in_wal_mode(tmp_path):
    app = create_app(make_config(tmp_path))
    with app.app_context():
        connection = db.session().connection()
        assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert connection.exec_driver_sql("PRAGMA busy_timeout").scalar() >= 5000
        assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1


def test_one_row_per_participant_trial_question(app):
    build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=0)
    with app.app_context():
        s = db.session()
        trial = s.scalar(select(Trial))
        s.add(Response(participant_id=trial.participant_id, trial_id=trial.id, question="q1", value=3,
                       idempotency_key="k1"))
        s.commit()
        s.add(Response(participant_id=trial.participant_id, trial_id=trial.id, question="q1", value=4,
                       idempotency_key="k2"))
        with pytest.raises(IntegrityError):
            s.commit()


def test_concurrent_retries_leave_one_row(app):
    _, links = build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=0)
    client = app.test_client()
    token = enter(client, links["A"])
    with app.app_context():
        trial = db.session().scalar(select(Trial).join(Participant, Trial.participant_id == Participant.id)
                                    .where(Participant.code == "A"))
    cookie = client.get_cookie("session").value
    statuses = []

    def post(n: int) -> None:
        worker = app.test_client()
        worker.set_cookie("session", cookie)
        response = worker.post("/api/answers", json={"trial_id": trial.id, "question": "q2", "value": 5,
                                                     "idempotency_key": f"race-{n % 2}-key"},
                               headers={"X-CSRFToken": token})
        statuses.append(response.status_code)

    threads = [threading.Thread(target=post, args=(n,)) for n in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert statuses == [200] * 8
    with app.app_context():
        assert db.session().scalar(select(func.count()).select_from(Response)) == 1


def test_export_holds_exactly_the_saved_answers_recoded(app):
    _, links = build_study(app, [("A", "female"), ("B", "female"), ("C", "female")], n_2afc_pairs=1)
    client = app.test_client()
    token = enter(client, links["A"])
    with app.app_context():
        trials = db.session().scalar(select(Participant).where(Participant.code == "A")).trials
    given = {}
    for trial in trials:
        for q in trial.questions:
            value = 1 if q == "choice" else (2 if q == "q1" else 6)
            saved = client.post("/api/answers", json={"trial_id": trial.id, "question": q, "value": value,
                                              "idempotency_key": f"export-{trial.id}-{q}", "response_time_ms": 2500},
                                headers={"X-CSRFToken": token})
            assert saved.status_code == 200, saved.json
            given[(trial.position, q)] = (value, trial.own_side)
    with app.app_context():
        s = db.session()
        tidy = exports.tidy_responses(s, s.scalar(select(Study)))
    assert len(tidy) == len(given) == 1 + 2 * 2
    for row in tidy.itertuples():
        value, side = given[(row.position, row.question.lower())]
        assert row.response == value and row.own_side == side and row.response_time_s == 2.5
        if row.question in ("Q1", "Q2"):
            assert row.recoded == (value if side == "left" else 8 - value)
        if row.question == "Q2":
            assert row.label == (1 if row.recoded <= 3 else -1)
        if row.question == "choice":
            assert row.chose_own == (side == "left")
