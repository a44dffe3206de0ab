"""Phase-normalized gait cycles: the unit that synthesis blends, loops and writes.

A :class:`PhaseCycle` holds one gait cycle (toe-off to the next toe-off of the same foot) sampled at
``S + 1`` evenly spaced phases 0, 1/S, …, 1 (both ends kept, so the seam is visible), in the cycle's own
heading frame:

    rotations  (S+1, J, 4)  local joint quaternions, scipy (x, y, z, w); the root's yaw is relative to the
                            cycle's heading (the direction from the root at the start to the root at the end)
    root       (S+1, 3)     root position: x lateral, y height above the floor, z forward from the start
    duration_s              seconds from the first to the last sample

Because the heading is the start→end direction, ``root[-1, 0] == 0`` and ``root[-1, 2]`` is the stride.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from scipy.spatial.transform import Rotation

from motion import Motion, Skeleton
from motion.errors import NotEnoughDataError
from motion.motion import forward_kinematics
from motion.quaternions import nlerp, quat_conjugate, quat_multiply

N_SAMPLES = 32


def yaw_rotation(yaw: float) -> Rotation:
    """Rotation about +Y by ``yaw`` radians."""
    return Rotation.from_euler("y", yaw)


@dataclass(eq=False)
class PhaseCycle:
    """One gait cycle at ``S + 1`` phase samples in its own heading frame (see the module docstring)."""

    skeleton: Skeleton
    rotations: np.ndarray
    root: np.ndarray
    duration_s: float

    @property
    def n_samples(self) -> int:
        """S: the number of phase intervals."""
        return self.rotations.shape[0] - 1

    @cached_property
    def kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """(global joint quaternions (S+1, J, 4), world positions (S+1, J, 3)) of the samples, computed once
        per cycle and read-only; like a Motion's, a cycle's arrays are not changed in place (``replace``
        makes a new cycle, without this cache)."""
        glob, pos = forward_kinematics(self.skeleton, self.rotations, self.root)
        glob.flags.writeable = False
        pos.flags.writeable = False
        return glob, pos

    def with_kinematics(self, rotations: np.ndarray, root: np.ndarray, glob: np.ndarray, pos: np.ndarray) -> PhaseCycle:
        """A cycle with new arrays whose kinematics (global quaternions, world positions) the caller already
        knows, e.g. updated by a rigid turn of a few subtrees, so that they are not computed again."""
        out = replace(self, rotations=rotations, root=root)
        glob.flags.writeable = False
        pos.flags.writeable = False
        out.__dict__["kinematics"] = (glob, pos)
        return out

    @property
    def stride(self) -> float:
        """Forward distance covered by the root over the cycle (m)."""
        return float(self.root[-1, 2] - self.root[0, 2])

    def seam_error(self) -> tuple[float, float]:
        """(largest joint rotation angle in rad, root offset in m) between the cycle's last sample and its
        first, the root offset after removing the stride: what would pop when the cycle is looped."""
        delta = quat_multiply(self.rotations[-1], quat_conjugate(self.rotations[0]))
        angle = 2 * np.arctan2(np.linalg.norm(delta[:, :3], axis=1), np.abs(delta[:, 3]))
        offset = self.root[-1] - self.root[0] - np.array([0.0, 0.0, self.stride])
        return float(angle.max()), float(np.linalg.norm(offset))

    def closed(self) -> PhaseCycle:
        """The cycle with its seam residual spread linearly over the phase, so that the last sample equals
        the first (plus the stride): looping it shows no pop."""
        s = np.linspace(0.0, 1.0, self.n_samples + 1)
        residual = quat_multiply(self.rotations[-1], quat_conjugate(self.rotations[0]))
        rotvec = Rotation.from_quat(residual.reshape(-1, 4)).as_rotvec().reshape(-1, 3)
        J = self.skeleton.n_joints
        correction = Rotation.from_rotvec((-s[:, None, None] * rotvec[None]).reshape(-1, 3)).as_quat()
        rotations = quat_multiply(correction.reshape(-1, J, 4), self.rotations)
        rotations[-1] = rotations[0]
        root = self.root.copy()
        drift = root[-1] - root[0]
        drift[2] = 0.0
        root -= s[:, None] * drift
        return replace(self, rotations=rotations, root=root)

    def sample(self, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rotations (F, J, 4), root (F, 3)) at phases in [0, 1], interpolated between samples."""
        return interpolate(self.rotations, self.root, np.clip(np.asarray(phase, dtype=np.float64), 0.0, 1.0) * self.n_samples)

    def frames_per_cycle(self, fps: float) -> int:
        return max(2, int(round(self.duration_s * fps)))

    def to_motion(self, n_cycles: int, fps: float, **motion_fields) -> Motion:
        """``n_cycles`` repetitions walking along +Z at ``fps`` (the cycle should be :meth:`closed`); the
        last frame repeats the first pose one stride per cycle further on, so the clip itself loops."""
        if n_cycles < 1:
            raise NotEnoughDataError(f"number of cycles must be at least 1, got {n_cycles}")
        per_cycle = self.frames_per_cycle(fps)
        u = np.arange(n_cycles * per_cycle + 1) / per_cycle
        index = np.minimum(np.floor(u), n_cycles - 1)
        rot, root = self.sample(u - index)
        root[:, 2] += index * self.stride
        return Motion(self.skeleton, fps, rotations=rot, root_positions=root, **motion_fields)


def sample_motion(motion: Motion, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(local rotations (n, J, 4), root positions (n, 3)) of a rotational motion at fractional frames."""
    if motion.n_frames < 2:
        raise NotEnoughDataError(f"{motion.source or 'motion'}: needs at least 2 frames to sample")
    return interpolate(motion.rotations, motion.root_positions, frames)


def interpolate(rotations: np.ndarray, root: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rotations (n, J, 4), root (n, 3)) at fractional indices ``at`` into rotations (F, J, 4) and root
    (F, 3), F ≥ 2: nlerp and linear interpolation between neighbours, ``at`` clipped to [0, F − 1]."""
    at = np.clip(np.asarray(at, dtype=np.float64), 0.0, len(rotations) - 1)
    i0 = np.minimum(np.floor(at).astype(np.int64), len(rotations) - 2)
    a = at - i0
    rot = nlerp(rotations[i0], rotations[i0 + 1], a[:, None])
    return rot, root[i0] * (1 - a)[:, None] + root[i0 + 1] * a[:, None]


def extract_cycle(motion: Motion, start_frame: float, end_frame: float, n_samples: int = N_SAMPLES) -> PhaseCycle:
    """The cycle between two fractional frames of a rotational motion whose floor is at y = 0, moved into
    its own heading frame (root starting at x = z = 0, walking along +Z)."""
    if not motion.is_rotational:
        raise NotEnoughDataError(f"{motion.source or 'motion'}: a cycle for blending needs joint rotations")
    if end_frame <= start_frame:
        raise NotEnoughDataError(f"{motion.source or 'motion'}: empty cycle {start_frame}..{end_frame}")
    rot, root = sample_motion(motion, np.linspace(start_frame, end_frame, n_samples + 1))
    travel = root[-1] - root[0]
    heading = float(np.arctan2(travel[0], travel[2]))
    to_heading = yaw_rotation(-heading)
    rot = rot.copy()
    rot[:, 0] = (to_heading * Rotation.from_quat(rot[:, 0])).as_quat()
    local = to_heading.apply(root - root[0] * np.array([1.0, 0.0, 1.0]))
    local[-1, 0] = 0.0
    return PhaseCycle(motion.skeleton, rot, local, (end_frame - start_frame) / motion.fps)
