"""An avatar from the video the walk was captured from: height (given or estimated), build, limb proportions
and the colours of skin, hair, top, trousers and shoes, written as the renderer's avatar attributes
(:class:`renderer.avatar.AvatarAttributes`) with a preview image (the avatar beside a frame of the video) for
the researcher to check and correct.

Colours are sampled at the landmarks' regions (face, above the head, torso and upper arms, thighs and
shins, feet) in frames spread over the video where those landmarks are seen, and combined robustly: the
per-channel median in CIE Lab of every sample (shadows, the background showing through a small patch and
motion blur are outvoted). Build comes from the shoulder and hip widths relative to height; gender is not
guessed (``neutral``: the researcher sets it).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from motion.atomic import atomic_path
from motion.errors import NotEnoughDataError
from motion.formats.video import MIN_VISIBILITY, PoseTrack, iter_frames, probe_video

from .avatar import AvatarAttributes

N_FRAMES = 24                  # frames the colours are sampled in
PATCH_SHARE = 0.012            # half-size of a sampled patch, as a share of the body's image height
# shoulder width / height of slim (0) and heavy (1) builds (biacromial breadth ≈ 0.23–0.26 H; model widths)
BUILD_RANGE = (0.19, 0.27)
REGIONS: dict[str, tuple[tuple[str, str, float], ...]] = {
    # attribute → points on segments (landmark a, landmark b, position from a to b); "up" = above the head
    "skin": (("nose", "mouth_left", 0.5), ("nose", "mouth_right", 0.5), ("left_eye", "mouth_left", 0.5),
             ("right_eye", "mouth_right", 0.5)),
    "top": (("left_shoulder", "left_hip", 0.3), ("right_shoulder", "right_hip", 0.3),
            ("left_shoulder", "right_hip", 0.4), ("right_shoulder", "left_hip", 0.4),
            ("left_shoulder", "left_elbow", 0.35), ("right_shoulder", "right_elbow", 0.35)),
    "bottom": (("left_hip", "left_knee", 0.5), ("right_hip", "right_knee", 0.5),
               ("left_knee", "left_ankle", 0.45), ("right_knee", "right_ankle", 0.45)),
    "shoes": (("left_heel", "left_foot_index", 0.5), ("right_heel", "right_foot_index", 0.5)),
}


# ----------------------------------------------------------------------------- colour science
def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """CIE L*a*b* (D65) of sRGB colours in 0–1, shape (..., 3)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    xyz = linear @ np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]).T
    xyz /= np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], axis=-1)


def lab_to_srgb(lab: np.ndarray) -> np.ndarray:
    """sRGB (0–1, clipped) of CIE L*a*b* (D65) colours, shape (..., 3)."""
    lab = np.asarray(lab, dtype=np.float64)
    fy = (lab[..., 0] + 16) / 116
    f = np.stack([fy + lab[..., 1] / 500, fy, fy - lab[..., 2] / 200], axis=-1)
    xyz = np.where(f > 6 / 29, f ** 3, 3 * (6 / 29) ** 2 * (f - 4 / 29)) * np.array([0.95047, 1.0, 1.08883])
    linear = xyz @ np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]]).T
    linear = np.clip(linear, 0, 1)
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)


def delta_e(a: str | np.ndarray, b: str | np.ndarray) -> float:
    """CIE76 ΔE between two colours (hex strings or sRGB 0–1)."""
    return float(np.linalg.norm(srgb_to_lab(_rgb(a)) - srgb_to_lab(_rgb(b))))


def _rgb(colour: str | np.ndarray) -> np.ndarray:
    if isinstance(colour, str):
        text = colour.lstrip("#")
        return np.array([int(text[i:i + 2], 16) for i in (0, 2, 4)]) / 255.0
    return np.asarray(colour, dtype=np.float64)


def _hex(rgb: np.ndarray) -> str:
    return "#" + "".join(f"{int(round(255 * float(c))):02x}" for c in np.clip(rgb, 0, 1))


