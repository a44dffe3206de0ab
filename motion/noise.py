"""A Kinect-v2-like capture of any motion: what a depth sensor would have recorded of a walk.

:func:`kinect_capture` resamples to 30 Hz, takes the 25 joint positions of the Kinect v2 body (placed the way
the sensor places them: hip joints wider and lower than a mocap hip centre, SpineBase between the hips, the
head joint at the head's centre), and adds the sensor's errors:

* jitter: temporally correlated noise (first-order autoregressive, correlation time ``jitter_tau_s``) with
  standard deviation ``jitter_m``, 1.5 × larger on the distal joints and, in camera space, along depth;
* inferred joints (tracking state 1): episodes on distal joints with 3 × the jitter and a bias that holds
  for the episode, as when the sensor guesses an occluded hand or foot; an episode carries down its limb
  (a guessed ankle guesses the foot too) and the guessed part moves as one piece, its bone lengths kept;
  with a camera, also every limb joint hidden behind the torso (the far arm and leg in a side view);
* dropouts (state 0): episodes where a joint is not tracked and its position is frozen (``dropout="freeze"``,
  as exports usually write it) or missing (``dropout="nan"``);
* with a ``camera``: positions in the sensor's camera space (+X to the sensor's left, +Y up, +Z out of the
  lens), and joints outside the field of view (70.6° × 60°) or the depth range (0.5–4.5 m) not tracked, so
  the readers' walker-frame conversion and out-of-view detection are exercised; the capture starts and
  ends where the sensor first and last sees the pelvis (``meta["start_s"]``).

:func:`motion.formats.kinect.write_kinect_csv` writes such a capture as a wide CSV table and
:func:`~motion.formats.kinect.write_kinect_json` in the documented JSON form (``write_capture`` picks by
extension; the writers live with the reader and are re-exported here for existing callers);
:func:`motion.formats.kinect.read_kinect` reads both back.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import lfilter

from .capture import SENSORS
from .errors import GaitwebError
from .formats.kinect import write_capture, write_kinect_csv, write_kinect_json
from .motion import INFERRED, NOT_TRACKED, TRACKED, Motion
from .skeleton import Skeleton

__all__ = ["KINECT_V2_JOINTS", "Camera", "NoiseModel", "camera_preset", "kinect_body", "kinect_capture",
           "write_capture", "write_kinect_csv", "write_kinect_json"]

KINECT_V2_JOINTS: tuple[tuple[str, str | None], ...] = (
    ("SpineBase", None), ("SpineMid", "SpineBase"), ("SpineShoulder", "SpineMid"), ("Neck", "SpineShoulder"),
    ("Head", "Neck"),
    ("ShoulderLeft", "SpineShoulder"), ("ElbowLeft", "ShoulderLeft"), ("WristLeft", "ElbowLeft"),
    ("HandLeft", "WristLeft"), ("HandTipLeft", "HandLeft"), ("ThumbLeft", "WristLeft"),
    ("ShoulderRight", "SpineShoulder"), ("ElbowRight", "ShoulderRight"), ("WristRight", "ElbowRight"),
    ("HandRight", "WristRight"), ("HandTipRight", "HandRight"), ("ThumbRight", "WristRight"),
    ("HipLeft", "SpineBase"), ("KneeLeft", "HipLeft"), ("AnkleLeft", "KneeLeft"), ("FootLeft", "AnkleLeft"),
    ("HipRight", "SpineBase"), ("KneeRight", "HipRight"), ("AnkleRight", "KneeRight"), ("FootRight", "AnkleRight"),
)
_DISTAL = ("Wrist", "Hand", "Thumb", "Ankle", "Foot")
KINECT_DEPTH_RANGE_M = (0.5, 4.5)
OCCLUSION_DEPTH_M, OCCLUSION_WIDTH_M = 0.08, 0.15


@dataclass(frozen=True)
class Camera:
    """A depth sensor placed in the walker frame: lens at ``position``, looking at ``target`` (metres)."""

    position: tuple[float, float, float]
    target: tuple[float, float, float]

    def rotation(self) -> np.ndarray:
        """Rows: the camera's X (sensor's left), Y (up) and Z (viewing direction) in walker coordinates."""
        z = np.subtract(self.target, self.position).astype(np.float64)
        z /= np.linalg.norm(z)
        x = np.cross([0.0, 1.0, 0.0], z)
        if np.linalg.norm(x) < 1e-9:
            raise GaitwebError("camera: looking straight up or down leaves its left/right undefined")
        x /= np.linalg.norm(x)
        return np.stack([x, np.cross(z, x), z])

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """Walker-frame points (..., 3) in camera space."""
        return (points - np.asarray(self.position)) @ self.rotation().T


def _walk_axis(pelvis_path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(forward, centre) of a walk's pelvis path (F, 3, finite) on the floor: ``forward`` the unit principal direction
    of the path, pointed the way the last pass goes (from the point farthest from the end toward the end),
    ``centre`` the middle of the path's extent along it. For a straight walk that is start → end and the
    midpoint; for a walk there and back (Andersson's semicircle, a corridor) start and end nearly coincide
    and say nothing about the direction, while the principal axis still runs along the passes."""
    path = pelvis_path[:, [0, 2]]
    mean = path.mean(axis=0)
    _, _, axes = np.linalg.svd(path - mean, full_matrices=False)
    axis = axes[0]
    last_pass = path[-1] - path[np.argmax(np.linalg.norm(path - path[-1], axis=1))]
    if last_pass @ axis < 0:
        axis = -axis
    along = (path - mean) @ axis
    centre = mean + axis * (along.min() + along.max()) / 2
    return np.array([axis[0], 0.0, axis[1]]), np.array([centre[0], 0.0, centre[1]])


