"""A participant's walk uploaded as a video: captured and checked like any walk (refused with a reason when it
holds no usable gait cycle), the avatar derived from it, the video kept only on request and deleted with the
participant's withdrawal."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from study_support import make_config

from motion.io import load
from study import create_app, db, operations
from study.models import Participant

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("render")]


def _study(app) -> None:
    with app.app_context():
        s = db.session()
        study = operations.create_study(s, {"name": "video uploads", "seed": 1})
        operations.import_participants(s, study, "code,gender,age,avatar_height,avatar_top,avatar_body\n"
                                       "P1,female,37,1.68,#4a6fa5,makehuman\n",
                                       "p.csv")


def _person(s) -> Participant:
    return s.query(Participant).filter_by(code="P1").one()


def test_a_video_with_too_few_strides_is_refused_and_nothing_kept(tmp_path, shared_data):
    pytest.importorskip("mediapipe")
    app = create_app(make_config(tmp_path))
    _study(app)
    data = Path(app.config["DATA_DIR"])
    with app.app_context():
        s = db.session()
        with pytest.raises(operations.GaitwebError, match="gait cycle"):
            operations.attach_walk(s, _person(s), shared_data / "video" / "sarweshshah_side.mp4", data,
                                   keep_video=True)
        s.rollback()
        assert _person(s).walk_path is None
    assert not (data / "walks").exists() or not any(p.is_file() for p in (data / "walks").rglob("*"))


def test_video_upload_gives_walk_and_avatar_and_withdrawal_deletes_the_video(tmp_path):
    pytest.importorskip("mediapipe")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from motion.walker import generate_walker
    from renderer.avatar import default_avatar
    from renderer.clips import render_clip
    from renderer.scene import RenderSettings
    from study.participant import withdraw_participant

    video = tmp_path / "P1 walking.mp4"
    walker = generate_walker(2, duration_s=6.0)
    render_clip(walker, default_avatar({"height": 1.68, "top": "#c0392b", "bottom": "#1f3a93"}), video,
                RenderSettings(width=640, height=360, camera="pan"), poster=None)
    app = create_app(make_config(tmp_path))
    _study(app)
    with app.app_context():
        s = db.session()
        report = operations.attach_walk(s, _person(s), video, Path(app.config["DATA_DIR"]), keep_video=True)
        person = _person(s)
        assert report["cycles"] >= 2 and report["captured_from"] == video.name
        walk = load(person.walk_path)
        assert walk.n_frames > 100 and Path(person.walk_path).suffix == ".json"
        assert person.avatar["gender"] == "female" and person.avatar["height"] == pytest.approx(1.68)
        assert person.avatar["top"] != "#4a6fa5"            # the shirt now comes from the video (red)
        assert person.avatar["body"] == "makehuman" and person.avatar["age"] == 37   # the study's choice stays
        kept, preview = Path(report["video"]), Path(report["avatar_preview"])
        assert kept.read_bytes() == video.read_bytes() and preview.stat().st_size > 1000
        walk_path = Path(person.walk_path)
        withdraw_participant(person)
        assert not kept.exists() and not preview.exists() and not walk_path.exists()
        assert _person(s).walk_path is None