# ----------------------------------------------------------------------------- sampling
@dataclass(frozen=True)
class AvatarEstimate:
    """Avatar attributes estimated from a video, the measurements behind them and how many samples each
    colour rests on."""

    attributes: AvatarAttributes
    height_given: bool
    measurements: dict
    samples: dict

    def as_dict(self) -> dict:
        return {"attributes": asdict(self.attributes), "height_given": self.height_given,
                "measurements": self.measurements, "samples": self.samples}


def _points(track: PoseTrack, frames: np.ndarray, attribute: str) -> tuple[np.ndarray, np.ndarray]:
    """(frames, points, 2) pixel positions of an attribute's sample points and (frames, points) whether
    their landmarks are seen."""
    index = {n: i for i, n in enumerate(track.landmarks)}
    if attribute == "hair":  # above the ears, along the neck → head line, plus the crown seen from the side
        ears = track.image[frames][:, [index["left_ear"], index["right_ear"]]]
        shoulders = track.image[frames][:, [index["left_shoulder"], index["right_shoulder"]], :2].mean(axis=1)
        centre = ears[:, :, :2].mean(axis=1)
        up = centre - shoulders
        up /= np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-6)
        head = np.linalg.norm(ears[:, 0, :2] - ears[:, 1, :2], axis=1)
        size = np.maximum(np.linalg.norm(centre - shoulders, axis=1) * 0.45, head)
        points = np.stack([centre + up * (size * k)[:, None] for k in (0.55, 0.7)], axis=1)
        seen = np.repeat((ears[:, :, 2] >= MIN_VISIBILITY).any(axis=1)[:, None], 2, axis=1)
        return points, seen
    specs = REGIONS[attribute]
    a = track.image[frames][:, [index[s[0]] for s in specs]]
    b = track.image[frames][:, [index[s[1]] for s in specs]]
    t = np.array([s[2] for s in specs])[None, :, None]
    points = a[:, :, :2] * (1 - t) + b[:, :, :2] * t
    seen = (a[:, :, 2] >= MIN_VISIBILITY) & (b[:, :, 2] >= MIN_VISIBILITY)
    return points, seen


def _sample_frames(track: PoseTrack) -> np.ndarray:
    """Up to :data:`N_FRAMES` frame indices spread over the frames with a well-seen person."""
    visibility = np.nan_to_num(track.image[:, :, 2]).mean(axis=1)
    good = np.flatnonzero(track.found & (visibility >= np.quantile(visibility[track.found], 0.3)))
    if len(good) == 0:
        raise NotEnoughDataError(f"{track.source}: no frame shows the person well enough for an avatar")
    return good[np.linspace(0, len(good) - 1, min(N_FRAMES, len(good))).round().astype(int)]


def sample_colours(track: PoseTrack, video: str | os.PathLike) -> tuple[dict[str, str], dict[str, int]]:
    """Median Lab colour of each attribute's regions over the sampled frames (one more decoding pass)."""
    frames = _sample_frames(track)
    wanted = {int(f): k for k, f in enumerate(frames)}
    body = np.nanmedian(np.nanmax(track.image[frames, :, 1], axis=1) - np.nanmin(track.image[frames, :, 1], axis=1))
    half = max(1, int(round(PATCH_SHARE * body)))
    offsets = np.arange(-half, half + 1)
    attributes = ("skin", "hair", "top", "bottom", "shoes")
    located = {a: _points(track, frames, a) for a in attributes}
    samples: dict[str, list[np.ndarray]] = {a: [] for a in attributes}
    for index, frame in enumerate(iter_frames(probe_video(video), track.frame_step)):
        if index not in wanted:
            continue
        k = wanted[index]
        h, w = frame.shape[:2]
        for attribute, (points, seen) in located.items():
            centres = np.round(points[k][seen[k]]).astype(int)
            if not len(centres):
                continue
            ys = np.clip(centres[:, 1, None, None] + offsets[None, :, None], 0, h - 1)
            xs = np.clip(centres[:, 0, None, None] + offsets[None, None, :], 0, w - 1)
            samples[attribute].append(frame[ys, xs].reshape(-1, 3))
        if index >= frames[-1]:
            break
    colours, counts = {}, {}
    for attribute, parts in samples.items():
        if not parts:
            continue
        pixels = np.concatenate(parts) / 255.0
        colours[attribute] = _hex(lab_to_srgb(np.median(srgb_to_lab(pixels), axis=0)))
        counts[attribute] = int(len(pixels))
    return colours, counts


