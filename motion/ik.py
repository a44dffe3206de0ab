"""Analytic two-bone leg IK, written once for every wing (retargeting's floor contact, synthesis's foot
planting): hip and knee turn so that the ankle reaches a target, the foot keeps its world orientation."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import GaitwebError
from .motion import Motion
from .quaternions import cross_components, hamilton_components, normalize_quaternions

MIN_REACH = 0.02  # m: targets nearer the hip than this are pushed out to it (the leg cannot fold flat)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit vectors, norms) of vectors given components first (3, ...)."""
    norm = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return v / np.maximum(norm, 1e-12), norm


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(u[0] * v[0] + u[1] * v[1] + u[2] * v[2], -1.0, 1.0))


def two_bone_ik(motion: Motion, hip: int | Sequence[int], knee: int | Sequence[int], ankle: int | Sequence[int],
                targets: np.ndarray, straight_axis: np.ndarray | None = None,
                kinematics: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Local rotations (F, J, 4) with hip and knee turned so the ankle reaches ``targets`` (F, 3) where
    reachable (else as near as the leg's length allows); the ankle keeps its world orientation. Given L legs
    (``hip``, ``knee``, ``ankle`` sequences, ``targets`` (F, L, 3)), all are solved in one pass: the legs are
    independent chains, and one pass costs about what one leg does on a clip's frames.

    The knee bends in its own plane (hip, knee, ankle); where the leg is straight that plane is undefined and
    the knee bends about ``straight_axis`` (F, 3) or (F, L, 3): the body's right (minus its lateral axis)
    bends it forward (default: world −X, the right of a walker facing +Z). It works on the motion's forward
    kinematics, or on ``kinematics`` (its global quaternions (F, J, 4), world positions (F, J, 3)) where
    the caller has them."""
    sk = motion.skeleton
    hips, knees, ankles = (np.atleast_1d(np.asarray(j, dtype=np.int64)) for j in (hip, knee, ankle))
    if np.any(sk.parents[knees] != hips) or np.any(sk.parents[ankles] != knees):
        wrong = next(k for k in range(len(hips)) if sk.parents[knees[k]] != hips[k] or sk.parents[ankles[k]] != knees[k])
        raise GaitwebError(f"leg IK needs hip → knee → ankle as direct parents ({sk.names[hips[wrong]]}, "
                           f"{sk.names[knees[wrong]]}, {sk.names[ankles[wrong]]})")
    # components first and frames last, (3 | 4, L, F), as in forward kinematics: every product below works
    # on contiguous rows of frames instead of strided component views
    L = len(hips)
    glob, pos = kinematics if kinematics is not None else (motion.global_quaternions(), motion.world_positions())
    pos = np.ascontiguousarray(pos[:, np.concatenate([hips, knees, ankles])].transpose(2, 1, 0))
    a, b, c = pos[:, :L], pos[:, L:2 * L], pos[:, 2 * L:]
    targets = np.reshape(targets, (a.shape[2], L, 3)).transpose(2, 1, 0)
    (u_ab, l_ab), (u_cb, l_cb), (u_ac, _), (u_at, l_at) = (_unit(v) for v in (b - a, b - c, c - a, targets - a))
    l_at = np.clip(l_at, MIN_REACH, l_ab + l_cb - 1e-4)
    ac_ab_0, ba_bc_0, ac_at_0 = _angle(u_ac, u_ab), _angle(-u_ab, -u_cb), _angle(u_ac, u_at)
    ac_ab_1 = np.arccos(np.clip((l_cb ** 2 - l_ab ** 2 - l_at ** 2) / (-2 * l_ab * l_at), -1, 1))
    ba_bc_1 = np.arccos(np.clip((l_at ** 2 - l_ab ** 2 - l_cb ** 2) / (-2 * l_ab * l_cb), -1, 1))
    axis0, n0 = _unit(np.stack(cross_components(u_ac, u_ab)))
    straight = n0 < 1e-6
    if straight.any():
        fallback = [-1.0, 0.0, 0.0] if straight_axis is None else np.reshape(straight_axis, (a.shape[2], -1, 3))
        axis0[:, straight] = _unit(np.broadcast_to(fallback, (a.shape[2], L, 3)).transpose(2, 1, 0))[0][:, straight]
    axis1, n1 = _unit(np.stack(cross_components(u_ac, u_at)))
    axis1[:, n1 < 1e-12] = axis0[:, n1 < 1e-12]
    glob = np.ascontiguousarray(glob[:, np.concatenate([sk.parents[hips], hips, knees, ankles])]
                                .transpose(2, 1, 0))
    g_parent, g_hip_0, g_knee_0, g_ankle = (glob[:, k * L:(k + 1) * L] for k in range(4))
    turn = hamilton_components(_axis_angle(axis1, ac_at_0), _axis_angle(axis0, ac_ab_1 - ac_ab_0))
    g_hip = hamilton_components(turn, g_hip_0)
    g_knee = hamilton_components(turn, hamilton_components(_axis_angle(axis0, ba_bc_1 - ba_bc_0), g_knee_0))
    # hip, knee and ankle locals, each joint's new global under its parent's: (4, 3, L, F)
    local = np.stack([np.stack(hamilton_components(_conjugate(parent), joint))
                      for parent, joint in ((g_parent, g_hip), (g_hip, g_knee), (g_knee, g_ankle))], axis=1)
    local = normalize_quaternions(np.ascontiguousarray(local.transpose(3, 2, 1, 0)))  # (F, L, 3, 4), as stored
    joints = np.stack([hips, knees, ankles], axis=1)
    rotations = motion.rotations.copy()
    flipped = np.sum(local * rotations[:, joints], axis=-1, keepdims=True) < 0
    rotations[:, joints] = np.where(flipped, -local, local)  # the hemisphere of the input rotation
    return rotations


def _conjugate(q) -> tuple[np.ndarray, ...]:
    """Components of the inverse of unit quaternions given components first."""
    return -q[0], -q[1], -q[2], q[3]


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> tuple[np.ndarray, ...]:
    """Components of the quaternions turning by ``angle`` (...) about unit ``axis`` given components first (3, ...)."""
    half = angle / 2
    sine = np.sin(half)
    return axis[0] * sine, axis[1] * sine, axis[2] * sine, np.cos(half)
