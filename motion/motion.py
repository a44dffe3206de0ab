"""Motion: a skeleton animated by local joint rotations and a root path, or by joint positions only.

Glossary (arrays are float64, metres, seconds, radians; Y up, right-handed):
    F  frames, J  joints
    rotations            (F, J, 4)  local joint rotations as quaternions, scipy's (x, y, z, w) order
    root_positions       (F, 3)     root joint position in world space
    local_translations   (F, J, 3)  optional per-frame offsets from the parent (BVH position channels on
                                    non-root joints); absent = the skeleton's rest offsets
    positions            (F, J, 3)  world joint positions of position-only (sensor) data
    tracking             (F, J)     sensor tracking state: 0 not tracked, 1 inferred, 2 tracked
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .errors import GaitwebError
from .quaternions import forward_chain, normalize_quaternions, quat_to_matrix
from .skeleton import Skeleton

if TYPE_CHECKING:  # scipy is imported where rotations are composed: reading and FK need numpy only
    from scipy.spatial.transform import Rotation

TRACKED, INFERRED, NOT_TRACKED = 2, 1, 0


@dataclass(eq=False)
class Motion:
    """An animated skeleton; see the module glossary for the arrays.

    Exactly one of ``rotations`` (rotational motion, with ``root_positions``) or ``positions``
    (position-only sensor data) is set. ``warnings`` lists every glitch a reader trimmed or inferred.
    """

    skeleton: Skeleton
    fps: float
    rotations: np.ndarray | None = None
    root_positions: np.ndarray | None = None
    positions: np.ndarray | None = None
    local_translations: np.ndarray | None = None
    tracking: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    source: str | None = None
    format: str = "memory"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.fps > 0 and np.isfinite(self.fps)):
            raise GaitwebError(f"motion frame rate must be positive, got {self.fps}")
        J = self.skeleton.n_joints
        if (self.rotations is None) == (self.positions is None):
            raise GaitwebError("a Motion needs either rotations or positions (not both)")
        if self.rotations is not None:
            self.rotations = np.asarray(self.rotations, dtype=np.float64)
            F = self.rotations.shape[0]
            if self.rotations.shape != (F, J, 4):
                raise GaitwebError(f"rotations shape {self.rotations.shape} != (frames, {J}, 4)")
            if self.root_positions is None:
                self.root_positions = np.broadcast_to(self.skeleton.offsets[0], (F, 3)).copy()
            self.root_positions = np.asarray(self.root_positions, dtype=np.float64)
            if self.root_positions.shape != (F, 3):
                raise GaitwebError(f"root_positions shape {self.root_positions.shape} != ({F}, 3)")
            if self.local_translations is not None:
                self.local_translations = np.asarray(self.local_translations, dtype=np.float64)
                if self.local_translations.shape != (F, J, 3):
                    raise GaitwebError("local_translations shape must be (frames, joints, 3)")
        else:
            self.positions = np.asarray(self.positions, dtype=np.float64)
            F = self.positions.shape[0]
            if self.positions.shape != (F, J, 3):
                raise GaitwebError(f"positions shape {self.positions.shape} != (frames, {J}, 3)")
        if self.tracking is not None:
            self.tracking = np.asarray(self.tracking, dtype=np.int8)
            if self.tracking.shape != (F, J):
                raise GaitwebError(f"tracking shape {self.tracking.shape} != ({F}, {J})")

    # ------------------------------------------------------------ basics
    @property
    def is_rotational(self) -> bool:
        return self.rotations is not None

    @property
    def n_frames(self) -> int:
        arr = self.rotations if self.rotations is not None else self.positions
        return int(arr.shape[0])

    def __len__(self) -> int:
        return self.n_frames

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return max(self.n_frames - 1, 0) / self.fps

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps

    def copy(self, **changes) -> Motion:
        """A new Motion with some fields replaced (arrays not replaced are shared, caches dropped)."""
        changes.setdefault("warnings", list(self.warnings))
        changes.setdefault("meta", dict(self.meta))
        return replace(self, **changes)

    # ------------------------------------------------ forward kinematics
    def _translations(self) -> np.ndarray:
        """Per-frame local offsets (F, J, 3), root row = root position."""
        if self.local_translations is not None:
            t = self.local_translations.copy()
        else:
            t = np.broadcast_to(self.skeleton.offsets, (self.n_frames, self.skeleton.n_joints, 3)).copy()
        t[:, 0] = self.root_positions
        return t

    @cached_property
    def _fk(self) -> tuple[np.ndarray, np.ndarray]:
        """(global joint quaternions (F, J, 4), world positions (F, J, 3)), vectorized over frames; read-only
        (cached: a caller that wrote into them would corrupt every later read)."""
        glob, pos = forward_kinematics(self.skeleton, self.rotations, self.root_positions, self.local_translations)
        glob.flags.writeable = False
        pos.flags.writeable = False
        return glob, pos

    @cached_property
    def _matrices(self) -> np.ndarray:
        """Global rotation matrices (F, J, 3, 3), made from the cached quaternions only when asked for."""
        matrices = quat_to_matrix(self._fk[0])
        matrices.flags.writeable = False
        return matrices

    def world_positions(self) -> np.ndarray:
        """World joint positions (F, J, 3) in metres. Computed once and returned read-only (copy to modify);
        the cache belongs to this Motion, whose arrays are not changed in place (``copy`` makes new ones)."""
        if self.positions is not None:
            return self.positions
        return self._fk[1]

    def _require_rotations(self) -> None:
        if self.rotations is None:
            raise GaitwebError("a position-only motion has no joint rotations")

    def global_rotation_matrices(self) -> np.ndarray:
        """World orientation of every joint (F, J, 3, 3), read-only like :meth:`world_positions`; rotational
        motions only."""
        self._require_rotations()
        return self._matrices

    def global_quaternions(self) -> np.ndarray:
        """World orientation of every joint as unit quaternions (F, J, 4), read-only like
        :meth:`world_positions`; rotational motions only."""
        self._require_rotations()
        return self._fk[0]

    def joint(self, name: str) -> np.ndarray:
        """World trajectory (F, 3) of one joint, by its own or its canonical name."""
        return self.world_positions()[:, self.skeleton.index(name)]

    def end_site_positions(self) -> dict[int, np.ndarray]:
        """World positions (F, 3) of the BVH end sites, keyed by their joint."""
        if self.rotations is None:
            return {}
        glob, pos = self.global_rotation_matrices(), self.world_positions()
        return {j: pos[:, j] + glob[:, j] @ o for j, o in self.skeleton.end_sites.items()}

    # ------------------------------------------------------- walking frame
    def walking_direction(self) -> np.ndarray:
        """Unit horizontal vector (x, 0, z) of overall progress of the pelvis (or root)."""
        traj = self.pelvis_trajectory()
        n = len(traj)
        k = max(1, n // 10)
        delta = traj[-k:].mean(axis=0) - traj[:k].mean(axis=0)
        delta[1] = 0.0
        norm = np.linalg.norm(delta)
        if norm < 1e-6:
            return np.array([0.0, 0.0, 1.0])
        return delta / norm

    def pelvis_trajectory(self) -> np.ndarray:
        """World path (F, 3) of the pelvis, or of the root when no joint is called pelvis."""
        idx = self.skeleton.canonical.get("pelvis", 0)
        return self.world_positions()[:, idx]

    def speed(self) -> float:
        """Mean horizontal speed of the pelvis in m/s."""
        traj = self.pelvis_trajectory()
        if len(traj) < 2:
            return 0.0
        step = np.linalg.norm(np.diff(traj[:, [0, 2]], axis=0), axis=1)
        return float(step.sum() / self.duration)

    # ------------------------------------------------------ transformations
    def __getitem__(self, key: slice) -> Motion:
        """Frames ``key`` (a slice) as a new Motion."""
        if not isinstance(key, slice):
            raise TypeError("Motion indexing takes a slice of frames")

        def cut(a):
            return None if a is None else a[key].copy()

        return self.copy(rotations=cut(self.rotations), root_positions=cut(self.root_positions),
                         positions=cut(self.positions), local_translations=cut(self.local_translations),
                         tracking=cut(self.tracking))

    def moved(self, offset: np.ndarray) -> Motion:
        """The motion moved by a world translation ``offset`` (3,), its forward kinematics carried over
        (shifted) where already computed instead of computed again."""
        offset = np.asarray(offset, dtype=np.float64)
        if self.positions is not None:
            return self.copy(positions=self.positions + offset)
        moved = self.copy(root_positions=self.root_positions + offset)
        if "_fk" in self.__dict__:
            glob, pos = self._fk
            pos = pos + offset
            pos.flags.writeable = False
            moved.__dict__["_fk"] = (glob, pos)
        return moved

    def reposed(self, frames: np.ndarray, root_positions: np.ndarray) -> Motion:
        """A rotational motion of this one's poses at ``frames`` (indices, any order, repeats allowed) on new
        root positions (len(frames), 3), its forward kinematics carried over where already computed (the
        global quaternions taken, the positions moved with the root) instead of computed again."""
        self._require_rotations()
        frames = np.asarray(frames, dtype=np.int64)
        root_positions = np.asarray(root_positions, dtype=np.float64)
        out = self.copy(rotations=self.rotations[frames], root_positions=root_positions,
                        local_translations=None if self.local_translations is None else self.local_translations[frames],
                        tracking=None if self.tracking is None else self.tracking[frames])
        if "_fk" in self.__dict__:
            glob, pos = self._fk
            glob, pos = glob[frames], pos[frames] + (root_positions - self.root_positions[frames])[:, None]
            glob.flags.writeable = pos.flags.writeable = False
            out.__dict__["_fk"] = (glob, pos)
        return out

    def transformed(self, rotation: Rotation, translation: np.ndarray | None = None) -> Motion:
        """The motion with the world rotated by ``rotation`` then moved by ``translation``."""
        from scipy.spatial.transform import Rotation
        translation = np.zeros(3) if translation is None else np.asarray(translation, dtype=np.float64)
        if self.positions is not None:
            shape = self.positions.shape
            pos = rotation.apply(self.positions.reshape(-1, 3)).reshape(shape) + translation
            return self.copy(positions=pos)
        rot = self.rotations.copy()
        rot[:, 0] = (rotation * Rotation.from_quat(self.rotations[:, 0])).as_quat()
        root = rotation.apply(self.root_positions) + translation
        return self.copy(rotations=rot, root_positions=root)

    def in_walker_frame(self) -> Motion:
        """The motion moved so that the floor point under the first-frame pelvis is the origin and the
        walking direction is +Z (floor height = lowest foot or joint over the clip)."""
        from scipy.spatial.transform import Rotation
        direction = self.walking_direction()
        yaw = np.arctan2(direction[0], direction[2])
        rot = Rotation.from_euler("y", -yaw)
        start = self.pelvis_trajectory()[0].copy()  # scipy rejects read-only input
        floor = float(np.nanmin(self.world_positions()[:, :, 1]))
        moved = self.transformed(rot)
        start_rot = rot.apply(start)
        return moved.transformed(Rotation.identity(), np.array([-start_rot[0], -floor, -start_rot[2]]))

    def resampled(self, fps: float) -> Motion:
        """The motion at another frame rate: slerp for rotations, linear for positions."""
        from scipy.spatial.transform import Rotation, Slerp
        if fps <= 0:
            raise GaitwebError(f"frame rate must be positive, got {fps}")
        n_new = int(np.floor(self.duration * fps + 1e-9)) + 1
        t_old, t_new = self.times, np.arange(n_new) / fps
        t_new = np.clip(t_new, 0, t_old[-1])
        interp = _interp_columns
        tracking = None
        if self.tracking is not None:
            nearest = np.clip(np.rint(t_new * self.fps).astype(int), 0, self.n_frames - 1)
            tracking = self.tracking[nearest]
        if self.positions is not None:
            return self.copy(fps=fps, positions=interp(t_old, self.positions, t_new), tracking=tracking)
        if self.n_frames == 1:
            rot = np.repeat(self.rotations, n_new, axis=0)
        else:
            rot = np.empty((n_new, self.skeleton.n_joints, 4))
            for j in range(self.skeleton.n_joints):
                rot[:, j] = Slerp(t_old, Rotation.from_quat(self.rotations[:, j]))(t_new).as_quat()
        lt = None if self.local_translations is None else interp(t_old, self.local_translations, t_new)
        return self.copy(fps=fps, rotations=rot, root_positions=interp(t_old, self.root_positions, t_new),
                         local_translations=lt, tracking=tracking)

    def mirrored(self) -> Motion:
        """Left/right mirror image: reflect across the body's sagittal (YZ) plane and swap sides."""
        perm = self.skeleton.mirror_map()
        flip = np.array([-1.0, 1.0, 1.0])
        sk = self.skeleton
        skeleton = Skeleton(sk.names, sk.parents.copy(), sk.offsets[perm] * flip,
                            {j: sk.end_sites[perm[j]] * flip for j in sk.end_sites if perm[j] in sk.end_sites})
        tracking = None if self.tracking is None else self.tracking[:, perm]
        if self.positions is not None:
            return self.copy(skeleton=skeleton, positions=self.positions[:, perm] * flip, tracking=tracking)
        rot = self.rotations[:, perm] * np.array([1.0, -1.0, -1.0, 1.0])
        lt = None if self.local_translations is None else self.local_translations[:, perm] * flip
        return self.copy(skeleton=skeleton, rotations=rot, root_positions=self.root_positions * flip,
                         local_translations=lt, tracking=tracking)

    def as_positions(self) -> Motion:
        """Position-only copy (what a sensor would have seen)."""
        return Motion(self.skeleton, self.fps, positions=self.world_positions().copy(),
                      tracking=None if self.tracking is None else self.tracking.copy(),
                      warnings=list(self.warnings), source=self.source, format=self.format, meta=dict(self.meta))

    # ------------------------------------------------------------ identity
    def content_hash(self) -> str:
        """sha256 of the canonical bytes (skeleton, rate, arrays rounded to 1e-9)."""
        h = hashlib.sha256()
        h.update(self.skeleton.content_hash().encode())
        h.update(np.float64(self.fps).tobytes())
        for arr in (self.rotations, self.root_positions, self.positions, self.local_translations):
            if arr is not None:
                h.update(np.round(arr, 9).astype("<f8").tobytes())
        return h.hexdigest()

    def __repr__(self) -> str:
        kind = "rotational" if self.is_rotational else "positions"
        return (f"Motion({kind}, {self.n_frames} frames @ {self.fps:g} Hz, {self.skeleton.n_joints} joints, "
                f"format={self.format!r}, warnings={len(self.warnings)})")


