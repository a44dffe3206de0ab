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
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
from PIL import Image

from motion.atomic import atomic_path as _atomic_path
from motion.errors import GaitwebError

CRF = 20
PRESET = "veryfast"


class VideoError(GaitwebError):
    """A video could not be written, read or composed."""


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """:func:`motion.atomic.atomic_path` (same extension, renamed in only on success), creating the
    target's folder first: a cache's ``<k[:2]>`` folders appear on their first write."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _atomic_path(path, suffix) as tmp:
        yield tmp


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


def _size_and_fps(path: str | os.PathLike) -> tuple[tuple[int, int], float]:
    """Frame size (width, height) and frame rate from one open of the video (one ``ffmpeg -i`` run)."""
    reader = imageio.get_reader(path, format="FFMPEG")
    try:
        meta = reader.get_meta_data()
    finally:
        reader.close()
    return tuple(meta["size"]), float(meta["fps"])


def frame_count(path: str | os.PathLike) -> int:
    """Number of video frames, from the container index (ffprobe) or, without ffprobe, by decoding."""
    ffprobe = shutil.which("ffprobe")
    if ffprobe is not None:
        result = subprocess.run([ffprobe, "-v", "error", "-select_streams", "v:0", "-show_entries",
                                 "stream=nb_frames", "-of", "csv=p=0", str(path)], capture_output=True, text=True)
        if result.returncode == 0 and result.stdout.strip().isdigit():
            return int(result.stdout.strip())
    import imageio_ffmpeg

    return int(imageio_ffmpeg.count_frames_and_secs(str(path))[0])


def compose_side_by_side(left: str | os.PathLike, right: str | os.PathLike, path: str | os.PathLike,
                         timing: str = "pad") -> int:
    """Stack two single-view clips left | right into one pair video with a single ffmpeg run (decode
    both, hstack, encode; no raw frames through Python). ``pad`` holds the shorter clip's last frame,
    ``trim`` cuts the longer; returns the pair's frame count."""
    import imageio_ffmpeg

    if timing not in ("pad", "trim"):
        raise VideoError(f"timing {timing!r} must be 'pad' or 'trim'")
    (size_left, fps_left), (size_right, fps_right) = _size_and_fps(left), _size_and_fps(right)
    if size_left != size_right:
        raise VideoError(f"{path}: clips differ in size ({size_left} vs {size_right})")
    if abs(fps_left - fps_right) > 1e-3:
        raise VideoError(f"{path}: clips differ in frame rate ({fps_left} vs {fps_right} fps)")
    counts = [frame_count(left), frame_count(right)]
    n = max(counts) if timing == "pad" else min(counts)
    pads = [n - c if c < n else 0 for c in counts]
    graph = (f"[0:v]tpad=stop_mode=clone:stop={pads[0]}[a];[1:v]tpad=stop_mode=clone:stop={pads[1]}[b];"
             f"[a][b]hstack=inputs=2,trim=end_frame={n},setpts=PTS-STARTPTS[v]")
    with atomic_path(path) as tmp:
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-i", str(left), "-i", str(right),
               "-filter_complex", graph, "-map", "[v]", "-c:v", "libx264", "-crf", str(CRF), "-preset", PRESET,
               "-pix_fmt", "yuv420p", "-r", f"{fps_left:g}", "-movflags", "+faststart", str(tmp)]
        result = subprocess.run(cmd, capture_output=True, text=True)
        if result.returncode != 0:
            raise VideoError(f"{path}: ffmpeg could not compose the pair: {result.stderr.strip()[-300:]}")
    return n


def compose_posters(left: str | os.PathLike, right: str | os.PathLike, path: str | os.PathLike) -> None:
    """A pair's poster: the two clips' posters side by side."""
    frames = [np.asarray(Image.open(p).convert("RGB")) for p in (left, right)]
    write_poster(np.concatenate(frames, axis=1), path)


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
