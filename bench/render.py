"""Benchmarks of the renderer wing (run: .venv/bin/python bench/render.py [--quick] [--skip-study]).

1. Single view 640×360, default avatar, the skinned CesiumMan .glb and a MakeHuman body .glb (made first:
   its making and reading time and file size are printed): frames per second of rendering
   alone and of a whole clip (retarget, render, H.264 encode), frames per CPU-second of this process
   and its ffmpeg child (\"per core\"), against a baseline in the same process: pyrender's stock per-pixel
   PBR shader on its own OffscreenRenderer.
2. Pair 1280×360: composed from two cached single-view clips (what studies do) and with both clips
   rendered first, against the baseline of rendering both views every frame and encoding the stacked frame.
3. All stimuli of a 10-participant study (5 per gender: 2 × 5² = 50 single clips + 40 pairs) from an
   empty cache with a 2-process pool, and the second run that finds everything in the cache.
The machine's load average is printed: on a shared 2-core machine other jobs slow every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from motion.walker import generate_walker  # noqa: E402
from renderer.avatar import AvatarAttributes, default_avatar  # noqa: E402
from renderer.clips import prepare_motion, render_clip, render_pair  # noqa: E402
from renderer.gl import offscreen_renderer, pyrender_module  # noqa: E402
from renderer.gltf import load_glb  # noqa: E402
from renderer.jobs import load_manifest, render_study_stimuli  # noqa: E402
from renderer.makehuman import write_makehuman_glb  # noqa: E402
from renderer.scene import Actor, RenderSettings, render_frames  # noqa: E402
from renderer.video import write_video  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
SINGLE = RenderSettings(width=640, height=360, fps=30.0)


def cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def measure(fn) -> tuple[float, float, int]:
    """(wall s, cpu s, frames) of fn() -> frames."""
    wall, cpu = time.perf_counter(), cpu_seconds()
    n = fn()
    return time.perf_counter() - wall, cpu_seconds() - cpu, n


_STOCK: dict[tuple[int, int], object] = {}


def stock_shader_frames(actors: list[Actor], settings: RenderSettings):
    """The same frames through pyrender's stock per-pixel PBR shader (baseline) on a renderer of its own."""
    import renderer.gl as gl

    key = (settings.width, settings.height)
    if key not in _STOCK:  # never deleted: under EGL that breaks every other renderer
        _STOCK[key] = pyrender_module().OffscreenRenderer(*key)
    stock = _STOCK[key]

    ours = offscreen_renderer(settings.width, settings.height)
    gl._renderers[(settings.width, settings.height)] = stock
    try:
        yield from render_frames(actors, settings)
    finally:
        gl._renderers[(settings.width, settings.height)] = ours


def report(label: str, wall: float, cpu: float, n: int, baseline: float | None = None) -> float:
    fps = n / wall
    ratio = f"  ×{fps / baseline:.2f} vs baseline" if baseline else ""
    print(f"  {label:<46} {fps:7.1f} fps wall  {n / cpu:7.1f} fps per CPU-second{ratio}")
    return fps


def single_view(avatar, motion, name: str, tmp: Path) -> None:
    print(f"single view 640x360, {name}")
    posed = prepare_motion(motion, avatar, SINGLE)
    list(render_frames([Actor(avatar, posed[:3])], SINGLE))  # warm up GL and shaders
    base = report("baseline: stock pyrender PBR shader (render)", *measure(
        lambda: sum(1 for _ in stock_shader_frames([Actor(avatar, posed)], SINGLE))))
    report("gaitweb shader (render only)", *measure(
        lambda: sum(1 for _ in render_frames([Actor(avatar, posed)], SINGLE))), baseline=base)
    report("whole clip: retarget + render + encode", *measure(
        lambda: render_clip(motion, avatar, tmp / f"{name}.mp4", SINGLE).n_frames), baseline=base)


def makehuman(tmp: Path):
    """A MakeHuman body written as .glb and read back, with what that costs (the first body of a process
    reads MakeHuman's targets; later ones reuse them)."""
    times = []
    for height in (1.65, 1.80):
        start = time.perf_counter()
        write_makehuman_glb(AvatarAttributes(gender="female", height=height), tmp / f"mh-{height}.glb")
        times.append(time.perf_counter() - start)
    start = time.perf_counter()
    avatar = load_glb(tmp / "mh-1.65.glb")
    print(f"MakeHuman body: made and written in {times[0]:.2f} s (the next one {times[1]:.2f} s), "
          f"{(tmp / 'mh-1.65.glb').stat().st_size / 1e6:.1f} MB .glb, read in {time.perf_counter() - start:.2f} s")
    return avatar