def camera_preset(name: str, pelvis_path: np.ndarray) -> Camera:
    """A camera for a walk whose pelvis follows ``pelvis_path`` (F, 3), placed by the path's principal
    direction (:func:`_walk_axis`): ``front`` (the walker comes toward the sensor and stops 1 m short of it,
    as in the UCalgary recordings), ``side`` (4 m to the walker's left of the middle of the path, the passes
    crossing the view) or ``oblique`` (the walker approaches at 45°, ending 1.7 m from the sensor)."""
    known = pelvis_path[np.isfinite(pelvis_path).all(axis=1)]
    if len(known) < 2:
        raise GaitwebError("camera preset: the walk's pelvis path has fewer than two known frames")
    forward, middle = _walk_axis(known)
    end = known[-1].copy()
    left = np.cross([0.0, 1.0, 0.0], forward)
    lens_height = 0.8
    if name == "front":
        position = end + 1.0 * forward
        target = end - 2.5 * forward
    elif name == "side":
        position = middle + 4.0 * left
        target = middle.copy()
    elif name == "oblique":
        position = end + 1.2 * forward + 1.2 * left
        target = end - 2.0 * forward
    else:
        raise GaitwebError(f"unknown camera preset {name!r} (front, side, oblique)")
    position[1], target[1] = lens_height, 0.7
    return Camera(tuple(position), tuple(target))


@dataclass(frozen=True)
class NoiseModel:
    """Error levels of the simulated sensor (metres, seconds; rates are episodes per joint per second)."""

    jitter_m: float = 0.02
    jitter_tau_s: float = 0.1
    chain_correlation: float = 0.8
    inferred_rate: float = 0.1
    inferred_mean_s: float = 0.2
    inferred_bias_m: float = 0.04
    dropout_rate: float = 0.02
    dropout_mean_s: float = 0.1
    dropout: str = "freeze"

    def __post_init__(self) -> None:
        if min(self.jitter_m, self.inferred_rate, self.dropout_rate, self.inferred_bias_m) < 0:
            raise GaitwebError("Kinect noise levels and rates must not be negative")
        if not 0 <= self.chain_correlation < 1:
            raise GaitwebError(f"chain_correlation must be in [0, 1), not {self.chain_correlation}")
        if self.jitter_tau_s <= 0 or self.inferred_mean_s <= 0 or self.dropout_mean_s <= 0:
            raise GaitwebError("Kinect noise time constants must be positive")
        if self.dropout not in ("freeze", "nan"):
            raise GaitwebError(f"dropout must be 'freeze' or 'nan', not {self.dropout!r}")


