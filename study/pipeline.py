"""The study's only doorway to the other wings: motion (walk checks), renderer (pair videos) and
analysis (recoding, labels, the gait-web, models). Everything here is a thin call into their APIs, so
the web app and its tests do not depend on how those wings work inside.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from analysis.gaitweb import GaitWeb
from analysis.recode import SCREEN_LABELS, LabelRule, recode_series
from motion.errors import GaitwebError

if TYPE_CHECKING:  # the renderer is imported when rendering, not with the web app
    from motion import Motion
    from renderer.avatar import Avatar
    from renderer.jobs import ClipJob, PairJob

MIN_CYCLES = 2
LIKERT_LABELS = {1: SCREEN_LABELS[1], 2: "Left better", 3: "Left slightly better", 4: SCREEN_LABELS[4],
                 5: "Right slightly better", 6: "Right better", 7: SCREEN_LABELS[7]}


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
    per_foot = max((sum(c.foot == foot for c in found) for foot in {c.foot for c in found}), default=0)
    report = {"format": motion.format, "frames": int(motion.n_frames), "fps": float(motion.fps),
              "duration_s": round(motion.n_frames / motion.fps, 3), "cycles": len(found),
              "cycles_one_foot": per_foot,  # what a clip of N cycles needs N of
              "warnings": [str(w) for w in motion.warnings], "content_hash": motion.content_hash()}
    if len(found) < MIN_CYCLES:
        raise UnusableRecording(f"{path.name}: {len(found)} gait cycle(s) found, at least {MIN_CYCLES} are "
                                "needed (is it a straight walk of a few steps?)")
    return report


# Each side of a pair video: about twice the ~464 CSS px a side takes on a desktop page, so it stays sharp
# on high-density screens and on a phone in landscape, where the video uses the full width.
STIMULUS_SIZE = (960, 540)
# The generic avatar's looks: two palettes unlike any default participant; each participant gets the one
# whose shirt is farther from their own, so "own avatar vs generic avatar" never differs only in hair.
GENERIC_PALETTES = (
    {"top": "#e8a33d", "bottom": "#5f5f5f", "hair": "#a8a8a8", "shoes": "#f0f0f0", "hair_style": "none"},
    {"top": "#3f9e5a", "bottom": "#cfc6b0", "hair": "#e3c77a", "shoes": "#5a3a22", "hair_style": "none"},
)


def generic_avatar_for(own: Mapping[str, object]) -> dict:
    """The attributes of the generic avatar shown beside a participant whose avatar is ``own``: a neutral
    body of default height, the same kind of figure as the participant's (``body``), whose shirt colour is
    the generic palette farthest from the participant's."""
    from renderer.avatar import AvatarAttributes, parse_colour

    shirt = np.asarray(parse_colour(str(own.get("top") or AvatarAttributes.top), "top"))
    palette = max(GENERIC_PALETTES, key=lambda p: float(np.linalg.norm(
        np.asarray(parse_colour(p["top"], "top")) - shirt)))
    return {"gender": "neutral", **palette, **({"body": own["body"]} if own.get("body") else {})}


@dataclass(frozen=True)
class RenderContext:
    """What rendering a trial needs: each participant's walk and avatar, clip length in cycles, the size
    of each side of a pair video."""

    walks: Mapping[str, tuple[str, str | None]]  # code → (walk path, asf path or None)
    avatars: Mapping[str, dict]  # code → attributes, or {"glb": path}
    cycles_per_clip: int
    clip_cache: str | None = None  # the renderer's content-addressed clip cache: one clip, many pairs
    size: tuple[int, int] = STIMULUS_SIZE


class RenderProgress:
    """What `render_videos` reports while it works (these do nothing: override what you need)."""

    def start(self, clips: int) -> None:
        """Rendering begins; ``clips`` single-view clips are missing from the clip cache."""

    def clip_done(self) -> None:
        """One more single-view clip is in the cache."""

    def video_done(self, key: str, video: Path) -> None:
        """The trial video ``key`` is ready at ``video`` (a file of the clip cache: link or copy it)."""