def forward_kinematics(skeleton: Skeleton, rotations: np.ndarray, root: np.ndarray,
                       local_translations: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(global joint quaternions (F, J, 4), world positions (F, J, 3)) from local quaternions (F, J, 4), the
    root path (F, 3) and the per-frame offsets from the parents (F, J, 3; default the skeleton's rest
    offsets), vectorized over frames and over the joints of each level (``quaternions.forward_chain``):
    the forward kinematics of motions and of phase cycles."""
    local = normalize_quaternions(np.asarray(rotations, dtype=np.float64))
    offsets = skeleton.offsets if local_translations is None else local_translations
    return forward_chain(skeleton.parents, skeleton.levels, local, offsets, root)


def joint_transforms(motion: Motion, rest_positions: np.ndarray) -> np.ndarray:
    """(F, J, 4, 4) rigid transforms taking each joint from its rest pose (identity rotation at
    ``rest_positions``) to its pose in every frame: [G | p − G·rest]."""
    glob = motion.global_rotation_matrices()
    pos = motion.world_positions()
    out = np.zeros(glob.shape[:2] + (4, 4))
    out[..., :3, :3] = glob
    out[..., :3, 3] = pos - np.einsum("fjab,jb->fja", glob, rest_positions)
    out[..., 3, 3] = 1.0
    return out


def _interp_columns(t_old: np.ndarray, values: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of every column of ``values`` (frames first) at ``t_new``."""
    if len(t_old) == 1:
        return np.repeat(values, len(t_new), axis=0)
    flat = values.reshape(len(t_old), -1)
    idx = np.clip(np.searchsorted(t_old, t_new, side="right") - 1, 0, len(t_old) - 2)
    w = ((t_new - t_old[idx]) / (t_old[idx + 1] - t_old[idx]))[:, None]
    out = flat[idx] * (1 - w) + flat[idx + 1] * w
    return out.reshape((len(t_new),) + values.shape[1:])