def estimate_avatar(track: PoseTrack, video: str | os.PathLike, *, height: float | None = None) -> AvatarEstimate:
    """Avatar attributes of the person in ``video`` (its pose ``track``); ``height`` in metres if known."""
    from motion.monocular import stature

    found = track.world[track.found]
    if not len(found):
        raise NotEnoughDataError(f"{track.source}: no person found for an avatar")
    estimated = stature(found, track)
    person = float(height) if height is not None else estimated
    index = {n: i for i, n in enumerate(track.landmarks)}

    def width(a: str, b: str) -> float:
        return float(np.nanmedian(np.linalg.norm(found[:, index[a]] - found[:, index[b]], axis=1)))

    scale = person / estimated
    shoulders, hips = width("left_shoulder", "right_shoulder") * scale, width("left_hip", "right_hip") * scale
    legs = np.mean([width(f"{s}_hip", f"{s}_knee") + width(f"{s}_knee", f"{s}_ankle") for s in ("left", "right")])
    arms = np.mean([width(f"{s}_shoulder", f"{s}_elbow") + width(f"{s}_elbow", f"{s}_wrist")
                    for s in ("left", "right")])
    lo, hi = BUILD_RANGE
    build = float(np.clip((shoulders / person - lo) / (hi - lo), 0.0, 1.0))
    colours, counts = sample_colours(track, video)
    attributes = AvatarAttributes(height=float(np.clip(person, 1.0, 2.3)), build=round(build, 2), **colours)
    measurements = {"height_m": person, "height_estimated_m": estimated, "shoulder_width_m": shoulders,
                    "hip_width_m": hips, "leg_length_m": float(legs * scale), "arm_length_m": float(arms * scale),
                    "leg_share": float(legs * scale / person)}
    return AvatarEstimate(attributes, height is not None, measurements, counts)


def write_avatar(estimate: AvatarEstimate, path: str | os.PathLike) -> None:
    """The estimate as JSON (``attributes`` are what ``--avatar default:…`` and the study take)."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(estimate.as_dict(), indent=2), encoding="utf-8")




def write_preview(estimate: AvatarEstimate, motion, video: str | os.PathLike, path: str | os.PathLike,
                  height_px: int = 360) -> None:
    """A PNG of the estimated avatar (the figure its ``body`` names) walking the captured ``motion`` beside
    the video frame it mirrors (the middle of the walk), for the researcher to compare and correct."""
    from PIL import Image

    from .clips import prepare_motion
    from .scene import Actor, RenderSettings, render_frames
    from .specs import attributes_avatar

    settings = RenderSettings(width=2 * (height_px * 2 // 3), height=height_px, fps=motion.fps, view="side")
    avatar = attributes_avatar(estimate.attributes)
    posed = prepare_motion(motion, avatar, settings)
    middle = posed.n_frames // 2
    rendered = list(render_frames([Actor(avatar, posed[middle:middle + 2])], settings))[0]  # run to its end: a
    # suspended renderer frees its GL texture (a MakeHuman body's) only at interpreter exit, too late
    info = probe_video(video)
    times = info.times if info.times is not None else np.arange(10**6) / info.nominal_fps
    target = float(motion.meta.get("start_s", 0.0)) + middle / posed.fps
    wanted = int(np.argmin(np.abs(times - target)))
    frame = next(f for i, f in enumerate(iter_frames(info)) if i >= wanted)
    picture = Image.fromarray(frame)
    picture = picture.resize((max(1, round(picture.width * height_px / picture.height)), height_px))
    sheet = Image.new("RGB", (picture.width + rendered.shape[1], height_px), (255, 255, 255))
    sheet.paste(picture, (0, 0))
    sheet.paste(Image.fromarray(rendered), (picture.width, 0))
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")


__all__ = ["AvatarEstimate", "delta_e", "estimate_avatar", "lab_to_srgb", "sample_colours", "srgb_to_lab",
           "write_avatar", "write_preview"]