def pair(avatar, left, right, name: str, tmp: Path) -> None:
    print(f"pair 1280x360, {name}")
    a, b = (prepare_motion(m, avatar, SINGLE) for m in (left, right))
    n = min(a.n_frames, b.n_frames)

    def both_views_every_frame() -> int:
        frames = (np.concatenate([x, y], axis=1) for x, y in zip(render_frames([Actor(avatar, a[:n])], SINGLE),
                                                                 render_frames([Actor(avatar, b[:n])], SINGLE),
                                                                 strict=True))
        return write_video(frames, tmp / f"{name}-naive.mp4", SINGLE.fps)

    base = report("baseline: render both views per frame + encode", *measure(both_views_every_frame))
    cache = tmp / f"{name}-cache"
    report("gaitweb: render both clips, then compose", *measure(
        lambda: render_pair(left, right, avatar, tmp / f"{name}-pair.mp4", SINGLE, cache=cache).n_frames), base)
    report("gaitweb: compose from cached clips", *measure(
        lambda: render_pair(left, right, avatar, tmp / f"{name}-pair2.mp4", SINGLE, cache=cache).n_frames), base)


def study(tmp: Path, duration: float, workers: int) -> None:
    people = []
    for g in ("female", "male"):
        for i in range(5):
            people.append({"id": f"{g[0]}{i}", "gender": g, "avatar": f"default:gender={g},height={1.55 + 0.05 * i:.2f}",
                           "motion": f"walker:seed={len(people)},gender={g},duration={duration}"})
    pairs = [{"avatar": a["id"], "left": a["id"], "right": b["id"]}  # own gait | each other same-gender gait
             for a in people for b in people if b is not a and b["gender"] == a["gender"]]
    path = tmp / "study.json"
    path.write_text(json.dumps({"study": "bench", "settings": {"size": "640x360", "fps": 30}, "cache": "cache",
                                "participants": people, "pairs": pairs}))
    manifest = load_manifest(path)
    jobs = manifest.jobs()
    print(f"10-participant study: {len(jobs)} pairs, {duration:g} s walks at 30 fps, {workers} worker processes")
    wall, cpu = time.perf_counter(), cpu_seconds()
    stimuli = render_study_stimuli(jobs, manifest.cache_dir, workers=workers)
    first, used = time.perf_counter() - wall, cpu_seconds() - cpu  # pool workers count once they exit
    clips = len(list(manifest.cache_dir.rglob("*.mp4"))) - len(stimuli)
    print(f"  empty cache: {first:6.1f} s wall, {used:6.1f} CPU-s (all processes) for {clips} clips + "
          f"{len(stimuli)} pairs (goal <= 300 s wall); {used / os.cpu_count():6.1f} s on {os.cpu_count()} idle cores")
    wall = time.perf_counter()
    again = render_study_stimuli(jobs, manifest.cache_dir, workers=workers)
    print(f"  warm cache:  {time.perf_counter() - wall:6.1f} s wall, {sum(s.rendered for s in again)} rendered")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter walks")
    parser.add_argument("--skip-study", action="store_true")
    parser.add_argument("--study-only", action="store_true")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    duration = 2.0 if args.quick else 6.0
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    left, right = (generate_walker(seed, duration_s=duration, fps=60.0) for seed in (1, 2))
    default = default_avatar({"gender": "female"})
    cesium = load_glb(DATA / "avatars" / "CesiumMan.glb")
    with tempfile.TemporaryDirectory(prefix="gaitweb-bench-") as scratch:
        tmp = Path(scratch)
        if not args.study_only:
            single_view(default, left, "default avatar", tmp)
            single_view(cesium, left, "skinned CesiumMan.glb (3273 vertices)", tmp)
            body = makehuman(tmp)
            single_view(body, left, f"MakeHuman body .glb ({len(body.vertices)} vertices)", tmp)
            pair(default, left, right, "default", tmp)
            pair(cesium, left, right, "glb", tmp)
        if not args.skip_study:
            study(tmp, 3.0 if args.quick else 5.0, args.workers)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
