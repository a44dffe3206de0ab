"""The study's only doorway to the other wings: motion (walk checks), renderer (pair videos) and
analysis (recoding, labels, the gait-web, models). Everything here is a thin call into their APIs, so
the web app and its tests do not depend on how those wings work inside.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from analysis.gaitweb import GaitWeb
from analysis.recode import QUESTIONS, SCREEN_LABELS, LabelRule, recode_series
from motion.errors import GaitwebError

MIN_CYCLES = 2
CLIP_LEAD_IN_S = 0.25
LIKERT_LABELS = {1: SCREEN_LABELS[1], 2: "Left better", 3: "Left slightly better", 4: SCREEN_LABELS[4],
                 5: "Right slightly better", 6: "Right better", 7: SCREEN_LABELS[7]}
QUESTION_TEXT = {"q1": QUESTIONS["Q1"], "q2": QUESTIONS["Q2"]}


class UnusableRecording(GaitwebError):
    """A participant's walk cannot be used for stimuli (unreadable, too short, no gait cycles)."""


def check_avatar(attributes: Mapping[str, object]) -> dict:
    """Avatar attributes validated by the renderer's rules, as a plain dict for the database."""
    from renderer.avatar import AvatarAttributes

    parsed = AvatarAttributes.from_mapping(dict(attributes))
    return {k: v for k, v in vars(parsed).items() if v not in ("", None)}


def load_walk(path: str | Path, asf: str | Path | None = None):
    """A participant's walk through the motion wing's readers (BVH, AMC + ASF, Kinect exports)."""
    from motion import io

    return io.load(Path(path), asf=Path(asf)) if asf else io.load(Path(path))


def inspect_walk(path: Path, asf: Path | None = None) -> dict:
    """Read a walk and report what the stimuli need: cycles found, duration, warnings, content hash.

    Raises ``UnusableRecording`` when fewer than ``MIN_CYCLES`` gait cycles are found.
    """
    from motion import cycles

    motion = load_walk(path, asf)
    found = cycles.cycles(motion)
    report = {"format": motion.format, "frames": int(motion.n_frames), "fps": float(motion.fps),
              "duration_s": round(motion.n_frames / motion.fps, 3), "cycles": len(found),
              "warnings": [str(w) for w in motion.warnings], "content_hash": motion.content_hash()}
    if len(found) < MIN_CYCLES:
        raise UnusableRecording(f"{path.name}: {len(found)} gait cycle(s) found, at least {MIN_CYCLES} are "
                                "needed (is it a straight walk of a few steps?)")
    return report


@dataclass(frozen=True)
class RenderContext:
    """What rendering a trial needs: each participant's walk and avatar, clip length in cycles."""

    walks: Mapping[str, tuple[str, str | None]]  # code → (walk path, asf path or None)
    avatars: Mapping[str, dict]  # code → attributes, or {"glb": path}
    cycles_per_clip: int
    clip_cache: str | None = None  # the renderer's content-addressed clip cache: one clip, many pairs


def render_trial(spec: Mapping, out_path: Path, context: RenderContext) -> None:
    """Render one trial's synchronized side-by-side video through the renderer.

    Clip ``i`` of a walk starts at its ``i``-th gait cycle (so section 1's pairs show different steps) and
    lasts ``cycles_per_clip`` cycles; the generic gait is the motion wing's procedural walker.
    """
    from motion import cycles, walker
    from renderer import avatar as avatars
    from renderer import clips, video
    from renderer.gltf import load_glb
    from renderer.scene import RenderSettings

    settings = RenderSettings(cycles=context.cycles_per_clip)

    def motion_of(side: Mapping):
        motion = walker.generate_walker(0) if side["gait"] == "generic" else load_walk(*context.walks[side["gait"]])
        found = sorted(cycles.cycles(motion), key=lambda c: c.start_index)
        first = min(int(side.get("clip", 0)), max(len(found) - context.cycles_per_clip, 0))
        if not first:
            return motion
        # Start a little before the chosen cycle so that its first event is still detected; a walk too
        # short for that keeps its first cycle.
        later = motion[max(found[first].start_index - int(CLIP_LEAD_IN_S * motion.fps), 0):]
        return later if cycles.cycles(later) else motion

    def avatar_of(code: str):
        if code == "generic":
            return avatars.default_avatar({})
        attributes = context.avatars[code]
        return load_glb(attributes["glb"]) if "glb" in attributes else avatars.default_avatar(attributes)

    left, right = spec["left"], spec["right"]
    if left["avatar"] == right["avatar"]:
        clips.render_pair(motion_of(left), motion_of(right), avatar_of(left["avatar"]), out_path, settings,
                          cache=context.clip_cache, poster=None)
        return
    with tempfile.TemporaryDirectory(prefix="gaitweb-trial-") as scratch:
        halves = [Path(scratch) / "left.mp4", Path(scratch) / "right.mp4"]
        for side, half in zip((left, right), halves, strict=True):
            clips.render_clip(motion_of(side), avatar_of(side["avatar"]), half, settings, poster=None)
        video.compose_side_by_side(halves[0], halves[1], out_path, timing="pad")


def recoded_and_labels(tidy: pd.DataFrame) -> pd.DataFrame:
    """Add ``recoded`` and ``label`` (Q2 rows, the paper's rule) to Likert rows of the tidy table."""
    likert = tidy["question"].isin(["Q1", "Q2"])
    tidy["recoded"] = pd.Series(pd.NA, index=tidy.index, dtype="Int64")
    tidy["label"] = pd.Series(pd.NA, index=tidy.index, dtype="Int64")
    if likert.any():
        recoded = recode_series(tidy.loc[likert, "response"], tidy.loc[likert, "own_side"])
        tidy.loc[likert, "recoded"] = recoded
        q2 = likert & (tidy["question"] == "Q2")
        tidy.loc[q2, "label"] = LabelRule("Q2").label_series(tidy.loc[q2, "recoded"].astype(int))
    return tidy


def gaitweb(records: Iterable[Mapping[str, object]], study: str) -> GaitWeb:
    """The gait-web of a study's section-2 answers."""
    records = list(records)
    if not records:
        raise GaitwebError(f"study {study!r}: no answers to section-2 pairs yet, so no gait-web")
    return GaitWeb.from_records(records, study=study)


def analysis_report(web: GaitWeb) -> str:
    """The analysis wing's HTML report of a gait-web."""
    from analysis.report import build_report

    return build_report(web).html


def train_model(web: GaitWeb, walks: Mapping[str, tuple[str, str | None]], out_dir: Path) -> tuple[Path, dict]:
    """Train the analysis wing's pair classifier on the web's labels and each subject's walk; returns the
    new model version's folder (under ``out_dir``) and its card. The walks are linked into a scratch folder under the subjects' codes, as it expects."""
    from analysis import models

    with tempfile.TemporaryDirectory(prefix="gaitweb-train-") as scratch:
        folder = Path(scratch)
        web_path = web.write(folder / "gaitweb.csv")
        motions = folder / "motions"
        motions.mkdir()
        for code, (walk, asf) in walks.items():
            (motions / f"{code}{Path(walk).suffix}").symlink_to(Path(walk).resolve())
            if asf:
                (motions / Path(asf).name).symlink_to(Path(asf).resolve())
        result = models.train([web_path], motions, out_dir)
        return result.model_dir, result.card