def _canonical_positions(motion: Motion) -> dict[str, np.ndarray]:
    """World trajectories (F, 3) of the canonical joints the Kinect body is built from."""
    sk = motion.skeleton
    needed = ["pelvis", "neck", "head"] + [f"{s}_{p}" for s in ("left", "right")
                                           for p in ("hip", "knee", "ankle", "shoulder", "elbow")]
    sk.require(*needed, context="Kinect capture")
    pos = motion.world_positions()
    out = {c: pos[:, j] for c, j in sk.canonical.items()}
    for side in ("left", "right"):
        out.setdefault(f"{side}_wrist", out.get(f"{side}_hand", out[f"{side}_elbow"]))
    return out


def kinect_body(motion: Motion) -> tuple[list[str], np.ndarray]:
    """Kinect v2 joint names and their noise-free positions (F, 25, 3) for ``motion``."""
    c = _canonical_positions(motion)
    height = motion.skeleton.height()
    mid_hips = (c["left_hip"] + c["right_hip"]) / 2
    spine_mid = (c.get("spine", mid_hips) + c.get("chest", c["neck"])) / 2
    up = np.array([0.0, 1.0, 0.0])
    forward = motion.walking_direction()
    joints = {"SpineBase": mid_hips + 0.01 * height * up, "SpineMid": spine_mid, "SpineShoulder": c["neck"],
              "Neck": c["neck"] + 0.35 * (c["head"] - c["neck"]), "Head": c["head"] + 0.5 * (c["head"] - c["neck"])}
    for side, name in (("left", "Left"), ("right", "Right")):
        hip = c[f"{side}_hip"]
        ankle = c[f"{side}_ankle"]
        joints[f"Hip{name}"] = mid_hips + 1.3 * (hip - mid_hips) - 0.02 * height * up
        joints[f"Knee{name}"] = c[f"{side}_knee"]
        joints[f"Ankle{name}"] = ankle
        toe = c.get(f"{side}_toe")
        joints[f"Foot{name}"] = toe if toe is not None else ankle + 0.06 * height * forward
        wrist, elbow = c[f"{side}_wrist"], c[f"{side}_elbow"]
        along = (wrist - elbow) / np.maximum(np.linalg.norm(wrist - elbow, axis=1, keepdims=True), 1e-9)
        joints[f"Shoulder{name}"] = c[f"{side}_shoulder"]
        joints[f"Elbow{name}"] = elbow
        joints[f"Wrist{name}"] = wrist
        joints[f"Hand{name}"] = wrist + 0.04 * height * along
        joints[f"HandTip{name}"] = wrist + 0.1 * height * along
        joints[f"Thumb{name}"] = wrist + 0.035 * height * along + 0.02 * height * forward
    names = [n for n, _ in KINECT_V2_JOINTS]
    return names, np.stack([joints[n] for n in names], axis=1)


def _episodes(rng: np.random.Generator, shape: tuple[int, int], rate_per_frame: np.ndarray,
              mean_frames: float) -> np.ndarray:
    """Boolean (F, J) mask of episodes starting at ``rate_per_frame`` (J,) with geometric lengths."""
    frames, joints = shape
    mask = np.zeros(shape, bool)
    starts = np.argwhere(rng.random(shape) < rate_per_frame[None, :])
    lengths = rng.geometric(1.0 / max(mean_frames, 1.0), size=len(starts))
    for (f, j), n in zip(starts, lengths, strict=True):     # a few dozen episodes, not frames
        mask[f:f + n, j] = True
    return mask


def _correlated_noise(rng: np.random.Generator, shape: tuple[int, ...], fps: float, tau_s: float) -> np.ndarray:
    """Stationary unit-variance first-order autoregressive noise along axis 0, correlation time ``tau_s``."""
    a = np.exp(-1.0 / (fps * tau_s))
    drive = rng.standard_normal(shape)
    drive[1:] *= np.sqrt(1 - a * a)
    return lfilter([1.0], [1.0, -a], drive, axis=0)