class _TrialSources:
    """The motions, avatars and clip jobs of a set of trials, each loaded, built or cut once, so that every
    pair showing the same clip hands the renderer the same job (it renders each clip once)."""

    def __init__(self, context: RenderContext):
        from renderer.scene import RenderSettings

        self.context = context
        width, height = context.size
        self.settings = RenderSettings(width=width, height=height, cycles=context.cycles_per_clip)
        self._walks: dict[str, tuple[Motion, list]] = {}
        self._avatars: dict[str, Avatar] = {}
        self._clips: dict[tuple[str, int, str], ClipJob] = {}

    def walk(self, gait: str) -> tuple[Motion, list]:
        """(motion, its gait cycles in time order); the generic gait is the motion wing's procedural walker."""
        from motion import cycles, walker

        if gait not in self._walks:
            motion = walker.generate_walker(0) if gait == "generic" else load_walk(*self.context.walks[gait])
            self._walks[gait] = motion, sorted(cycles.cycles(motion), key=lambda c: c.start_index)
        return self._walks[gait]

    def motion(self, gait: str, clip: int) -> Motion:
        """Clip ``clip`` of a walk (the renderer's :func:`~renderer.jobs.walk_clip`: section 1's pairs show
        different steps)."""
        from renderer.jobs import walk_clip

        motion, found = self.walk(gait)
        return walk_clip(motion, clip, self.context.cycles_per_clip, found)

    def attributes(self, code: str, owner: str | None) -> dict:
        """Avatar attributes of ``code``; the generic avatar's depend on whose trial it is (``owner``)."""
        if code != "generic":
            return dict(self.context.avatars[code])
        return generic_avatar_for(self.context.avatars.get(owner, {}) if owner else {})

    def avatar(self, code: str, owner: str | None = None) -> Avatar:
        from renderer.gltf import load_glb
        from renderer.specs import attributes_avatar

        attributes = self.attributes(code, owner)
        which = repr(sorted(attributes.items()))
        if which not in self._avatars:
            self._avatars[which] = (load_glb(attributes["glb"]) if "glb" in attributes
                                    else attributes_avatar(attributes))
        return self._avatars[which]

    def clip_job(self, side: Mapping, owner: str | None = None) -> ClipJob:
        from renderer.jobs import ClipJob

        gait, clip, avatar = str(side["gait"]), int(side.get("clip", 0)), str(side["avatar"])
        which = (gait, clip, avatar, owner if avatar == "generic" else None)
        if which not in self._clips:
            self._clips[which] = ClipJob(self.motion(gait, clip), self.avatar(avatar, owner), self.settings,
                                         label=f"{avatar} walks {gait} (clip {clip})")
        return self._clips[which]

    def pair_job(self, spec: Mapping) -> PairJob:
        """The pair video of a trial spec (``left``, ``right`` and ``owner``, whose trial it is)."""
        from renderer.jobs import PairJob

        owner = spec.get("owner")
        return PairJob(self.clip_job(spec["left"], owner), self.clip_job(spec["right"], owner), timing="pad")


def render_videos(specs: Mapping[str, Mapping], context: RenderContext, *, workers: int = 1,
                  progress: RenderProgress | None = None, scheduler: str | None = None,
                  shard: tuple[int, int] | None = None) -> None:
    """Render the synchronized side-by-side video of every trial spec (video key → spec) through the
    renderer's study jobs: each single-view clip once into the clip cache (a temporary one when the context
    has none), on ``workers`` local processes or the Dask cluster at ``scheduler``, then each pair composed
    from cached clips; ``shard=(K, N)`` renders only this node's part (the renderer's partition). A video is
    reported to ``progress.video_done`` as soon as it exists, so an interrupted run keeps what it finished."""
    from renderer.cache import ClipCache
    from renderer.jobs import job_key, render_study_stimuli

    progress = progress or RenderProgress()
    sources = _TrialSources(context)
    waiting: dict[str, list[str]] = {}  # renderer's pair key → trial video keys showing it
    jobs = {}
    for key, spec in specs.items():
        job = sources.pair_job(spec)
        pair = job_key(job)
        waiting.setdefault(pair, []).append(key)
        jobs.setdefault(pair, job)
    with tempfile.TemporaryDirectory(prefix="gaitweb-clips-") as scratch:
        cache = ClipCache(context.clip_cache or scratch)

        def finished(task_key: str) -> None:
            if task_key not in waiting:
                progress.clip_done()
                return
            for key in waiting.pop(task_key):
                progress.video_done(key, cache.video(task_key))

        for pair in [p for p in waiting if cache.has(p)]:
            finished(pair)
        # a shard is cut from every job, rendered or not, so that each node sees the same partition
        todo = list(jobs.values()) if shard else [job for pair, job in jobs.items() if pair in waiting]
        clips = {job_key(side) for job in todo for side in (job.left, job.right)}
        progress.start(sum(not cache.has(c) for c in clips))
        render_study_stimuli(todo, cache.root, workers=workers, finished=finished, scheduler=scheduler, shard=shard)


