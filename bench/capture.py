"""Capture from video against ground truth, without any recorded video (run: .venv/bin/python bench/capture.py
[--quick] [--work DIR]).

Walks from ../shared/data are rendered on avatars of different heights, builds and clothing colours, from the
side and obliquely (45°), with a fixed and with a panning camera, at 1280×720 and 30 fps; `capture` runs on
each video (with the avatar's height given) and is compared with the walk as the avatar walked it:

1. Gait: median cycle duration (goal: within 5 %), median stride length (within 10 %), sagittal hip and knee
   angle curves at equal phase (RMS within 8°), and rank-1 re-identification of the source walk among all
   rendered walks by the paper's descriptor, z-scored over the gallery (goal ≥ 0.8 for side views; oblique
   reported beside). Baseline in the same run: the share a random guess gets (1 / walks).
2. Height estimated when not given (goal: within 5 %) and the avatar's colours sampled from the video
   (ΔE CIE76 in Lab against the attributes it was rendered with; goal ≤ 12).
3. Speed: video frames per second of the whole capture (decode, pose, rebuild) at 720p against reading the
   frames alone in the same process (goal ≥ 15 frames/s), by the wall clock and per CPU-second (this process,
   its decoding thread and its ffmpeg children), on the first case's render (135 frames) and the shared real
   720p clip (401 frames); each capture twice, since the first in a process also imports the pose model.
   The load average is printed: on a shared 2-core machine other jobs slow every wall-clock figure.
   ``--speed [VIDEO ...]`` prints only these figures.

Rendered videos and pose tracks are kept in --work (default /tmp/gaitweb-capture-bench) and reused.
``--held-out`` runs the same on a second set, eight other walks on eight other avatars (``HELD_OUT_WALKS``),
which no threshold of the rebuild was chosen on (default --work /tmp/gaitweb-capture-heldout).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from scipy.stats import circstd  # noqa: E402

from analysis.descriptor import PHASE_COLUMNS, describe  # noqa: E402
from motion import Motion  # noqa: E402
from motion.cycles import find_cycles  # noqa: E402
from motion.errors import GaitwebError  # noqa: E402
from motion.formats.video import iter_frames, probe_video, track_pose  # noqa: E402
from motion.io import load  # noqa: E402
from motion.monocular import track_to_motions  # noqa: E402
from renderer.avatar_from_video import delta_e, estimate_avatar  # noqa: E402
from renderer.capture_validation import Case, compare, render_case  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
MOCAP = DATA / "mocap"
WALKS = {  # name → (file, seconds rendered): three people's walks, about four gait cycles each
    "bandai1-normal": ("bandai_namco/dataset-1_walk_normal_001.bvh", 4.5),
    "bandai2-active": ("bandai_namco/dataset-2_walk_active_001.bvh", 4.0),
    "cmu05-01": ("cmu_mb_bvh_01-09/05_01.bvh", 4.0),
}
AVATAR_FIELDS = ("height", "build", "gender", "skin", "hair", "top", "bottom", "shoes")
AVATARS = [dict(zip(AVATAR_FIELDS, values, strict=True)) for values in (  # one per walk, heights 1.58-1.92 m
    (1.58, 0.35, "female", "#e8b896", "#2b1d14", "#c0392b", "#2c3e50", "#f0f0f0"),
    (1.92, 0.75, "male", "#8d5524", "#111111", "#27ae60", "#d8c99b", "#3b2a1e"),
    (1.70, 0.5, "female", "#f1c27d", "#a0522d", "#f1c40f", "#1f3a93", "#111111"),
)]
#: A held-out set (``--held-out``): eight other walks on eight other avatars, never used to choose the
#: rebuild's thresholds (first run for unmerge_legs, after its threshold had been chosen on the set above).
HELD_OUT_WALKS = {
    "bandai2-normal": ("bandai_namco/dataset-2_walk_normal_001.bvh", 4.0),
    "bandai1-happy": ("bandai_namco/dataset-1_walk_happy_001.bvh", 4.0),
    "cmu07-01": ("cmu_mb_bvh_01-09/07_01.bvh", 4.0),
    "bandai2-masculine": ("bandai_namco/dataset-2_walk_masculine_001.bvh", 4.0),
    "bandai1-feminine": ("bandai_namco/dataset-1_walk_feminine_001.bvh", 4.0),
    "bandai2-youthful": ("bandai_namco/dataset-2_walk_youthful_001.bvh", 4.0),
    "cmu02-01": ("cmu_mb_bvh_01-09/02_01.bvh", 4.0),
    "cmu12-01": ("cmu_bvh_misc/cmu_12_01_walk.bvh", 4.0),
}
HELD_OUT_AVATARS = [dict(zip(AVATAR_FIELDS, values, strict=True)) for values in (  # heights 1.57-1.90 m
    (1.75, 0.6, "male", "#c68642", "#1a1a1a", "#2980b9", "#333333", "#eeeeee"),
    (1.62, 0.4, "female", "#f5d0b0", "#8b4513", "#8e44ad", "#c8b68e", "#222222"),
    (1.83, 0.55, "male", "#e0ac69", "#3b2a20", "#16a085", "#1c1c3c", "#7f4f24"),
    (1.68, 0.5, "female", "#8d5524", "#111111", "#d35400", "#5d6d7e", "#f0f0f0"),
    (1.57, 0.45, "female", "#f1c27d", "#4b3621", "#e84393", "#2d3436", "#dfe6e9"),
    (1.90, 0.7, "male", "#e8b896", "#6b4423", "#f39c12", "#2e86de", "#2d3436"),
    (1.72, 0.5, "male", "#c68642", "#111111", "#ecf0f1", "#4a3b2a", "#111111"),
    (1.65, 0.6, "female", "#8d5524", "#2b1d14", "#1abc9c", "#111111", "#c0392b"),
)]
COLOURS = ("skin", "hair", "top", "bottom", "shoes")
SPEED_VIDEO = DATA / "video" / "sports2d_side.mp4"   # real, 1280×720, 30 fps, 13.4 s
VIEWS = [("side", "fixed"), ("side", "pan"), ("three-quarter", "fixed"), ("three-quarter", "pan")]


def cases(quick: bool, held_out: bool = False) -> list[tuple[Case, float]]:
    """The cases to render (walk × view × camera) with the seconds of each walk rendered."""
    out = []
    walks = list((HELD_OUT_WALKS if held_out else WALKS).items())[: 2 if quick else None]
    for (name, (path, seconds)), avatar in zip(walks, HELD_OUT_AVATARS if held_out else AVATARS, strict=False):
        for view, camera in VIEWS[: 2 if quick else None]:
            tag = f"{name}-{'side' if view == 'side' else 'oblique'}-{camera}"
            out.append((Case(tag, str(MOCAP / path), avatar, view, camera), seconds))
    return out


def _cut(path: str, seconds: float, folder: Path) -> str:
    """The first ``seconds`` of a walk, written beside the renders (shorter clips, same walk)."""
    from motion.io import save_bvh

    target = folder / f"{Path(path).stem}-{seconds:g}s.bvh"
    if not target.exists():
        motion = load(path)
        save_bvh(motion[: int(round(seconds * motion.fps)) + 1], target)
    return str(target)


def _descriptor(motions: list[Motion]) -> np.ndarray | None:
    """The paper's descriptor of the longest stretch that has cycles (left foot, else right)."""
    for motion in sorted(motions, key=lambda m: -m.n_frames):
        for foot in ("left", "right"):
            try:
                if find_cycles(motion, foot=foot).cycles:
                    return describe(motion, foot=foot)
            except GaitwebError:
                continue
    return None


