"""Offscreen rendering end to end: clip files (ffprobe: codec, pixel format, size, frames, faststart),
the avatar inside the frame and moving, pair halves, padding, crowds, the content-addressed cache, shards,
study manifests, the CLI and the headless-OpenGL check. Clips are tiny (≤ 160 px wide, ≤ 16 frames)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from motion import GaitwebError
from motion.walker import generate_walker
from renderer.avatar import default_avatar
from renderer.clips import render_clip, render_crowd, render_pair
from renderer.gl import OpenGLUnavailableError, check_gl, ordered_scene, platform, pyrender_module
from renderer.jobs import (
    ClipJob,
    PairJob,
    StudyManifestError,
    job_key,
    load_manifest,
    render_study_stimuli,
    resolve_motion,
    shard_jobs,
    walk_clip,
    write_index,
)
from renderer.scene import RenderSettings
from renderer.video import faststart, probe, read_frames

pytestmark = pytest.mark.render
SMALL = RenderSettings(width=160, height=96, fps=12.0)
COLOURS = "top=#d02020,bottom=#20a040,shoes=#2040d0,skin=#e0a070"
WALK_A = "walker:seed=11,gender=female,duration=1.2"
WALK_B = "walker:seed=12,gender=female,duration=1.2"


@pytest.fixture(scope="module")
def avatar():
    return default_avatar({"top": "#d02020", "bottom": "#20a040", "shoes": "#2040d0", "skin": "#e0a070"})


@pytest.fixture(scope="module")
def walks():
    return generate_walker(11, duration_s=1.2, fps=60.0), generate_walker(12, duration_s=1.2, fps=60.0)


def avatar_mask(frames: np.ndarray) -> np.ndarray:
    """Pixels of the (saturated) avatar: the sky, floor, grid and shadow are all near-grey."""
    f = frames.astype(np.float64) / 255.0
    saturation = (f.max(axis=-1) - f.min(axis=-1)) / np.maximum(f.max(axis=-1), 1e-6)
    return saturation > 0.3


def test_clip_is_h264_yuv420p_of_the_requested_size_and_length(tmp_path, avatar, walks):
    settings = RenderSettings(width=128, height=360, fps=12.0)  # 360 must stay 360 (no macro-block resize)
    info = render_clip(walks[0], avatar, tmp_path / "clip.mp4", settings)
    meta = probe(info.path)
    assert (meta["codec"], meta["pix_fmt"], meta["width"], meta["height"]) == ("h264", "yuv420p", 128, 360)
    assert meta["frames"] == info.n_frames == int(1.2 * 12) + 1
    assert meta["fps"] == pytest.approx(12.0)
    assert faststart(info.path)
    assert Image.open(info.poster).size == (128, 360)
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_avatar_stays_inside_the_frame_and_moves(tmp_path, avatar, walks):
    info = render_clip(walks[0], avatar, tmp_path / "clip.mp4", SMALL)
    frames = read_frames(info.path)
    mask = avatar_mask(frames)
    for f, m in enumerate(mask):
        rows, cols = np.nonzero(m)
        assert len(rows) > 200, f  # a body, not a speck
        assert rows.min() > 0 and cols.min() > 0 and rows.max() < SMALL.height - 1 and cols.max() < SMALL.width - 1, f
        assert abs(cols.mean() - SMALL.width / 2) < SMALL.width * 0.15, f  # the camera keeps the walker centred
    change = np.abs(np.diff(frames.astype(np.int16), axis=0)).mean(axis=(1, 2, 3))
    assert change.min() > 0.3  # every frame differs from the one before: limbs swing, the grid slides
    assert np.abs(mask[0].astype(int) - mask[len(mask) // 2]).sum() > 100


def test_pair_halves_are_identical_for_one_motion_and_differ_for_two(tmp_path, avatar, walks):
    same = render_pair(walks[0], walks[0], avatar, tmp_path / "same.mp4", SMALL, cache=tmp_path / "cache")
    other = render_pair(walks[0], walks[1], avatar, tmp_path / "other.mp4", SMALL, cache=tmp_path / "cache")
    meta = probe(same.path)
    assert (meta["width"], meta["height"], meta["codec"], meta["pix_fmt"]) == (320, 96, "h264", "yuv420p")
    a, b = read_frames(same.path), read_frames(other.path)
    w = SMALL.width
    same_diff = np.abs(a[:, :, :w].astype(int) - a[:, :, w:]).mean()
    other_diff = np.abs(b[:, :, :w].astype(int) - b[:, :, w:]).mean()
    assert same_diff < 1.5  # only re-encoding noise (the halves are coded in different macroblocks)
    assert other_diff > 3 * same_diff
    assert len(list((tmp_path / "cache").rglob("*.mp4"))) == 2  # walk 0 rendered once for both pairs


def test_shorter_clip_holds_its_last_frame_or_both_are_trimmed(tmp_path, avatar, walks):
    short = walks[1][:36]  # 0.6 s
    padded = render_pair(walks[0], short, avatar, tmp_path / "pad.mp4", SMALL, cache=tmp_path / "c")
    trimmed = render_pair(walks[0], short, avatar, tmp_path / "trim.mp4", SMALL, cache=tmp_path / "c", timing="trim")
    assert probe(padded.path)["frames"] == int(1.2 * 12) + 1
    assert probe(trimmed.path)["frames"] == int(35 / 60 * 12) + 1
    right = read_frames(padded.path)[:, :, SMALL.width:]
    held = right[probe(trimmed.path)["frames"]:]
    assert np.abs(held.astype(int) - held[-1]).mean() < 1.0


def test_glb_avatar_clip_renders_inside_the_frame(tmp_path, shared_data, walks):
    from motion.motion import joint_transforms
    from renderer.clips import prepare_motion
    from renderer.gltf import load_glb
    from renderer.scene import camera_path, camera_poses

    cesium = load_glb(shared_data / "avatars" / "CesiumMan.glb")
    info = render_clip(walks[0], cesium, tmp_path / "cesium.mp4", SMALL)
    frames = read_frames(info.path)
    mask = avatar_mask(frames)  # CesiumMan's texture has saturated blue and green stripes
    assert mask.sum(axis=(1, 2)).min() > 0 and mask.sum() > 100, mask.sum(axis=(1, 2))
    rows, cols = np.nonzero(mask.any(axis=0))
    assert rows.min() > 0 and cols.min() > 0 and rows.max() < SMALL.height - 1 and cols.max() < SMALL.width - 1
    # every skinned vertex projects inside the frame through the clip's camera
    posed = prepare_motion(walks[0], cesium, SMALL)
    verts, _ = cesium.skin(joint_transforms(posed, cesium.skeleton.rest_positions()))
    centre, direction = camera_path([posed], SMALL.fps)
    poses = camera_poses(centre, direction, cesium.height, SMALL)
    view = np.linalg.inv(poses)
    cam = np.einsum("fab,fvb->fva", view[:, :3, :3], verts) + view[:, None, :3, 3]
    f = 1 / np.tan(np.radians(SMALL.yfov_deg) / 2)
    x = f * cam[..., 0] / -cam[..., 2] * SMALL.height / SMALL.width
    y = f * cam[..., 1] / -cam[..., 2]
    assert (cam[..., 2] < 0).all() and np.abs(x).max() < 0.95 and np.abs(y).max() < 0.95
    assert np.ptp(frames.astype(int), axis=0).mean() > 1.0  # and it moves
    # another frame size is another renderer and GL context: the texture must be uploaded there too
    other = render_clip(walks[0][:8], cesium, tmp_path / "small.mp4", RenderSettings(width=64, height=48, fps=12.0))
    assert probe(other.path)["width"] == 64


def test_crowd_shows_every_walker(tmp_path, walks):
    from scipy.spatial.transform import Rotation

    apart = walks[1].transformed(Rotation.identity(), np.array([0.0, 0.0, 2.5]))  # walking ahead
    info = render_crowd([walks[0][:24], apart[:24]],
                        [default_avatar({"top": "#d02020"}), default_avatar({"top": "#2040d0"})],
                        tmp_path / "crowd.mp4", RenderSettings(width=160, height=96, fps=12.0))
    frame = read_frames(info.path)[0].astype(int)
    red = (frame[..., 0] - frame[..., 2] > 80).sum()
    blue = (frame[..., 2] - frame[..., 0] > 80).sum()
    assert red > 20 and blue > 20


# ------------------------------------------------------------------ jobs, cache, shards
def small_manifest(tmp_path, n_per_gender: int = 2, settings: dict | None = None) -> str:
    people = []
    for g in ("female", "male"):
        for i in range(n_per_gender):
            pid = f"{g[0]}{i}"
            people.append({"id": pid, "gender": g, "avatar": f"default:gender={g},height={1.6 + 0.05 * i:.2f},{COLOURS}",
                           "motion": f"walker:seed={len(people)},gender={g},duration=0.8"})
    pairs = [{"avatar": a["id"], "left": a["id"], "right": b["id"]}  # own gait | another same-gender gait
             for a in people for b in people if b is not a and b["gender"] == a["gender"]]
    doc = {"study": "tiny", "settings": settings or {"size": "96x64", "fps": 10}, "cache": "cache",
           "participants": people, "pairs": pairs}
    path = tmp_path / "study.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_study_renders_what_is_missing_then_hits_the_cache(tmp_path):
    manifest = load_manifest(small_manifest(tmp_path))
    jobs = manifest.jobs()
    assert len(jobs) == 4  # each participant: own gait | the other same-gender participant's gait
    seen = []
    first = render_study_stimuli(jobs, manifest.cache_dir, workers=1, progress=lambda d, t, label: seen.append((d, t)))
    assert all(s.rendered for s in first) and seen[-1] == (12, 12)  # 8 clips + 4 pairs
    for s in first:
        meta = probe(s.video)
        assert (meta["width"], meta["height"], meta["codec"]) == (192, 64, "h264") and s.poster.is_file()
    stamps = {s.video: s.video.stat().st_mtime_ns for s in first}
    second = render_study_stimuli(jobs, manifest.cache_dir, workers=1)
    assert not any(s.rendered for s in second)
    assert {s.video: s.video.stat().st_mtime_ns for s in second} == stamps
    index = json.loads(write_index(manifest, second, tmp_path / "index.json").read_text())
    assert len(index["stimuli"]) == 4 and all(e["present"] for e in index["stimuli"])


def test_shards_partition_the_jobs_and_fill_one_cache(tmp_path):
    manifest = load_manifest(small_manifest(tmp_path))
    jobs = manifest.jobs()
    keys = [job_key(j) for j in jobs]
    for n in (1, 2, 3, 5):
        parts = [shard_jobs(jobs, k, n) for k in range(1, n + 1)]
        flat = [job_key(j) for part in parts for j in part]
        assert sorted(flat) == sorted(keys)  # every job exactly once
        assert [job_key(j) for j in shard_jobs(jobs, 1, n)] == [job_key(j) for j in parts[0]]  # deterministic
    one = render_study_stimuli(jobs, manifest.cache_dir, workers=2, shard=(1, 2))  # a local process pool
    two = render_study_stimuli(jobs, manifest.cache_dir, workers=1, shard=(2, 2))
    assert {s.key for s in one}.isdisjoint({s.key for s in two})
    assert {s.key for s in one} | {s.key for s in two} == set(keys)
    assert all(s.video.is_file() for s in one + two)


def test_ten_participant_manifest_plans_50_clips_and_40_pairs(tmp_path):
    manifest = load_manifest(small_manifest(tmp_path, n_per_gender=5))
    jobs = manifest.jobs()
    assert len(jobs) == 40
    assert len({job_key(c) for j in jobs for c in (j.left, j.right)}) == 50
    assert all(isinstance(j, PairJob) and j.left.avatar == j.right.avatar for j in jobs)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["participants"][1].pop("motion"), r"participants\[1\]: missing motion"),
    (lambda d: d.update(pairs=[{"avatar": "f0", "left": "f0", "right": "nobody"}]), r"pairs\[0\]"),
    (lambda d: d.update(settings={"size": "640x361"}), "even"),
    (lambda d: d.update(settings={"colour": 3}), "settings"),
    (lambda d: d.update(participants=[]), "participants"),
    (lambda d: d.update(pairs=[{"left": {"gait": "f0", "avatar": "generic", "clip": -1}, "right": "f1"}]),
     r"pairs\[0\]\.left: clip"),
    (lambda d: d.pop("pairs"), r"pairs: a list of pairs is required .*gaitweb study manifest"),
])
def test_malformed_manifests_name_the_field(tmp_path, change, message):
    path = small_manifest(tmp_path)
    doc = json.loads(open(path).read())
    change(doc)
    open(path, "w").write(json.dumps(doc))
    with pytest.raises(StudyManifestError, match=message):
        load_manifest(path)


@pytest.mark.parametrize("planned", ["same-gender", "same-gender-both-sides"])
def test_the_renderer_plans_no_pairs_a_same_gender_manifest_is_refused_on_one_line(tmp_path, capsys, planned):
    path = small_manifest(tmp_path)
    doc = json.loads(open(path).read())
    doc["pairs"] = planned
    open(path, "w").write(json.dumps(doc))
    code, out, err = gaitweb(capsys, "render", "study", path, "--workers", "1")
    assert code == 2 and err.count("\n") == 1, err
    assert f"{path}: pairs: '{planned}'" in err and "gaitweb study manifest STUDY -o study.json" in err
    assert not (tmp_path / "cache").exists() and not (tmp_path / "study.stimuli.json").exists()


def test_a_side_may_be_a_clip_of_the_generic_gait_or_avatar(tmp_path):
    path = small_manifest(tmp_path, n_per_gender=1, settings={"size": "96x64", "fps": 10, "cycles": 1})
    doc = json.loads(open(path).read())
    doc["participants"][0]["motion"] = "walker:seed=0,gender=female,duration=3"
    doc["pairs"] = [{"left": {"gait": "f0", "avatar": "f0", "clip": 2}, "right": {"gait": "generic", "avatar": "f0"}},
                    {"left": {"gait": "f0", "avatar": "generic"}, "right": {"gait": "f0", "avatar": "f0", "clip": 0}}]
    open(path, "w").write(json.dumps(doc))
    manifest = load_manifest(path)
    (cut, generic), (on_generic, whole) = ((j.left, j.right) for j in manifest.jobs())
    walk = resolve_motion(whole.motion)
    assert whole.motion == doc["participants"][0]["motion"]  # clip 0: the walk itself, by reference
    assert cut.motion.n_frames < walk.n_frames  # clip 2 starts at the third gait cycle
    assert cut.motion.content_hash() == walk_clip(walk, 2, 1).content_hash()
    assert resolve_motion(generic.motion).content_hash() == generate_walker(0).content_hash()
    assert generic.avatar == doc["participants"][0]["avatar"] and on_generic.avatar == "default"


def test_a_worker_process_error_reaches_the_caller_intact(tmp_path, shared_data):
    bvh = str(shared_data / "mocap" / "cmu_mb_bvh_01-09" / "07_01.bvh")  # two gait cycles: 40 cannot be cut
    jobs = [ClipJob(bvh, "default", RenderSettings(width=96, height=64, fps=10.0, cycles=40)),
            ClipJob(WALK_A, "default", RenderSettings(width=96, height=64, fps=10.0))]
    with pytest.raises(GaitwebError, match="40 gait cycles"):
        render_study_stimuli(jobs, tmp_path, workers=2)


def test_missing_dask_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    job = ClipJob(WALK_A, "default", SMALL)
    with pytest.raises(GaitwebError, match=r"gaitweb\[cluster\]"):
        render_study_stimuli([job], tmp_path, scheduler="tcp://127.0.0.1:1")


# ------------------------------------------------------------------ CLI and GL check
def gaitweb(capsys, *args: str) -> tuple[int, str, str]:
    """Run the gaitweb command in this process: (exit code, stdout, stderr)."""
    from study.cli import main

    try:
        main(list(args))
        code = 0
    except SystemExit as exit_:
        code = exit_.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cli_renders_a_real_bvh_clip_and_a_pair(tmp_path, shared_data, capsys):
    bvh = shared_data / "mocap" / "cmu_mb_bvh_01-09"
    code, out, err = gaitweb(capsys, "render", "clip", str(bvh / "08_01.bvh"), "--avatar", f"default:{COLOURS}",
                             "--size", "96x64", "--fps", "10", "--cycles", "1", "-o", str(tmp_path / "clip.mp4"))
    assert code == 0, err
    assert probe(tmp_path / "clip.mp4")["width"] == 96 and "clip.mp4" in out
    code, out, err = gaitweb(capsys, "render", "pair", str(bvh / "08_01.bvh"), str(bvh / "02_01.bvh"), "--size",
                             "96x64", "--fps", "10", "--cycles", "1", "-o", str(tmp_path / "pair.mp4"))
    assert code == 0, err
    assert probe(tmp_path / "pair.mp4")["width"] == 192 and (tmp_path / "pair.png").is_file()


def test_cli_study_and_errors_exit_2_with_one_line(tmp_path, shared_data, capsys):
    manifest = small_manifest(tmp_path, n_per_gender=1)  # one per gender: no pairs, nothing to render
    assert json.loads(open(manifest).read())["pairs"] == []
    code, out, err = gaitweb(capsys, "render", "study", manifest, "--workers", "1")
    assert code == 0, err
    assert json.loads((tmp_path / "study.stimuli.json").read_text())["stimuli"] == []
    bad_glb = tmp_path / "bad.glb"
    bad_glb.write_bytes(b"glTF garbage")
    bvh = str(shared_data / "mocap" / "cmu_mb_bvh_01-09" / "08_01.bvh")
    for args in (["render", "clip", bvh, "--avatar", "default:gender=robot", "-o", str(tmp_path / "x.mp4")],
                 ["render", "clip", bvh, "--avatar", str(bad_glb), "-o", str(tmp_path / "x.mp4")],
                 ["render", "clip", bvh, "--size", "641x360", "-o", str(tmp_path / "x.mp4")],
                 ["render", "clip", bvh, "--cycles", "40", "-o", str(tmp_path / "x.mp4")],
                 ["render", "study", manifest, "--shard", "3/2"]):
        code, out, err = gaitweb(capsys, *args)
        assert code == 2, (args, err)
        assert err.startswith("gaitweb: error:") and err.count("\n") == 1, err
    assert not (tmp_path / "x.mp4").exists()


def test_gl_check_and_platform_choice(monkeypatch):
    info = check_gl()
    assert info["platform"] in ("egl", "osmesa") and info["renderer"]
    monkeypatch.setenv("GAITWEB_GL", "vulkan")
    with pytest.raises(OpenGLUnavailableError, match="egl, osmesa"):
        platform()
    out = subprocess.run([sys.executable, "-c", "from study.cli import main; main()", "render", "check"],
                         capture_output=True, text=True, timeout=300, env={**os.environ, "GAITWEB_GL": "osmesa"})
    assert out.returncode == 0 and "osmesa" in out.stdout, out.stderr


def test_dask_scheduler_renders_into_the_shared_cache(tmp_path):
    distributed = pytest.importorskip("distributed")  # the `cluster` extra; the test extra installs it
    manifest = load_manifest(small_manifest(tmp_path, n_per_gender=2))
    jobs = manifest.jobs()[:2]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        done = render_study_stimuli(jobs, manifest.cache_dir, scheduler=cluster.scheduler_address)
    assert len(done) == 2 and all(s.rendered and probe(s.video)["codec"] == "h264" for s in done)
    again = render_study_stimuli(jobs, manifest.cache_dir, workers=1)  # the same cache, seen locally
    assert not any(s.rendered for s in again)


def test_a_scene_gives_its_meshes_and_lights_in_the_order_they_were_added():
    """pyrender keeps nodes in sets, iterated in the order of their ids (memory addresses): the same scene
    drew a few pixels differently in each process (light sums rounded in another order, equal depths won by
    another mesh), and after H.264 and the pose model a rendered walk's capture found 2 to 9 of its 9 cycles."""
    pyrender = pyrender_module()
    scene = ordered_scene(bg_color=[0.0, 0.0, 0.0, 1.0])
    box = trimesh_box()
    meshes = [scene.add(pyrender.Mesh.from_trimesh(box)) for _ in range(12)]
    lights = [scene.add(pyrender.DirectionalLight(intensity=float(i + 1))) for i in range(4)]
    assert list(scene.mesh_nodes) == meshes and list(scene.light_nodes) == lights
    scene.remove_node(meshes[3])
    again = scene.add(pyrender.Mesh.from_trimesh(box))   # a replaced primitive goes last, as it was added
    assert list(scene.mesh_nodes) == [*meshes[:3], *meshes[4:], again]
    assert isinstance(scene, pyrender.Scene) and meshes[3] not in scene._added


def trimesh_box():
    import trimesh

    return trimesh.creation.box((0.1, 0.1, 0.1))