def forget_rendered(spec: Mapping, context: RenderContext) -> None:
    """Drop a trial's pair video and its two clips from the clip cache, so the next render makes them anew
    (the researcher's "re-render this stimulus")."""
    from renderer.cache import ClipCache
    from renderer.jobs import job_key

    if context.clip_cache is None:
        return
    cache, job = ClipCache(context.clip_cache), _TrialSources(context).pair_job(spec)
    for key in (job_key(job), job_key(job.left), job_key(job.right)):
        cache.video(key).unlink(missing_ok=True)
        cache.poster(key).unlink(missing_ok=True)


def link_or_copy(source: Path, target: Path) -> None:
    """``target`` becomes the file ``source`` (a hard link where the file system allows, else a copy)."""
    target.unlink(missing_ok=True)
    try:
        os.link(source, target)
    except OSError:
        shutil.copyfile(source, target)


def render_trial(spec: Mapping, out_path: Path, context: RenderContext) -> None:
    """Render one trial's synchronized side-by-side video (see `render_videos`) to ``out_path``."""

    class Into(RenderProgress):
        def video_done(self, key: str, video: Path) -> None:
            link_or_copy(video, Path(out_path))

    render_videos({"trial": spec}, context, progress=Into())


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


def gaitweb_png(web: GaitWeb) -> bytes:
    """The analysis wing's picture of the gait-web (paper, Figure 2) as PNG bytes."""
    import io

    from analysis.plots import gaitweb_figure

    buffer = io.BytesIO()
    gaitweb_figure(web).savefig(buffer, format="png", dpi=100, bbox_inches="tight")
    return buffer.getvalue()


def analysis_report(web: GaitWeb) -> str:
    """The analysis wing's HTML report of a gait-web."""
    from analysis.report import build_report

    return build_report(web).html


def train_model(webs: Iterable[GaitWeb], walks: Mapping[str, Mapping[str, tuple[str, str | None]]],
                out_dir: Path) -> tuple[Path, dict]:
    """Train the analysis wing's pair classifier on the merged webs' labels (several studies may repeat codes)
    and each participant's walk (``walks``: study name → code → (walk, asf)); returns the new model version's
    folder (under ``out_dir``) and its card. The walks are linked into a scratch folder, one subfolder per
    study under the subjects' codes, as ``analysis.models.train`` expects."""
    from analysis import models

    webs = list(webs)
    with tempfile.TemporaryDirectory(prefix="gaitweb-train-") as scratch:
        folder = Path(scratch)
        web_path = (webs[0] if len(webs) == 1 else GaitWeb.merge(*webs)).write(folder / "gaitweb.csv")
        for study, codes in walks.items():
            motions = folder / "motions" / (study if models.plain_folder_name(study) else "")
            motions.mkdir(parents=True, exist_ok=True)
            for code, (walk, asf) in codes.items():
                (motions / f"{code}{Path(walk).suffix}").symlink_to(Path(walk).resolve())
                if asf:
                    (motions / Path(asf).name).symlink_to(Path(asf).resolve())
        result = models.train([web_path], folder / "motions", out_dir)
        return result.model_dir, result.card