def run_case(case: Case, work: Path) -> dict:
    rendered_path = work / f"{case.name}.pkl"
    if rendered_path.exists():
        rendered = pickle.loads(rendered_path.read_bytes())
    else:
        start = time.perf_counter()
        rendered = render_case(case, work)
        rendered.render_s = time.perf_counter() - start
        rendered_path.write_bytes(pickle.dumps(rendered))
    track_path = work / f"{case.name}.track.pkl"
    if track_path.exists():
        track, pose_s = pickle.loads(track_path.read_bytes())
    else:
        start = time.perf_counter()
        track = track_pose(rendered.video)
        pose_s = time.perf_counter() - start
        track_path.write_bytes(pickle.dumps((track, pose_s)))
    start = time.perf_counter()
    motions = track_to_motions(track, height=rendered.height_m)
    rebuild_s = time.perf_counter() - start
    comparison = compare(motions, rendered.truth)
    capture = motions[0].meta["capture"]
    avatar = estimate_avatar(track, rendered.video, height=rendered.height_m).attributes
    colours = {name: delta_e(getattr(avatar, name), case.avatar[name]) for name in COLOURS}
    return {
        "case": case.name, "walk": case.name.rsplit("-", 2)[0], "view": case.view, "camera": case.camera,
        **comparison.as_dict(),
        "height_true_m": rendered.height_m, "height_estimated_m": capture["model_stature_m"],
        "view_found": capture["view"], "frames": track.n_frames, "pose_s": pose_s, "rebuild_s": rebuild_s,
        "descriptor": _descriptor(motions), "truth_descriptor": _descriptor([rendered.truth]),
        "warnings": motions[0].warnings, "delta_e": colours,
    }


