"""``gaitweb capture``: a person's walk (and, on request, their avatar) from an ordinary video.

The motion core reads the video and rebuilds the walk (:mod:`motion.formats.video`, :mod:`motion.monocular`);
this module ties it to what the renderer adds (the avatar estimated from the same frames) and writes the
results atomically: nothing is written unless the whole capture succeeded.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from motion import Motion
from motion.cycles import find_cycles
from motion.errors import GaitwebError, NotEnoughDataError
from motion.formats.video import PoseTrack, track_pose, write_capture_json
from motion.monocular import track_to_motions


@dataclass
class CaptureResult:
    """What a capture found: the walk's stretches, their clean gait cycles, the pose track and warnings."""

    source: str
    output: Path | None
    track: PoseTrack
    motions: list[Motion]
    cycle_durations: list[float]
    warnings: list[str] = field(default_factory=list)
    avatar_path: Path | None = None
    preview_path: Path | None = None
    avatar: object | None = None  # renderer.avatar_from_video.AvatarEstimate when asked for

    @property
    def capture(self) -> dict:
        return self.motions[0].meta["capture"]

    def report_lines(self) -> list[str]:
        """Human-readable summary, one finding per line."""
        c = self.capture
        seen = int(self.track.found.sum())
        lines = [f"{self.source}: person found in {seen} of {self.track.n_frames} frames, "
                 f"{len(self.motions)} stretch(es), {sum(m.n_frames for m in self.motions)} frames at "
                 f"{self.motions[0].fps:.3g} Hz",
                 f"  height {c['height_m']:.2f} m ({'given' if c['height_given'] else 'not given: the model prior'}), "
                 f"view {c['view']} ({c['view_angle_deg']:.0f}° from the camera axis)"]
        turns = [t for m in self.motions for t in m.meta["capture"]["turns"]]
        if turns:
            lines.append("  turns: " + ", ".join(f"{t['degrees']:+.0f}° at {t['start_s']:.1f}–{t['end_s']:.1f} s"
                                                  for t in turns))
        if self.cycle_durations:
            lines.append(f"  gait cycles: {len(self.cycle_durations)}, median {np.median(self.cycle_durations):.2f} s")
        else:
            lines.append("  gait cycles: none")
        lines.extend(f"  warning: {w}" for w in self.warnings)
        if self.output is not None:
            lines.append(f"  walk written to {self.output}")
        if self.avatar_path is not None:
            lines.append(f"  avatar written to {self.avatar_path} (preview {self.preview_path})")
        return lines


def _cycle_durations(motions: list[Motion]) -> list[float]:
    durations = []
    for motion in motions:
        try:
            durations.extend(c.duration_s for c in find_cycles(motion).cycles)
        except GaitwebError:
            continue
    return durations


def capture_video(video: str | os.PathLike, output: str | os.PathLike | None = None, *, height: float | None = None,
                  view: str = "auto", progress: bool = False, avatar: str | os.PathLike | None = None,
                  preview: str | os.PathLike | None = "auto", body: str = "capsule",
                  age: float | None = None) -> CaptureResult:
    """Capture the walk in ``video``; write it to ``output`` (walk .json) when given, and with ``avatar`` the
    avatar estimated from the same video (attributes .json, preview PNG beside it unless ``preview`` is
    None), as the figure ``body`` (``age`` shapes a MakeHuman body), which the preview shows."""
    path = Path(video)
    for target in (output, avatar):
        if target is not None and Path(target).suffix.lower() != ".json":
            raise GaitwebError(f"{target}: the captured walk and avatar are written as .json")
    track = track_pose(path, progress=progress)
    if not track.found.any():
        raise NotEnoughDataError(f"{path}: no person found in any of its {track.n_frames} frames")
    motions = track_to_motions(track, height=height, view=view)
    warnings = list(dict.fromkeys(w for m in motions for w in m.warnings))
    result = CaptureResult(str(path), Path(output) if output is not None else None, track, motions,
                           _cycle_durations(motions), warnings)
    if avatar is not None:
        from .avatar_from_video import estimate_avatar, write_avatar, write_preview

        estimate = estimate_avatar(track, path, height=height)
        estimate = replace(estimate, attributes=replace(estimate.attributes, body=body, age=age))
        result.avatar_path = Path(avatar)
        result.preview_path = Path(avatar).with_suffix(".png") if preview == "auto" else (
            Path(preview) if preview else None)
        if result.preview_path is not None:
            write_preview(estimate, max(motions, key=lambda m: m.n_frames), path, result.preview_path)
        write_avatar(estimate, avatar)
        result.avatar = estimate
    if output is not None:
        write_capture_json(motions, output)
    return result
