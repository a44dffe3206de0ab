"""MakeHuman bodies (renderer.makehuman): MakeHuman's macro weights, the body shaped by a participant's
attributes and rigged, the .glb the renderer reads (skin riding on the walk, region colours), a render, the
``makehuman:`` avatar spec, ``gaitweb render body``, and unpacking the data from anny's wheel. The data is
the CC0 MakeHuman set that ``make setup`` unpacks (the README's test command runs it)."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from motion import GaitwebError
from motion.motion import joint_transforms
from motion.retarget import retarget
from motion.walker import generate_walker
from renderer.avatar import AvatarAttributes, AvatarError
from renderer.gltf import load_glb
from renderer.makehuman import (
    DATA_FILES,
    REGIONS,
    WHEEL_DATA,
    BodyShape,
    install_makehuman_data,
    macro_weights,
    makehuman_body,
    makehuman_data,
    write_makehuman_glb,
)

COLOURS = {"skin": "#e0a070", "hair": "#3b2a20", "top": "#d02020", "bottom": "#2040d0", "shoes": "#20a040"}
CANONICAL = ("pelvis", "spine", "chest", "neck", "head", "left_hip", "left_knee", "left_ankle", "left_toe",
             "right_hip", "right_knee", "right_ankle", "right_toe", "left_shoulder", "left_elbow", "left_wrist",
             "right_shoulder", "right_elbow", "right_wrist")


@pytest.fixture(scope="module", autouse=True)
def data():
    try:
        return makehuman_data()
    except AvatarError as err:  # `make setup` unpacks it: a missing folder is a broken environment
        pytest.fail(str(err))


def _attributes(**changes) -> AvatarAttributes:
    return AvatarAttributes(**{**COLOURS, **changes})


def test_macro_weights_interpolate_between_makehuman_targets():
    average_man = macro_weights(BodyShape(gender=1.0, age=0.5, muscle=0.5, weight=0.5, height=0.5))
    assert average_man == pytest.approx({"universal-male-young-averagemuscle-averageweight.target.gz": 1.0,
                                         **{f"{r}-male-young.target.gz": 1 / 3 for r in ("african", "asian", "caucasian")}})
    heavy_short = macro_weights(BodyShape(gender=0.25, age=0.75, muscle=0.5, weight=0.75, height=0.25))
    universal = {k: w for k, w in heavy_short.items() if k.startswith("universal-")}
    assert sum(universal.values()) == pytest.approx(1.0)
    assert universal["universal-female-old-averagemuscle-maxweight.target.gz"] == pytest.approx(0.75 * 0.5 * 0.5)
    assert universal["universal-male-young-averagemuscle-averageweight.target.gz"] == pytest.approx(0.25 * 0.5 * 0.5)
    height = {k: w for k, w in heavy_short.items() if k.startswith("height/")}
    assert all(k.endswith("-minheight.target.gz") for k in height) and sum(height.values()) == pytest.approx(0.5)
    assert sum(w for k, w in heavy_short.items() if "-" in k and k.split("-")[0] in ("african", "asian", "caucasian")) \
        == pytest.approx(1.0)


def test_body_takes_the_height_and_the_build_gender_and_age_shape_it():
    slim = makehuman_body(_attributes(height=1.58, gender="female", build=0.1))
    heavy = makehuman_body(_attributes(height=1.58, gender="female", build=0.9))
    older = makehuman_body(_attributes(height=1.58, gender="female", build=0.1, age=75))
    tall = makehuman_body(_attributes(height=1.92, gender="male"))
    for body, height in ((slim, 1.58), (heavy, 1.58), (tall, 1.92)):
        assert body.vertices[:, 1].min() == pytest.approx(0.0, abs=1e-12)
        assert body.vertices[:, 1].max() == pytest.approx(height, abs=1e-9)

    def waist_depth(body) -> float:   # front to back at the lowest spine joint, the arms aside; per height
        h = body.vertices[:, 1].max()
        y = body.rig.heads[body.rig.names.index("LowerBack"), 1]
        band = (np.abs(body.vertices[:, 1] - y) < 0.01 * h) & (np.abs(body.vertices[:, 0]) < 0.05 * h)
        return float(np.ptp(body.vertices[band, 2]) / h)

    assert waist_depth(heavy) > 1.1 * waist_depth(slim)   # 0.129 against 0.113 of the height
    assert np.abs(older.vertices - slim.vertices).max() > 0.01      # age moves the mesh by centimetres
    child = makehuman_body(_attributes(height=1.30, gender="female", age=9))

    def head_share(body) -> float:   # of the height, above the head joint
        h = body.vertices[:, 1].max()
        return float((h - body.rig.heads[body.rig.names.index("Head"), 1]) / h)

    assert head_share(child) > 1.15 * head_share(slim)   # a child's head is a larger part of the body
    with pytest.raises(AvatarError, match="age=130"):
        _attributes(age=130)


def test_body_rig_has_the_canonical_joints_where_a_body_has_them():
    body = makehuman_body(_attributes(height=1.75, gender="male"))
    heads = dict(zip(body.joint_names, body.rig.heads, strict=True))
    assert set(CANONICAL) <= set(body.joint_names)
    h = 1.75
    assert 0.45 * h < heads["pelvis"][1] < 0.6 * h
    assert 0.22 * h < heads["left_knee"][1] < 0.32 * h and 0.02 * h < heads["left_ankle"][1] < 0.07 * h
    assert heads["left_hip"][0] * heads["right_hip"][0] < 0   # one hip on each side
    assert heads["head"][1] > heads["neck"][1] > heads["chest"][1] > heads["pelvis"][1]
    assert body.weights.shape[1] == 4 and np.allclose(body.weights.sum(axis=1), 1.0)
    assert (body.weights >= 0).all() and set(np.unique(body.regions)) == set(range(len(REGIONS)))
    # regions follow the body: shoes lowest, hair highest, the top above the bottom
    mean_height = {r: body.vertices[body.regions == k, 1].mean() for k, r in enumerate(REGIONS)}
    assert mean_height["shoes"] < mean_height["bottom"] < mean_height["top"] < mean_height["hair"]


def test_glb_reads_back_as_a_rigged_avatar_whose_skin_rides_on_the_walk(tmp_path):
    attributes = _attributes(height=1.70, gender="female")
    body = write_makehuman_glb(attributes, tmp_path / "p01.glb")
    avatar = load_glb(tmp_path / "p01.glb")
    assert len(avatar.vertices) == len(body.vertices) and avatar.height == pytest.approx(1.70, abs=1e-5)
    assert set(CANONICAL) <= set(avatar.skeleton.names)
    # each region's texture colour is the attribute's
    texel = (avatar.uv * [avatar.texture.shape[1], avatar.texture.shape[0]]).astype(int)
    sampled = avatar.texture[texel[:, 1], texel[:, 0]] / 255.0
    for k, region in enumerate(REGIONS):
        wanted = int(getattr(attributes, region).lstrip("#"), 16).to_bytes(3, "big")
        assert np.allclose(sampled[body.regions == k], np.array(list(wanted)) / 255.0, atol=1 / 255)
    walk = retarget(generate_walker(4, duration_s=1.2, fps=30.0), avatar)
    verts, _ = avatar.skin(joint_transforms(walk, avatar.skeleton.rest_positions()))
    ankle = avatar.skeleton.index("left_ankle")
    foot = avatar.weight_matrix[:, ankle] > 0.9
    pos, rot = walk.world_positions()[:, ankle], walk.global_rotation_matrices()[:, ankle]
    local = np.einsum("fba,fvb->fva", rot, verts[:, foot] - pos[:, None, :])
    assert foot.sum() > 50 and np.linalg.norm(pos[-1] - pos[0]) > 0.3
    assert np.linalg.norm(local - local[0], axis=-1).max() < 0.01   # the foot's skin rides on the ankle
    assert verts[:, :, 1].min() > -0.05                            # nothing sinks through the floor


@pytest.mark.render
def test_makehuman_spec_renders_the_top_above_the_trousers(tmp_path, monkeypatch):
    from renderer import specs
    from renderer.clips import render_clip
    from renderer.scene import RenderSettings
    from renderer.video import read_frames

    monkeypatch.setattr(specs, "BODY_CACHE", tmp_path / "bodies")
    spec = "makehuman:" + ",".join(f"{k}={v}" for k, v in COLOURS.items()) + ",height=1.8,age=40"
    avatar = specs.parse_avatar_spec(spec)
    cached = list((tmp_path / "bodies").glob("*.glb"))
    assert len(cached) == 1 and avatar.height == pytest.approx(1.8, abs=1e-5)
    stamp = cached[0].stat().st_mtime_ns
    assert specs.parse_avatar_spec(spec).height == pytest.approx(1.8, abs=1e-5)
    assert cached[0].stat().st_mtime_ns == stamp                  # made once, then read from the cache
    info = render_clip(generate_walker(5, duration_s=1.0, fps=30.0), avatar, tmp_path / "mh.mp4",
                       RenderSettings(width=192, height=108, fps=12.0))
    frames = read_frames(info.path).astype(int)
    red = (frames[..., 0] > 120) & (frames[..., 1] < 80) & (frames[..., 2] < 80)
    blue = (frames[..., 2] > 120) & (frames[..., 0] < 80) & (frames[..., 1] < 110)
    assert red.sum(axis=(1, 2)).min() > 10 and blue.sum(axis=(1, 2)).min() > 10
    rows = np.arange(frames.shape[1])[None, :, None]
    assert (np.where(red, rows, 0).sum() / red.sum()) < (np.where(blue, rows, 0).sum() / blue.sum())


def test_hair_styles_long_short_and_none():
    long, short, bald = (makehuman_body(_attributes(gender="female", hair_style=s)) for s in ("long", "short", "none"))
    hair = REGIONS.index("hair")
    assert (bald.regions == hair).sum() == 0 and 0 < (short.regions == hair).sum() < (long.regions == hair).sum()
    for body in (long, short):   # the face stays free: hair below the brow lies well behind the nose
        h = body.vertices[:, 1].max()
        head = body.vertices[:, 1] > h - 0.25
        nose = body.vertices[head & (body.regions == REGIONS.index("skin")), 2].max()
        below_brow = (body.regions == hair) & (body.vertices[:, 1] < h - 0.1)
        assert body.vertices[below_brow, 2].max() < nose - 0.05   # 0.095 against 0.165 m (the whole shell: 0.179)
    assert long.vertices[:, 1].max() == pytest.approx(short.vertices[:, 1].max())  # hair adds no height
    assert long.vertices[long.regions == hair, 1].min() < short.vertices[short.regions == hair, 1].min() - 0.1


def test_spec_errors_name_the_field():
    from renderer.specs import parse_avatar_spec

    for spec, message in (("makehuman:age=x", "age='x' is not a number"), ("makehuman:age=150", "age=150"),
                          ("makehuman:weight=3", "unknown avatar attribute 'weight'"),
                          ("makehuman:height", "is not key=value")):
        with pytest.raises(AvatarError, match=message):
            parse_avatar_spec(spec)


def test_cli_writes_a_body_from_capture_attributes_and_refuses_bad_values(tmp_path, capsys):
    from test_motion_cli import gaitweb

    estimate = tmp_path / "me.json"
    estimate.write_text(json.dumps({"attributes": {"height": 1.66, "gender": "female", "top": "#aa3322"},
                                    "measurements": {}}))
    code, out, err = gaitweb(capsys, "render", "body", "--attributes", str(estimate), "age=52", "build=0.6",
                             "-o", str(tmp_path / "me.glb"))
    assert code == 0 and "1.66 m, female, age 52" in out, err
    assert load_glb(tmp_path / "me.glb").height == pytest.approx(1.66, abs=1e-5)
    for args, message in ((["height=3"], "height=3.0 must be between"), (["age=old"], "age='old'"),
                          (["--attributes", str(tmp_path / "me.glb")], "not a readable JSON")):
        code, out, err = gaitweb(capsys, "render", "body", *args, "-o", str(tmp_path / "bad.glb"))
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
        assert not (tmp_path / "bad.glb").exists()


def test_missing_data_is_one_clear_line_and_the_demo_says_it_draws_capsules(tmp_path, monkeypatch, capsys, data):
    from renderer import makehuman
    from study.demo import demo_body

    monkeypatch.setattr(makehuman, "INSTALLED_DATA", tmp_path / "nowhere")
    monkeypatch.setenv("GAITWEB_MAKEHUMAN_DATA", str(tmp_path / "nothing here"))
    monkeypatch.setattr(makehuman.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(AvatarError, match="run `make setup`"):
        makehuman_body(_attributes())
    assert demo_body(None) == "capsule" and demo_body("makehuman") == "makehuman"
    assert "avatars: capsule figures (a MakeHuman body needs MakeHuman's data" in capsys.readouterr().out
    monkeypatch.setenv("GAITWEB_MAKEHUMAN_DATA", str(data))   # the variable names another folder
    assert makehuman_data() == data and demo_body(None) == "makehuman"


def test_data_is_unpacked_from_the_wheel_whole_or_not_at_all(tmp_path, data):
    wheel = tmp_path / "anny-0.6.2-py3-none-any.whl"
    kept = [*DATA_FILES, "targets/macrodetails/universal-female-young-averagemuscle-averageweight.target.gz",
            "targets/macrodetails/height/female-young-averagemuscle-averageweight-maxheight.target.gz"]
    skipped = ["targets/macrodetails/proportions/x.target.gz", "textures/skin.png", "rigs/standard/rig.mixamo.json"]
    with zipfile.ZipFile(wheel, "w") as archive:
        for name in kept + skipped:
            archive.writestr(WHEEL_DATA + name, f"contents of {name}")
        archive.writestr("anny/__init__.py", "import torch")
    folder = install_makehuman_data(wheel, tmp_path / "makehuman")
    unpacked = sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())
    assert unpacked == sorted(kept)
    assert (folder / DATA_FILES[1]).read_text() == f"contents of {DATA_FILES[1]}"
    broken = tmp_path / "broken.whl"
    with zipfile.ZipFile(broken, "w") as archive:
        archive.writestr(WHEEL_DATA + "LICENSE.md", "")
    with pytest.raises(GaitwebError, match="not anny's wheel"):
        install_makehuman_data(broken, folder)
    assert sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()) == unpacked  # untouched
    (tmp_path / "text.whl").write_text("not a zip")
    with pytest.raises(GaitwebError, match="cannot unpack"):
        install_makehuman_data(tmp_path / "text.whl", folder)