def gallery_distances(gallery: np.ndarray, probe: np.ndarray) -> np.ndarray:
    """(walks,) distances of a probe descriptor to the gallery's, each feature z-scored over the gallery and
    the phases compared on the circle (wrapped difference over their circular spread), as the project's
    own descriptor distance does (``analysis.evaluation.feature_distances``): a phase near ±π is one
    angle, not two ends of a line."""
    difference = gallery - probe
    spread = gallery.std(axis=0)
    difference[:, PHASE_COLUMNS] = np.angle(np.exp(1j * difference[:, PHASE_COLUMNS]))
    spread[PHASE_COLUMNS] = circstd(gallery[:, PHASE_COLUMNS], high=np.pi, low=-np.pi, axis=0)
    return np.linalg.norm(difference / np.where(spread > 0, spread, 1.0), axis=1)


def reidentification(rows: list[dict]) -> dict[str, float]:
    """Rank-1 re-identification of each capture's source walk among all walks (gallery: the truths)."""
    gallery: dict[str, np.ndarray] = {}
    for row in rows:
        if row["truth_descriptor"] is not None:
            gallery.setdefault(row["walk"], row["truth_descriptor"])
    names = sorted(gallery)
    matrix = np.array([gallery[n] for n in names])
    result = {}
    for label, view in (("side", "side"), ("oblique", "three-quarter")):
        probes = [r for r in rows if r["view"] == view]
        hits = 0
        for row in probes:
            if row["descriptor"] is None:
                continue
            distance = gallery_distances(matrix, row["descriptor"])
            hits += names[int(np.argmin(distance))] == row["walk"]
        result[label] = hits / len(probes) if probes else float("nan")
    result["chance"] = 1 / len(names)
    return result


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (ffmpeg)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _timed(work) -> tuple[object, float, float]:
    """``work()``'s result, wall seconds and CPU seconds (see :func:`_cpu_s`)."""
    wall, cpu = time.perf_counter(), _cpu_s()
    result = work()
    return result, time.perf_counter() - wall, _cpu_s() - cpu


def speed(video: Path) -> dict:
    """Frames per second (wall clock and per CPU-second, since other jobs share this machine) of reading the
    frames alone and of the whole capture (decode, pose, rebuild), in the same process. The capture is run
    twice: the first run includes importing the pose model (a fixed cost per process, about 1.2 CPU-s, most
    of it mediapipe importing matplotlib), the second is the rate a longer video or a second video gets."""
    info = probe_video(video)
    n, read_s, read_cpu = _timed(lambda: sum(1 for _ in iter_frames(info)))
    figures = {"video": video.name, "size": f"{info.width}×{info.height}", "video_frames": len(info.times),
               "frames": n, "read_fps": n / read_s, "read_fps_cpu": n / read_cpu}
    for run in ("first", "again"):
        _, capture_s, capture_cpu = _timed(lambda: track_to_motions(track_pose(video)))
        figures[f"capture_fps_{run}"] = len(info.times) / capture_s
        figures[f"capture_fps_cpu_{run}"] = len(info.times) / capture_cpu
    return {**figures, "load_average": os.getloadavg()[0], "cpus": os.cpu_count()}


def print_speed(figures: dict) -> None:
    """One line of :func:`speed`'s figures (rates in video frames per second, posed frames for reading)."""
    print(f"speed on {figures['video']} ({figures['video_frames']} frames {figures['size']}): reading "
          f"alone {figures['read_fps']:.1f} frames/s ({figures['read_fps_cpu']:.1f} per CPU-second); whole capture "
          f"{figures['capture_fps_first']:.1f} frames/s ({figures['capture_fps_cpu_first']:.1f} per CPU-second) "
          f"first in the process, {figures['capture_fps_again']:.1f} frames/s "
          f"({figures['capture_fps_cpu_again']:.1f} per CPU-second) again; load average "
          f"{figures['load_average']:.1f} on {figures['cpus']} CPUs", flush=True)


