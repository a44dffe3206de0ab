"""The study's doorway to the other wings with real data: a trial rendered by the renderer from real
walks on the participant's avatar, and the "train model" action through the analysis wing."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import select
from study_support import build_study, csrf_of, fake_renderer, make_config

from renderer.avatar import AvatarAttributes, parse_colour
from study import create_app, db, operations, pipeline
from study.models import ModelCard, Participant, Response, Study, Trial

CMU = "mocap/cmu_mb_bvh_01-09"
WALKS = {"S02": "02_01.bvh", "S02b": "02_02.bvh", "S05": "05_01.bvh", "S06": "06_01.bvh", "S07": "07_01.bvh",
         "S07b": "07_02.bvh", "S07c": "07_04.bvh", "S08": "08_01.bvh", "S08b": "08_02.bvh"}


@pytest.mark.render
@pytest.mark.slow
def test_a_trial_is_rendered_from_real_walks_on_two_avatars(tmp_path, shared_data):
    walks = {"A": (str(shared_data / CMU / "05_01.bvh"), None), "B": (str(shared_data / CMU / "08_01.bvh"), None)}
    context = pipeline.RenderContext(walks=walks, avatars={"A": {"gender": "female", "height": 1.62}, "B": {}},
                                     cycles_per_clip=3)  # 05_01 has three cycles of its left foot
    out = tmp_path / "pair.mp4"
    pipeline.render_trial({"left": {"gait": "A", "avatar": "A", "clip": 0},
                           "right": {"gait": "A", "avatar": "generic", "clip": 0}, "owner": "A"}, out, context)
    probe = json.loads(subprocess.run(["ffprobe", "-v", "error", "-show_streams", "-of", "json", str(out)],
                                      capture_output=True, text=True, check=True).stdout)["streams"][0]
    assert probe["codec_name"] == "h264"
    assert (probe["width"], probe["height"]) == (2 * 960, 540)  # left | right, each sharp at ~2x its shown size
    assert 2.4 < float(probe["duration"]) < 6.0  # the study's three gait cycles of a real walk


def test_a_makehuman_participant_and_their_generic_avatar_are_both_makehuman_bodies(tmp_path, monkeypatch):
    from renderer import specs
    from renderer.gltf import SkinnedAvatar

    monkeypatch.setattr(specs, "BODY_CACHE", tmp_path)
    own = pipeline.check_avatar({"gender": "female", "height": 1.62, "body": "makehuman", "age": 41})
    plan = pipeline._TrialSources(pipeline.RenderContext(walks={}, avatars={"A": own, "B": {"height": 1.7}},
                                                         cycles_per_clip=2))
    mine, generic, capsule = plan.avatar("A"), plan.avatar("generic", owner="A"), plan.avatar("B")
    assert isinstance(mine, SkinnedAvatar) and mine.height == pytest.approx(1.62, abs=1e-5)
    assert isinstance(generic, SkinnedAvatar) and generic.height == pytest.approx(AvatarAttributes.height, abs=1e-5)
    assert not isinstance(capsule, SkinnedAvatar) and not isinstance(plan.avatar("generic", owner="B"), SkinnedAvatar)
    assert len(list(tmp_path.glob("*.glb"))) == 2 and plan.avatar("A") is mine   # each body made once


def test_the_generic_avatar_never_wears_the_participants_shirt():
    demo_tops = ("#4a6fa5", "#a54a4a", "#4aa56f", "#a5944a", "#7a4aa5")
    for own in ({}, *({"top": top} for top in demo_tops), {"top": "#e8a33d"}, {"top": "#3f9e5a"}):
        generic = pipeline.generic_avatar_for(own)
        shirt = np.array(parse_colour(own.get("top", AvatarAttributes.top), "top"))
        assert np.linalg.norm(np.array(parse_colour(generic["top"], "top")) - shirt) > 0.35, own
        assert generic["hair_style"] == "none"  # and no hair, whatever the participant's
        AvatarAttributes.from_mapping(generic)  # attributes the renderer accepts


@pytest.mark.slow
def test_train_model_action_shows_the_model_card(tmp_path, shared_data):
    app = create_app(make_config(tmp_path))
    with app.app_context():
        s = db.session()
        operations.create_admin(s, "alice", "correct horse battery")
        study = operations.create_study(s, {"name": "cmu", "n_2afc_pairs": 0, "same_gender": "no"})
        operations.import_participants(s, study, "code,gender\n" + "".join(f"{c},male\n" for c in WALKS), "p.csv")
        for person in study.participants:
            person.walk_path = str(shared_data / CMU / WALKS[person.code])
            person.walk_hash = f"walk-{person.code}"
        s.commit()
        operations.plan(s, study)
        for n, trial in enumerate(s.scalars(select(Trial))):  # answers as if every participant had finished
            for q in ("q1", "q2"):
                s.add(Response(participant_id=trial.participant_id, trial_id=trial.id, question=q,
                               value=2 if n % 3 else 6, idempotency_key=f"seeded-{trial.id}-{q}"))
        s.commit()
        study_id = study.id
    client = app.test_client()
    token = csrf_of(client.get("/researcher/login").text)
    client.post("/researcher/login", data={"username": "alice", "password": "correct horse battery", "csrf_token": token})
    response = client.post(f"/researcher/studies/{study_id}/train", data={"csrf_token": csrf_of(client.get("/researcher/").text)})
    assert response.status_code == 302
    with app.app_context():
        card = db.session().scalar(select(ModelCard))
        assert card.card["counts"]["gaits"] == 9 and card.card["counts"]["pairs"] == 72
        assert Path(card.path).exists()
    page = client.get(f"/researcher/studies/{study_id}")
    assert "Model card" in page.text and "counts" in page.text


def test_train_with_too_few_gaits_says_why(tmp_path):
    app = create_app(make_config(tmp_path))
    with app.app_context():
        s = db.session()
        operations.create_admin(s, "alice", "correct horse battery")
        study = operations.create_study(s, {"name": "tiny"})
    client = app.test_client()
    token = csrf_of(client.get("/researcher/login").text)
    client.post("/researcher/login", data={"username": "alice", "password": "correct horse battery", "csrf_token": token})
    response = client.post(f"/researcher/studies/{study.id}/train", data={"csrf_token": csrf_of(client.get("/researcher/").text)})
    assert response.status_code == 400 and "no answers to section-2 pairs yet" in response.text
    with app.app_context():
        assert db.session().scalar(select(ModelCard)) is None and db.session().scalar(select(Study.id)) == study.id
        assert not db.session().scalar(select(Participant))
    assert not list(Path(app.config["DATA_DIR"]).glob("models/*"))


def test_stimuli_follow_the_studys_cycles_and_each_owners_generic_avatar(tmp_path):
    calls = []

    def recording(spec, out_path, context):
        calls.append((spec, context))
        fake_renderer(spec, out_path, context)

    app = create_app(make_config(tmp_path, STIMULUS_RENDERER=recording))
    build_study(app, [("A", "female"), ("B", "female")], n_2afc_pairs=2, cycles_per_clip=4)
    assert calls and {c.cycles_per_clip for _, c in calls} == {4} and {c.size for _, c in calls} == {(960, 540)}
    generic = [spec for spec, _ in calls if "generic" in (spec["left"]["avatar"], spec["right"]["avatar"])]
    assert {spec["owner"] for spec in generic} == {"A", "B"}  # whose trial it is decides the generic's looks
