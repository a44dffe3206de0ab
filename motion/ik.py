"""Analytic two-bone leg IK, written once for every wing (retargeting's floor contact, synthesis's foot
planting): hip and knee turn so that the ankle reaches a target, the foot keeps its world orientation."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import GaitwebError
from .motion import Motion
from .quaternions import cross, normalize_quaternions

MIN_REACH = 0.02  # m: targets nearer the hip than this are pushed out to it (the leg cannot fold flat)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(norm, 1e-12), norm[..., 0]


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(np.sum(u * v, axis=-1), -1.0, 1.0))


def two_bone_ik(motion: Motion, hip: int, knee: int, ankle: int, targets: np.ndarray,
                straight_axis: np.ndarray | None = None) -> np.ndarray:
    """Local rotations (F, J, 4) with hip and knee turned so the ankle reaches ``targets`` (F, 3) where
    reachable (else as near as the leg's length allows); the ankle keeps its world orientation.

    The knee bends in its own plane (hip, knee, ankle); where the leg is straight that plane is undefined and
    the knee bends about ``straight_axis`` (F, 3): the body's right (minus its lateral axis) bends it
    forward (default: world −X, the right of a walker facing +Z)."""
    sk = motion.skeleton
    if sk.parents[knee] != hip or sk.parents[ankle] != knee:
        raise GaitwebError(f"leg IK needs hip → knee → ankle as direct parents ({sk.names[hip]}, "
                           f"{sk.names[knee]}, {sk.names[ankle]})")
    pos, glob = motion.world_positions(), motion.global_rotation_matrices()
    a, b, c = pos[:, hip], pos[:, knee], pos[:, ankle]
    u_ab, l_ab = _unit(b - a)
    u_cb, l_cb = _unit(b - c)
    u_ac, _ = _unit(c - a)
    u_at, l_at = _unit(targets - a)
    l_at = np.clip(l_at, MIN_REACH, l_ab + l_cb - 1e-4)
    ac_ab_0, ba_bc_0, ac_at_0 = _angle(u_ac, u_ab), _angle(-u_ab, -u_cb), _angle(u_ac, u_at)
    ac_ab_1 = np.arccos(np.clip((l_cb ** 2 - l_ab ** 2 - l_at ** 2) / (-2 * l_ab * l_at), -1, 1))
    ba_bc_1 = np.arccos(np.clip((l_at ** 2 - l_ab ** 2 - l_cb ** 2) / (-2 * l_ab * l_cb), -1, 1))
    axis0, n0 = _unit(cross(u_ac, u_ab))
    straight = n0 < 1e-6
    fallback = np.broadcast_to([-1.0, 0.0, 0.0], axis0.shape) if straight_axis is None else straight_axis
    axis0[straight] = _unit(fallback)[0][straight]
    axis1, n1 = _unit(cross(u_ac, u_at))
    axis1[n1 < 1e-12] = axis0[n1 < 1e-12]
    r0 = Rotation.from_rotvec(axis0 * (ac_ab_1 - ac_ab_0)[:, None])
    r1 = Rotation.from_rotvec(axis0 * (ba_bc_1 - ba_bc_0)[:, None])
    r2 = Rotation.from_rotvec(axis1 * ac_at_0[:, None])
    g_hip = r2 * r0 * Rotation.from_matrix(glob[:, hip])
    g_knee = r2 * r0 * r1 * Rotation.from_matrix(glob[:, knee])
    g_parent = Rotation.from_matrix(glob[:, sk.parents[hip]])
    rotations = motion.rotations.copy()
    rotations[:, hip] = (g_parent.inv() * g_hip).as_quat()
    rotations[:, knee] = (g_hip.inv() * g_knee).as_quat()
    rotations[:, ankle] = (g_knee.inv() * Rotation.from_matrix(glob[:, ankle])).as_quat()
    return normalize_quaternions(rotations)