def _fmt(x: float, pct: bool = False) -> str:
    if x is None or not np.isfinite(x):
        return "—"
    return f"{100 * x:.1f} %" if pct else f"{x:.2f}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 walks × side views only")
    parser.add_argument("--held-out", action="store_true",
                        help="the held-out set: 8 other walks on 8 other avatars "
                             "(default --work /tmp/gaitweb-capture-heldout)")
    parser.add_argument("--work", type=Path, default=None,
                        help="renders and pose tracks (default /tmp/gaitweb-capture-bench)")
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    parser.add_argument("--speed", type=Path, nargs="*", default=None, metavar="VIDEO",
                        help="only the speed figures, on these videos (default: the first case's render and the "
                             "shared 720p real clip)")
    args = parser.parse_args(argv)
    if not MOCAP.is_dir():
        sys.exit(f"shared data not found at {MOCAP}")
    args.work = args.work or Path("/tmp/gaitweb-capture-heldout" if args.held_out else "/tmp/gaitweb-capture-bench")
    args.work.mkdir(parents=True, exist_ok=True)
    speed_videos = args.speed or [args.work / f"{cases(args.quick, args.held_out)[0][0].name}.mp4", SPEED_VIDEO]
    if args.speed is not None:
        for video in speed_videos:
            print_speed(speed(video))
        return
    rows = []
    for case, seconds in cases(args.quick, args.held_out):
        case = Case(case.name, _cut(case.motion_path, seconds, args.work), case.avatar, case.view, case.camera)
        row = run_case(case, args.work)
        rows.append(row)
        print(f"{row['case']:<34} cycles {row['n_cycles']:>2}/{row['n_cycles_truth']:<2} cycle "
              f"{_fmt(row['cycle_error'], True):>7}  stride {_fmt(row['stride_error'], True):>7}  hip "
              f"{_fmt(row['hip_rms_deg'])}°  knee {_fmt(row['knee_rms_deg'])}°  height est "
              f"{row['height_estimated_m']:.2f}/{row['height_true_m']:.2f} m  view {row['view_found']}", flush=True)
    print()
    print("| views | cases | cycles found | median cycle error | median stride error | hip RMS | knee RMS | height error (not given) |")
    print("|---|---|---|---|---|---|---|---|")
    for label, view in (("side", "side"), ("oblique 45°", "three-quarter")):
        for camera in ("fixed", "pan"):
            sel = [r for r in rows if r["view"] == view and r["camera"] == camera]
            if not sel:
                continue
            found = [r for r in sel if r["n_cycles"]]
            med = {k: float(np.median([r[k] for r in found])) if found else float("nan")
                   for k in ("cycle_error", "stride_error", "hip_rms_deg", "knee_rms_deg")}
            height = np.median([abs(r["height_estimated_m"] / r["height_true_m"] - 1) for r in sel])
            print(f"| {label}, {camera} camera | {len(sel)} | {sum(r['n_cycles'] for r in sel)} / "
                  f"{sum(r['n_cycles_truth'] for r in sel)} | {_fmt(med['cycle_error'], True)} | "
                  f"{_fmt(med['stride_error'], True)} | {_fmt(med['hip_rms_deg'])}° | {_fmt(med['knee_rms_deg'])}° | "
                  f"{_fmt(height, True)} |")
    print("\n| colour | median ΔE | max ΔE | cases ≤ 12 |")
    print("|---|---|---|---|")
    for name in COLOURS:
        values = np.array([r["delta_e"][name] for r in rows])
        print(f"| {name} | {np.median(values):.1f} | {values.max():.1f} | {int((values <= 12).sum())}/{len(values)} |")
    reid = reidentification(rows)
    print(f"\nrank-1 re-identification among {len({r['walk'] for r in rows})} walks: side {reid['side']:.2f}, "
          f"oblique {reid['oblique']:.2f} (chance {reid['chance']:.2f})")
    figures = [speed(video) for video in speed_videos]
    for line in figures:
        print_speed(line)
    if args.json:
        clean = [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()} for r in rows]
        args.json.write_text(json.dumps({"rows": clean, "reid": reid, "speed": figures}, indent=1))


if __name__ == "__main__":
    main()
