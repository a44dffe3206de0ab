"""Analytic two-bone leg IK, written once for every wing (retargeting's floor contact, synthesis's foot
planting): hip and knee turn so that the ankle reaches a target, the foot keeps its world orientation."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import GaitwebError
from .motion import Motion
from .quaternions import cross, normalize_quaternions, quat_conjugate, quat_multiply

MIN_REACH = 0.02  # m: targets nearer the hip than this are pushed out to it (the leg cannot fold flat)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))  # np.linalg.norm without its dispatch
    return v / np.maximum(norm, 1e-12), norm[..., 0]


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(np.sum(u * v, axis=-1), -1.0, 1.0))


def two_bone_ik(motion: Motion, hip: int | Sequence[int], knee: int | Sequence[int], ankle: int | Sequence[int],
                targets: np.ndarray, straight_axis: np.ndarray | None = None) -> np.ndarray:
    """Local rotations (F, J, 4) with hip and knee turned so the ankle reaches ``targets`` (F, 3) where
    reachable (else as near as the leg's length allows); the ankle keeps its world orientation. Given L legs
    (``hip``, ``knee``, ``ankle`` sequences, ``targets`` (F, L, 3)), all are solved in one pass: the legs are
    independent chains, and one pass costs about what one leg does on a clip's frames.

    The knee bends in its own plane (hip, knee, ankle); where the leg is straight that plane is undefined and
    the knee bends about ``straight_axis`` (F, 3) or (F, L, 3): the body's right (minus its lateral axis)
    bends it forward (default: world −X, the right of a walker facing +Z)."""
    sk = motion.skeleton
    hips, knees, ankles = (np.atleast_1d(np.asarray(j, dtype=np.int64)) for j in (hip, knee, ankle))
    if np.any(sk.parents[knees] != hips) or np.any(sk.parents[ankles] != knees):
        wrong = next(k for k in range(len(hips)) if sk.parents[knees[k]] != hips[k] or sk.parents[ankles[k]] != knees[k])
        raise GaitwebError(f"leg IK needs hip → knee → ankle as direct parents ({sk.names[hips[wrong]]}, "
                           f"{sk.names[knees[wrong]]}, {sk.names[ankles[wrong]]})")
    pos = motion.world_positions()
    a, b, c = pos[:, hips], pos[:, knees], pos[:, ankles]
    targets = np.reshape(targets, a.shape)
    (u_ab, u_cb, u_ac, u_at), (l_ab, l_cb, _, l_at) = _unit(np.stack([b - a, b - c, c - a, targets - a]))
    l_at = np.clip(l_at, MIN_REACH, l_ab + l_cb - 1e-4)
    ac_ab_0, ba_bc_0, ac_at_0 = _angle(np.stack([u_ac, -u_ab, u_ac]), np.stack([u_ab, -u_cb, u_at]))
    ac_ab_1 = np.arccos(np.clip((l_cb ** 2 - l_ab ** 2 - l_at ** 2) / (-2 * l_ab * l_at), -1, 1))
    ba_bc_1 = np.arccos(np.clip((l_at ** 2 - l_ab ** 2 - l_cb ** 2) / (-2 * l_ab * l_cb), -1, 1))
    axis0, n0 = _unit(cross(u_ac, u_ab))
    straight = n0 < 1e-6
    fallback = [-1.0, 0.0, 0.0] if straight_axis is None else np.reshape(straight_axis, (len(a), -1, 3))
    axis0[straight] = _unit(np.broadcast_to(fallback, axis0.shape))[0][straight]
    axis1, n1 = _unit(cross(u_ac, u_at))
    axis1[n1 < 1e-12] = axis0[n1 < 1e-12]
    glob = motion.global_quaternions()
    g_parent, g_hip_0, g_knee_0, g_ankle = (glob[:, j] for j in (sk.parents[hips], hips, knees, ankles))
    turn = quat_multiply(_axis_angle(axis1, ac_at_0), _axis_angle(axis0, ac_ab_1 - ac_ab_0))
    bent_knee = quat_multiply(_axis_angle(axis0, ba_bc_1 - ba_bc_0), g_knee_0)
    g_hip, g_knee = np.moveaxis(quat_multiply(turn[:, :, None], np.stack([g_hip_0, bent_knee], axis=2)), 2, 0)
    # hip, knee and ankle locals in one product: (F, L, 3, 4), each joint's new global under its parent's
    joints = np.stack([hips, knees, ankles], axis=1)
    now = np.stack([g_hip, g_knee, g_ankle], axis=2)
    parent_now = np.stack([g_parent, g_hip, g_knee], axis=2)
    local = normalize_quaternions(quat_multiply(quat_conjugate(parent_now), now))
    rotations = motion.rotations.copy()
    flipped = np.sum(local * rotations[:, joints], axis=-1, keepdims=True) < 0
    rotations[:, joints] = np.where(flipped, -local, local)  # the hemisphere of the input rotation
    return rotations


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) turning by ``angle`` (...) about unit ``axis`` (..., 3)."""
    half = angle[..., None] / 2
    return np.concatenate([axis * np.sin(half), np.cos(half)], axis=-1)
