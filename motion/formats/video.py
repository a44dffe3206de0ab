"""Ordinary videos (.mp4, .mov, .webm, .avi): frames with their own timestamps, and a person's 2-D/3-D pose
track from MediaPipe's BlazePose (``mediapipe==0.10.14``, the ``gaitweb[video]`` extra; imported on first use
so the motion core stays light).

Phone recordings are portrait or landscape, carry rotation metadata and often a variable frame rate:
frames are decoded with imageio-ffmpeg's ffmpeg (rotation applied, every decoded frame kept once) and timed
by their presentation timestamps from ``ffprobe`` (Debian's ffmpeg); without ffprobe the nominal rate is
used, with a warning. What the pose track means as a walk (scale, up, travel, left/right) is worked out by
:mod:`motion.monocular`; this module only reads.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import warnings
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

import numpy as np

from ..atomic import atomic_path
from ..errors import GaitwebError, MotionFormatError
from ..motion import Motion
from ..names import MEDIAPIPE_POSE_LANDMARKS

VIDEO_EXTENSIONS = (".mp4", ".mov", ".webm", ".avi", ".m4v", ".mkv")
MAX_SIDE = 960           # frames are scaled down to this long side before pose estimation (speed)
SCALE_FILTER = "area"    # ffmpeg's scaler for that
MOTION_GRID = (72, 128)  # grey thumbnails (rows, cols) on which camera motion is measured
MIN_VISIBILITY = 0.5     # MediaPipe visibility from which a landmark counts as seen


@dataclass(frozen=True)
class VideoInfo:
    """A video's decoded frame size (after rotation), rotation, frame times (s from the first frame)."""

    path: Path
    width: int
    height: int
    rotation: int
    times: np.ndarray | None
    nominal_fps: float
    warnings: tuple[str, ...] = ()

    @property
    def scaled_size(self) -> tuple[int, int]:
        """(width, height) of the frames handed to the pose model: long side at most :data:`MAX_SIDE`,
        even numbers."""
        factor = min(1.0, MAX_SIDE / max(self.width, self.height))
        return (max(2, int(round(self.width * factor / 2)) * 2), max(2, int(round(self.height * factor / 2)) * 2))

    def frame_step(self, rate_hz: float | None) -> int:
        """Every how many frames one is kept so that at least ``rate_hz`` remain (rate from the median frame
        interval: 60 fps at 25 Hz → every 2nd, 30 Hz left); 1 (every frame) for None."""
        if rate_hz is None:
            return 1
        if not rate_hz > 0:
            raise GaitwebError(f"pose rate {rate_hz:g} Hz must be positive")
        if self.times is not None and len(self.times) > 1:
            rate = 1.0 / max(float(np.median(np.diff(self.times))), 1e-6)
        else:
            rate = self.nominal_fps
        return max(1, int(rate // rate_hz))


@dataclass
class PoseTrack:
    """Per-frame pose of the one person MediaPipe follows.

    ``image`` (F, 33, 3): x, y in pixels of the scaled frame and the landmark's visibility (0–1);
    ``world`` (F, 33, 3): MediaPipe's metric "world" landmarks (centred between the hips, camera axes:
    x right, y down, z away from the camera); NaN where no person was found (``found`` False).
    ``brightness`` (F,) mean luma 0–255; ``thumbnails`` (F, 72, 128) grey frames for measuring camera motion
    (see :func:`phase_shifts`). ``frame_step``: frame k of the track is frame k × frame_step of the video
    (1 unless the pose rate was lowered, see :func:`track_pose`).
    """

    source: str
    times: np.ndarray
    size: tuple[int, int]
    image: np.ndarray
    world: np.ndarray
    found: np.ndarray
    brightness: np.ndarray
    thumbnails: np.ndarray
    landmarks: tuple[str, ...] = MEDIAPIPE_POSE_LANDMARKS
    warnings: list[str] = field(default_factory=list)
    frame_step: int = 1

    @property
    def n_frames(self) -> int:
        return len(self.times)


def _ffprobe(path: Path) -> dict | None:
    """ffprobe's stream and packet timing of the first video stream, or None without ffprobe."""
    exe = shutil.which("ffprobe")
    if exe is None:
        return None
    cmd = [exe, "-v", "error", "-select_streams", "v:0", "-show_entries",
           "stream=width,height,avg_frame_rate,r_frame_rate:stream_side_data=rotation:stream_tags=rotate"
           ":packet=pts_time,flags", "-of", "json", str(path)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        reason = (done.stderr.strip().splitlines() or ["unreadable"])[-1]
        raise MotionFormatError(f"not a readable video: {reason}", path)
    return json.loads(done.stdout or "{}")


def _rate(text: str | None) -> float:
    try:
        num, _, den = (text or "0/1").partition("/")
        return float(num) / float(den or 1)
    except (ValueError, ZeroDivisionError):
        return 0.0


def probe_video(path: str | PathLike) -> VideoInfo:
    """Size, rotation and frame timestamps of a video file (see the module notes)."""
    path = Path(path)
    if not path.is_file():
        raise MotionFormatError("no such file" if not path.exists() else "not a regular file", path)
    probe = _ffprobe(path)
    notes: list[str] = []
    if probe is None:
        import imageio_ffmpeg

        try:
            reader = imageio_ffmpeg.read_frames(str(path))
            meta = next(reader)
            reader.close()
        except (OSError, RuntimeError, StopIteration) as err:
            raise MotionFormatError(f"not a readable video: {str(err).splitlines()[0] if str(err) else err}",
                                    path) from None
        width, height = meta["source_size"] if "source_size" in meta else meta["size"]
        rotation, fps, times = int(meta.get("rotate", 0) or 0), float(meta.get("fps") or 0), None
        notes.append(f"ffprobe not found: frames timed at the nominal {fps:g} Hz (variable frame rate "
                        "not handled; install ffmpeg)")
    else:
        streams = probe.get("streams") or []
        if not streams:
            raise MotionFormatError("no video stream", path)
        stream = streams[0]
        width, height = int(stream.get("width") or 0), int(stream.get("height") or 0)
        rotation = 0
        for side in stream.get("side_data_list") or []:
            rotation = int(side.get("rotation", rotation) or 0)
        rotation = rotation or int((stream.get("tags") or {}).get("rotate", 0) or 0)
        fps = _rate(stream.get("avg_frame_rate")) or _rate(stream.get("r_frame_rate"))
        pts = [float(p["pts_time"]) for p in probe.get("packets") or [] if p.get("pts_time") not in (None, "N/A")]
        times = np.sort(np.array(pts)) if pts else None
        if times is not None:
            times = times - times[0]
    if width <= 0 or height <= 0:
        raise MotionFormatError("video stream has no frame size", path)
    if rotation % 180:
        width, height = height, width
    return VideoInfo(path, width, height, rotation % 360, times, fps, tuple(notes))


def iter_frames(info: VideoInfo, step: int = 1) -> Iterator[np.ndarray]:
    """Yield the video's frames as (height, width, 3) uint8 RGB arrays at :attr:`VideoInfo.scaled_size`,
    rotated upright, every decoded frame once (no duplication or dropping to a nominal rate), or with
    ``step`` > 1 every step-th of them in presentation order (frames 0, step, 2 step, …)."""
    import imageio_ffmpeg

    width, height = info.scaled_size
    select = f"select=not(mod(n\\,{step}))," if step > 1 else ""
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-nostdin", "-i", str(info.path), "-map", "0:v:0",
           "-fps_mode", "passthrough", "-vf", f"{select}scale={width}:{height}:flags={SCALE_FILTER}", "-f",
           "rawvideo", "-pix_fmt", "rgb24", "-"]
    frame_bytes = width * height * 3
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        try:
            while True:
                buffer = proc.stdout.read(frame_bytes)
                if len(buffer) < frame_bytes:
                    break
                yield np.frombuffer(buffer, np.uint8).reshape(height, width, 3)
        finally:
            proc.stdout.close()
            error = proc.stderr.read().decode("utf-8", "replace").strip()
            proc.kill()
    if proc.returncode not in (0, -9) and error:
        raise MotionFormatError(f"video decoding failed: {error.splitlines()[-1]}", info.path)


def read_ahead(frames: Iterator[np.ndarray]) -> Iterator[np.ndarray]:
    """The same frames, each next one fetched in a thread while the caller works on the current one: the
    pipe from ffmpeg holds less than a frame, so without this ffmpeg decodes only while the pose model
    waits; with it, decoding runs on the second core in parallel with the model."""
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="decode") as pool:
        try:
            pending = pool.submit(next, frames, None)
            while (frame := pending.result()) is not None:
                pending = pool.submit(next, frames, None)
                yield frame
        finally:
            if not pending.cancel():
                pending.exception()  # let the fetch in flight finish before the decoder is closed
            frames.close()


def _pose_model():
    """MediaPipe's BlazePose (full model, the one its wheel ships), in video (tracking) mode."""
    os.environ.setdefault("GLOG_minloglevel", "2")  # MediaPipe's C++ start-up chatter
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # protobuf's deprecation notes
            from mediapipe.python.solutions import pose as mp_pose
    except ImportError as err:
        raise GaitwebError("capture from video needs the pose model: pip install 'gaitweb[video]' "
                           f"(mediapipe==0.10.14); {err}") from None
    return mp_pose.Pose(static_image_mode=False, model_complexity=1, smooth_landmarks=False,
                        enable_segmentation=False, min_detection_confidence=0.5, min_tracking_confidence=0.5)


def _grey_thumbnail(frame: np.ndarray) -> np.ndarray:
    rows, cols = MOTION_GRID
    h, w = frame.shape[:2]
    ys = (np.arange(rows) * h) // rows
    xs = (np.arange(cols) * w) // cols
    return frame[ys][:, xs].mean(axis=2, dtype=np.float32)


def phase_shifts(thumbnails: np.ndarray, ignore: np.ndarray | None = None) -> np.ndarray:
    """(F, 2) shift (dx, dy, thumbnail pixels) of each grey thumbnail from the previous one by phase
    correlation (first row 0); one batched FFT over all frames. ``ignore`` (F, rows, cols) masks what
    should not count (the walker), filled with each frame's mean."""
    if len(thumbnails) < 2:
        return np.zeros((len(thumbnails), 2))
    rows, cols = thumbnails.shape[1:]
    window = np.outer(np.hanning(rows), np.hanning(cols)).astype(np.float32)
    centred = thumbnails - thumbnails.mean(axis=(1, 2), keepdims=True)
    if ignore is not None:
        ignore = ignore | np.roll(ignore, 1, axis=0)  # the walker's place in either frame of a pair
        centred = np.where(ignore, 0.0, centred)
    spectra = np.fft.rfft2(centred * window)
    cross = spectra[1:] * np.conj(spectra[:-1])
    cross /= np.maximum(np.abs(cross), 1e-9)
    surface = np.fft.irfft2(cross, s=(rows, cols))
    peak = surface.reshape(len(surface), -1).argmax(axis=1)
    dy, dx = np.unravel_index(peak, (rows, cols))
    dy = np.where(dy > rows // 2, dy - rows, dy)
    dx = np.where(dx > cols // 2, dx - cols, dx)
    return np.vstack([[0.0, 0.0], np.stack([dx, dy], axis=1).astype(float)])


def track_pose(path: str | PathLike, *, progress: bool = False, pose_rate_hz: float | None = None) -> PoseTrack:
    """Run the pose model over every frame of a video (a tqdm bar with ``progress``), or with
    ``pose_rate_hz`` over every k-th frame that keeps at least that rate (:meth:`VideoInfo.frame_step`).

    Posing a 60 fps video at 30 Hz halves the cost, but it is not the default: the model's tracking region
    follows the legs less closely at 30 Hz (docs/capture.md: the one 60 fps clip lost its one clean cycle)."""
    info = probe_video(path)
    step = info.frame_step(pose_rate_hz)
    width, height = info.scaled_size
    model = _pose_model()
    image, world, brightness, thumbs = [], [], [], []
    empty = np.full((len(MEDIAPIPE_POSE_LANDMARKS), 3), np.nan)
    wanted = info.times[::step] if info.times is not None else None
    from tqdm import tqdm

    with model, tqdm(total=None if wanted is None else len(wanted), unit="frame", desc=f"capture {info.path.name}",
                     disable=not progress, leave=False) as bar, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # protobuf's deprecation notes, once per process
        for frame in read_ahead(iter_frames(info, step)):
            result = model.process(frame)
            if result.pose_landmarks is None:
                image.append(empty)
                world.append(empty)
            else:
                image.append([(p.x * width, p.y * height, p.visibility) for p in result.pose_landmarks.landmark])
                world.append([(p.x, p.y, p.z) for p in result.pose_world_landmarks.landmark])
            brightness.append(float(frame[::4, ::4].mean()))
            thumbs.append(_grey_thumbnail(frame))
            bar.update()
    n = len(image)
    if n == 0:
        raise MotionFormatError("the video has no decodable frame", info.path)
    notes = list(info.warnings)
    times = wanted
    if times is None or len(times) != n:
        if times is not None:
            notes.append(f"{len(times)} timestamps for {n} decoded frames: frames timed at the nominal "
                            f"{info.nominal_fps:g} Hz")
        if not info.nominal_fps > 0:
            raise MotionFormatError("the video gives neither frame timestamps nor a frame rate", info.path)
        times = np.arange(n) * step / info.nominal_fps
    image_arr = np.asarray(image, dtype=np.float64)
    return PoseTrack(
        source=str(info.path),
        times=np.asarray(times, dtype=np.float64),
        size=(width, height),
        image=image_arr,
        world=np.asarray(world, dtype=np.float64),
        found=np.isfinite(image_arr[:, 0, 0]),
        brightness=np.asarray(brightness),
        thumbnails=np.stack(thumbs),
        warnings=notes,
        frame_step=step,
    )


def read_video(path: str | PathLike, *, height: float | None = None, view: str = "auto",
               progress: bool = False):
    """A walking person's motion from a video: one position-only Motion per stretch where the person is
    seen, in the walker frame (see :func:`motion.monocular.track_to_motions`)."""
    from ..monocular import track_to_motions

    return track_to_motions(track_pose(path, progress=progress), height=height, view=view)


def capture_document(motions: list[Motion]) -> dict:
    """The captured walk as the documented Kinect JSON form (docs/kinect-json.md): ``space`` "world"
    (walker frame, metres, Y up), ``sensor`` "kinect" (the generic one: no field of view), canonical joint names, ``[x, y, z, state]`` per joint, ``t`` in seconds
    from the video's first frame (stretches apart in time become the reader's segments). The capture's
    findings ride along under ``capture`` and ``warnings`` (ignored by the reader)."""
    if not motions:
        raise GaitwebError("nothing captured to write")
    names = motions[0].skeleton.names
    frames = []
    for motion in motions:
        if motion.skeleton.names != names:
            raise GaitwebError("captured stretches must share one skeleton")
        state = motion.tracking if motion.tracking is not None else np.full(motion.positions.shape[:2], 2)
        lost = ~np.isfinite(motion.positions).all(axis=2)
        values = np.concatenate([np.where(lost[..., None], 0.0, np.round(motion.positions, 5)),
                                 np.where(lost, 0, state)[..., None]], axis=2)
        start = float(motion.meta.get("start_s", 0.0))
        for t, row in zip(start + motion.times, values.tolist(), strict=True):
            frames.append({"t": round(float(t), 6), "joints": {n: [*v[:3], int(v[3])] for n, v in zip(names, row,
                                                                                                 strict=True)}})
    notes = list(dict.fromkeys(w for m in motions for w in m.warnings))
    return {"sensor": "kinect", "fps": motions[0].fps, "units": "m", "space": "world", "source": "video",
            "capture": [m.meta.get("capture", {}) for m in motions], "warnings": notes, "frames": frames}


def write_capture_json(motions: list[Motion], path: str | PathLike) -> None:
    """Write :func:`capture_document` to ``path`` atomically."""
    document = capture_document(motions)
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as out:
        json.dump(document, out, separators=(",", ":"), default=_json_default)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


__all__ = ["capture_document", "write_capture_json", "VIDEO_EXTENSIONS", "PoseTrack", "VideoInfo", "iter_frames", "phase_shifts", "probe_video",
           "read_ahead", "read_video", "track_pose"]
