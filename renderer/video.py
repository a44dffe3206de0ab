"""Video files: H.264 MP4 (yuv420p, +faststart) written atomically, decoding, side-by-side pairs, posters
and an ffprobe summary.

imageio-ffmpeg resizes frames to a multiple of ``macro_block_size`` (16 by default: 360 → 368), so we
pass 2, which every even size satisfies. Files are written to a temporary name in the target folder and
renamed into place, so a killed job never leaves a truncated video under the final name.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
from PIL import Image

from motion.errors import GaitwebError

CRF = 20
PRESET = "veryfast"


class VideoError(GaitwebError):
    """A video could not be written, read or composed."""


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside ``path`` (same extension, so tools pick the format) and rename it
    onto ``path`` only when the block finishes without error."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_video(frames: Iterable[np.ndarray], path: str | os.PathLike, fps: float) -> int:
    """Encode RGB uint8 frames (all the same even size) as H.264 yuv420p MP4; returns the frame count."""
    count = 0
    with atomic_path(path) as tmp:
        writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=None,
                                    pixelformat="yuv420p", macro_block_size=2,
                                    output_params=["-crf", str(CRF), "-preset", PRESET, "-movflags", "+faststart"],
                                    ffmpeg_log_level="error")
        try:
            for frame in frames:
                if frame.shape[0] % 2 or frame.shape[1] % 2:
                    raise VideoError(f"{path}: frame size {frame.shape[1]}x{frame.shape[0]} must be even")
                writer.append_data(frame)
                count += 1
        finally:
            writer.close()
        if count == 0:
            raise VideoError(f"{path}: no frames to write")
    return count


def read_frames(path: str | os.PathLike) -> np.ndarray:
    """All frames (F, H, W, 3) uint8 of a video."""
    try:
        reader = imageio.get_reader(path, format="FFMPEG")
    except Exception as err:
        raise VideoError(f"{path}: cannot open video: {err}") from err
    try:
        frames = np.stack([np.asarray(f) for f in reader])
    finally:
        reader.close()
    return frames


def video_fps(path: str | os.PathLike) -> float:
    reader = imageio.get_reader(path, format="FFMPEG")
    try:
        return float(reader.get_meta_data()["fps"])
    finally:
        reader.close()


def match_length(left: np.ndarray, right: np.ndarray, timing: str = "pad") -> tuple[np.ndarray, np.ndarray]:
    """Give two frame stacks the same length: ``pad`` holds the shorter one's last frame, ``trim`` cuts the
    longer one."""
    if timing not in ("pad", "trim"):
        raise VideoError(f"timing {timing!r} must be 'pad' or 'trim'")
    n = max(len(left), len(right)) if timing == "pad" else min(len(left), len(right))

    def fit(frames: np.ndarray) -> np.ndarray:
        if len(frames) >= n:
            return frames[:n]
        return np.concatenate([frames, np.repeat(frames[-1:], n - len(frames), axis=0)])

    return fit(left), fit(right)


def compose_side_by_side(left: str | os.PathLike, right: str | os.PathLike, path: str | os.PathLike,
                         timing: str = "pad", poster: str | os.PathLike | None = None) -> int:
    """Decode two single-view clips, stack them left | right frame by frame and encode the pair video."""
    a, b = read_frames(left), read_frames(right)
    if a.shape[1:] != b.shape[1:]:
        raise VideoError(f"{path}: clips differ in size ({a.shape[2]}x{a.shape[1]} vs {b.shape[2]}x{b.shape[1]})")
    fps_a, fps_b = video_fps(left), video_fps(right)
    if abs(fps_a - fps_b) > 1e-3:
        raise VideoError(f"{path}: clips differ in frame rate ({fps_a} vs {fps_b} fps)")
    a, b = match_length(a, b, timing)
    pair = np.concatenate([a, b], axis=2)
    if poster is not None:
        write_poster(pair[len(pair) // 2], poster)
    return write_video(pair, path, fps_a)


def write_poster(frame: np.ndarray, path: str | os.PathLike) -> None:
    """Still image (PNG or JPEG by extension) shown before the video plays."""
    path = Path(path)
    with atomic_path(path) as tmp:
        Image.fromarray(frame).save(tmp, format="JPEG" if path.suffix.lower() in (".jpg", ".jpeg") else "PNG",
                                    **({"quality": 90} if path.suffix.lower() in (".jpg", ".jpeg") else {}))


def probe(path: str | os.PathLike) -> dict:
    """Codec, pixel format, size, frame count, frame rate and duration of a video's first stream (ffprobe)."""
    ffprobe = shutil.which("ffprobe")
    if ffprobe is None:
        raise VideoError("ffprobe not found; install: apt-get install ffmpeg")
    cmd = [ffprobe, "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
           "stream=codec_name,pix_fmt,width,height,nb_read_frames,avg_frame_rate:format=duration",
           "-of", "json", str(path)]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise VideoError(f"{path}: ffprobe failed: {result.stderr.strip()}")
    info = json.loads(result.stdout)
    stream, fmt = info["streams"][0], info.get("format", {})
    num, _, den = stream["avg_frame_rate"].partition("/")
    return {"codec": stream["codec_name"], "pix_fmt": stream["pix_fmt"], "width": int(stream["width"]),
            "height": int(stream["height"]), "frames": int(stream["nb_read_frames"]),
            "fps": float(num) / float(den or 1), "duration": float(fmt.get("duration", "nan"))}


def faststart(path: str | os.PathLike) -> bool:
    """True when the MP4's index (moov) comes before the media data (mdat), so browsers start at once."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    moov, mdat = head.find(b"moov"), head.find(b"mdat")
    return moov != -1 and (mdat == -1 or moov < mdat)