def kinect_capture(motion: Motion, *, seed: int = 0, jitter_m: float = 0.02, dropout_rate: float = 0.02,
                   inferred_rate: float = 0.1, dropout: str = "freeze", fps: float = 30.0,
                   camera: Camera | str | None = None, noise: NoiseModel | None = None) -> Motion:
    """A noisy Kinect-v2-like capture of ``motion`` (see the module notes): a position-only Motion with the
    25 Kinect v2 joints, ``tracking`` states, ``fps`` (30 Hz), ``format="kinect-v2"``, in the walker frame
    or, with ``camera`` (a :class:`Camera` or a preset name, see :func:`camera_preset`), in camera space.
    ``noise`` overrides the individual error arguments."""
    model = noise or NoiseModel(jitter_m=jitter_m, dropout_rate=dropout_rate, inferred_rate=inferred_rate,
                                dropout=dropout)
    if fps <= 0:
        raise GaitwebError(f"capture frame rate must be positive, got {fps}")
    rng = np.random.default_rng(seed)
    sampled = motion.resampled(fps) if abs(motion.fps - fps) > 1e-9 else motion
    names, clean = kinect_body(sampled)
    frames, joints = clean.shape[:2]
    if isinstance(camera, str):
        camera = camera_preset(camera, sampled.pelvis_trajectory())
    points = camera.to_camera(clean) if camera is not None else clean.copy()
    distal = np.array([any(k in n for k in _DISTAL) for n in names])
    scale = np.where(distal, 1.5, 1.0)[None, :, None] * np.array([1.0, 1.0, 1.5 if camera else 1.0])
    parents = [-1 if p is None else names.index(p) for _, p in KINECT_V2_JOINTS]
    jitter = _along_chain(_correlated_noise(rng, points.shape, fps, model.jitter_tau_s), parents, model.chain_correlation)
    points += model.jitter_m * scale * jitter
    tracking = np.full((frames, joints), TRACKED, dtype=np.int8)
    # inferred episodes: distal joints (and knees/elbows at a third of the rate) with a bias held per episode
    weight = np.where(distal, 1.0, np.where([("Knee" in n or "Elbow" in n) for n in names], 1 / 3, 0.0))
    episodes = _episodes(rng, (frames, joints), weight * model.inferred_rate / fps, model.inferred_mean_s * fps)
    inferred = _down_the_limbs(episodes, parents, names)
    if camera is not None:
        inferred |= _occluded(points, names)
    bias = rng.normal(0.0, model.inferred_bias_m, (joints, 3))
    extra = 2.0 * model.jitter_m * _along_chain(_correlated_noise(rng, points.shape, fps, model.jitter_tau_s),
                                                parents, model.chain_correlation)
    points = np.where(inferred[..., None], points + _chain_offsets(bias, inferred, parents, names) + extra, points)
    tracking[inferred] = INFERRED
    lost = _episodes(rng, (frames, joints), np.where(distal, 1.0, 0.3) * model.dropout_rate / fps,
                     model.dropout_mean_s * fps)
    body = slice(0, frames)
    if camera is not None:
        unseen = _outside_view(points)
        lost |= unseen
        seen = np.flatnonzero(~unseen[:, 0])       # the sensor reports a body only while it sees its pelvis
        if not len(seen):
            raise GaitwebError("Kinect capture: the camera never sees the walker's pelvis")
        body = slice(int(seen[0]), int(seen[-1]) + 1)
    tracking[lost] = NOT_TRACKED
    points = _drop(points[body], lost[body], model.dropout)
    tracking, clean = tracking[body], clean[body]
    rest = np.nanmedian(clean - clean[:, np.maximum(parents, 0)], axis=0)
    rest[0] = np.nanmedian(clean[:, 0], axis=0)
    skeleton = Skeleton(names, np.array(parents), rest)
    meta = {"sensor": "kinect-v2", "space": "camera" if camera is not None else "walker",
            "capture_of": motion.source, "noise": asdict(model) | {"seed": seed},
            "camera": None if camera is None else asdict(camera), "start_s": body.start / fps}
    return Motion(skeleton, fps, positions=points, tracking=tracking, format="kinect-v2",
                  source=f"kinect_capture({motion.source or 'motion'}, seed={seed})", meta=meta)


