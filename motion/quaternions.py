"""Quaternion helpers, written once for every wing (scipy's x, y, z, w order, arrays broadcasting).

Glossary: ``q`` (..., 4) unit quaternions; products are Hamilton products, ``a ⊗ b`` applies b first.
scipy's ``Rotation`` is the reference implementation; these are the array forms that hot paths need
(per-sample blends, forward kinematics) without building ``Rotation`` objects.
"""

from __future__ import annotations

import numpy as np


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternion arrays in (x, y, z, w) order, broadcasting."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of unit quaternions (x, y, z, w)."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def normalize_quaternions(q: np.ndarray) -> np.ndarray:
    """Unit quaternions along the last axis."""
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in (x, y, z, w) order."""
    q = normalize_quaternions(q)
    x, y, z, w = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (yy + zz)
    m[..., 0, 1] = 2 * (xy - wz)
    m[..., 0, 2] = 2 * (xz + wy)
    m[..., 1, 0] = 2 * (xy + wz)
    m[..., 1, 1] = 1 - 2 * (xx + zz)
    m[..., 1, 2] = 2 * (yz - wx)
    m[..., 2, 0] = 2 * (xz - wy)
    m[..., 2, 1] = 2 * (yz + wx)
    m[..., 2, 2] = 1 - 2 * (xx + yy)
    return m


def nlerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Normalized linear interpolation of quaternion arrays (shortest arc), ``t`` broadcasting on the
    leading axes; accurate to well under a degree between neighbouring frames or phase samples."""
    t = np.asarray(t, dtype=np.float64)[..., None]
    sign = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return normalize_quaternions((1 - t) * q0 + t * sign * q1)


def align_hemispheres(quats: np.ndarray) -> np.ndarray:
    """Quaternions (F, ..., 4) with signs flipped so consecutive frames lie in the same hemisphere
    (a sign flip is the same rotation, but filters and averages see a jump)."""
    q = np.array(quats, dtype=np.float64)
    if len(q) < 2:
        return q
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.concatenate([np.ones((1,) + dots.shape[1:]), np.where(dots < 0, -1.0, 1.0)])
    return q * np.cumprod(flips, axis=0)[..., None]


def average_quaternions(q: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Weighted mean of quaternions ``q`` (N, ..., 4) over the first axis: each is flipped into the
    hemisphere of the heaviest one, then the weighted sum is normalized. Exact for N = 1 and for equal
    inputs; within a small fraction of a degree of the eigen-method for rotations a few tens of degrees apart."""
    w = np.asarray(weights, dtype=np.float64)
    reference = q[int(np.argmax(w))]
    sign = np.where(np.sum(q * reference, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    total = np.einsum("n,n...->...", w, q * sign)
    return normalize_quaternions(total)


def quat_from_euler(order: str, angles: np.ndarray, *, degrees: bool = False) -> np.ndarray:
    """Quaternions (N, 4) of Euler angles (N, len(order)) about the axes ``order`` names: upper case
    intrinsic, lower case extrinsic, as ``Rotation.from_euler(order, angles).as_quat()`` gives them (the same
    product of the elementary quaternions, so the same sign). numpy only: the BVH reader's path stays free of
    scipy's import cost."""
    if not 1 <= len(order) <= 3 or not (order.isupper() or order.islower()) or set(order.lower()) - set("xyz"):
        raise ValueError(f"expected 1 to 3 axes from 'xyz' (all upper or all lower case), got {order!r}")
    if any(first == second for first, second in zip(order, order[1:], strict=False)):
        raise ValueError(f"expected consecutive axes to be different, got {order!r}")
    angles = np.asarray(angles, dtype=float).reshape(-1, len(order))
    if degrees:
        angles = np.deg2rad(angles)
    result = None
    for column, axis in enumerate(order.lower()):
        elementary = np.zeros((len(angles), 4))
        elementary[:, "xyz".index(axis)] = np.sin(angles[:, column] / 2)
        elementary[:, 3] = np.cos(angles[:, column] / 2)
        if result is None:
            result = elementary
        else:
            result = quat_multiply(result, elementary) if order.isupper() else quat_multiply(elementary, result)
    return result
