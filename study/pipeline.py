"""The study's only doorway to the other wings: motion (walk checks), renderer (pair videos) and
analysis (recoding, labels, the gait-web, models). Everything here is a thin call into their APIs, so
the web app and its tests do not depend on how those wings work inside.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from analysis.gaitweb import GaitWeb
from analysis.recode import QUESTIONS, SCREEN_LABELS, LabelRule, recode_series
from motion.errors import GaitwebError

MIN_CYCLES = 2
LIKERT_LABELS = {1: SCREEN_LABELS[1], 2: "Left better", 3: "Left slightly better", 4: SCREEN_LABELS[4],
                 5: "Right slightly better", 6: "Right better", 7: SCREEN_LABELS[7]}
QUESTION_TEXT = {"q1": QUESTIONS["Q1"], "q2": QUESTIONS["Q2"]}


class UnusableRecording(GaitwebError):
    """A participant's walk cannot be used for stimuli (unreadable, too short, no gait cycles)."""


def check_avatar(attributes: Mapping[str, object], where: str) -> dict:
    """Validated avatar attributes (renderer's rules), as a plain dict for the database."""
    from renderer.avatar import AvatarAttributes

    try:
        parsed = AvatarAttributes.from_mapping(dict(attributes))
    except GaitwebError as err:
        raise GaitwebError(f"{where}: {err}") from None
    return {k: v for k, v in vars(parsed).items() if v not in ("", None)}


def inspect_walk(path: Path, asf: Path | None = None) -> dict:
    """Read a walk and report what the stimuli need: cycles found, duration, warnings, content hash.

    Raises ``UnusableRecording`` when fewer than ``MIN_CYCLES`` gait cycles are found.
    """
    from motion import cycles, io

    motion = io.load(path, asf=asf) if asf is not None else io.load(path)
    found = cycles.cycles(motion)
    report = {"format": motion.format, "frames": int(len(motion.world_positions())),
              "fps": float(motion.fps), "duration_s": round(len(motion.world_positions()) / motion.fps, 3),
              "cycles": len(found), "warnings": [str(w) for w in motion.warnings],
              "content_hash": motion.content_hash()}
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


def render_trial(spec: Mapping, out_path: Path, context: RenderContext) -> None:
    """Render one trial's synchronized side-by-side video through the renderer."""
    from motion import cycles, io, walker
    from renderer import avatar as avatars
    from renderer import clips

    def clip_of(side: Mapping):
        if side["gait"] == "generic":
            motion = walker.generate_walker(0)
        else:
            walk, asf = context.walks[side["gait"]]
            motion = io.load(Path(walk), asf=Path(asf)) if asf else io.load(Path(walk))
        found = cycles.cycles(motion)
        start = min(side.get("clip", 0), max(len(found) - context.cycles_per_clip, 0))
        chosen = found[start:start + context.cycles_per_clip] or found
        return motion[chosen[0].start_index:chosen[-1].end_index]

    def avatar_of(code: str):
        if code == "generic":
            return avatars.default_avatar({})
        spec_ = context.avatars[code]
        return avatars.load_glb(spec_["glb"]) if "glb" in spec_ else avatars.default_avatar(spec_)

    left, right = spec["left"], spec["right"]
    if left["avatar"] == right["avatar"]:
        clips.render_pair(clip_of(left), clip_of(right), avatar_of(left["avatar"]), out_path)
    else:
        clips.render_pair(clip_of(left), clip_of(right), (avatar_of(left["avatar"]),
                                                          avatar_of(right["avatar"])), out_path)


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
    return GaitWeb.from_records(records, study=study)


def train_model(web: GaitWeb, walks: Mapping[str, tuple[str, str | None]], out_path: Path) -> dict:
    """Train the pair classifier on the web's labels with each subject's walk; returns the model card."""
    from analysis import models

    return models.train_from_gaitweb(web, walks, out_path)