def _occluded(points: np.ndarray, names: list[str]) -> np.ndarray:
    """(F, J) limb joints hidden behind the torso as the sensor sees it (camera-space points): farther than
    the torso by ``OCCLUSION_DEPTH_M``, within ``OCCLUSION_WIDTH_M`` of it across the image and between the
    hips and the shoulders in height; the sensor infers those."""
    torso = points[:, names.index("SpineMid")]
    low, high = points[:, names.index("SpineBase"), 1], points[:, names.index("SpineShoulder"), 1]
    behind = points[..., 2] - torso[:, None, 2] > OCCLUSION_DEPTH_M
    across = np.abs(points[..., 0] - torso[:, None, 0]) < OCCLUSION_WIDTH_M
    level = (points[..., 1] > np.minimum(low, high)[:, None] - 0.05) & (points[..., 1] < np.maximum(low, high)[:, None])
    limbs = np.array([not n.startswith(("Spine", "Neck", "Head")) for n in names])
    return behind & across & level & limbs[None, :]


def _outside_view(points: np.ndarray) -> np.ndarray:
    """(F, J) joints outside the Kinect v2 field of view or depth range (camera-space points)."""
    depth = points[..., 2]
    near, far = KINECT_DEPTH_RANGE_M
    return (depth < near) | (depth > far) | SENSORS["kinect-v2"].outside_view(points)


def _along_chain(noise: np.ndarray, parents: list[int], correlation: float) -> np.ndarray:
    """Unit noise (F, J, 3) made to follow the skeleton: each joint's error is ``correlation`` × its parent's
    plus an independent part (variance kept at 1). A sensor fits one body, so neighbouring joints err
    together: bone lengths of real Kinect v2 walks vary by 1–2 cm (median absolute deviation of the
    ankle → foot length in the UCalgary files), not the 4–7 cm that independent jitter gives."""
    out = noise.copy()
    own = np.sqrt(1.0 - correlation**2)
    for j, parent in enumerate(parents):   # parents come first in KINECT_V2_JOINTS: 25 joints, not frames
        if parent >= 0:
            out[:, j] = correlation * out[:, parent] + own * noise[:, j]
    return out


def _limb_children(parents: list[int], names: list[str]) -> list[tuple[int, int]]:
    """(joint, parent) pairs of the limbs below a knee or an elbow, parents first (``KINECT_V2_JOINTS`` order)."""
    limb = [not n.startswith(("Spine", "Neck", "Head", "Hip", "Shoulder")) for n in names]
    return [(j, p) for j, p in enumerate(parents) if p >= 0 and limb[j] and limb[p]]


def _down_the_limbs(episodes: np.ndarray, parents: list[int], names: list[str]) -> np.ndarray:
    """Inferred episodes (F, J) carried down each limb: a sensor that guesses an ankle (elbow) guesses the
    foot (forearm and hand) hanging from it too, as real Kinect exports mark them."""
    out = episodes.copy()
    for j, parent in _limb_children(parents, names):     # 25 joints, parents first: not a per-frame loop
        out[:, j] |= out[:, parent]
    return out


def _chain_offsets(bias: np.ndarray, inferred: np.ndarray, parents: list[int], names: list[str]) -> np.ndarray:
    """Biases (F, J, 3) of inferred joints: a joint inferred with its parent takes the parent's, so a guessed
    limb is shifted as one piece and keeps its bone lengths (an ankle biased alone stretched the 9–14 cm
    ankle → foot bone by up to 14 cm, which the reader rightly cuts); any other inferred joint its own."""
    out = np.where(inferred[..., None], bias[None], 0.0)
    for j, parent in _limb_children(parents, names):     # 25 joints, parents first: not a per-frame loop
        both = (inferred[:, j] & inferred[:, parent])[:, None]
        out[:, j] = np.where(both, out[:, parent], out[:, j])
    return out


def _drop(points: np.ndarray, lost: np.ndarray, mode: str) -> np.ndarray:
    """Lost joints frozen at their last tracked position (or at the first one seen), or NaN."""
    out = points.copy()
    if mode == "nan":
        out[lost] = np.nan
        return out
    frames = np.arange(len(points))[:, None]
    last_good = np.maximum.accumulate(np.where(lost, -1, frames), axis=0)
    first_good = np.argmax(~lost, axis=0)
    source = np.where(last_good < 0, first_good[None, :], last_good)
    return np.take_along_axis(points, source[..., None], axis=0)
