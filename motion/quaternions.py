"""Quaternion helpers, written once for every wing (scipy's x, y, z, w order, arrays broadcasting).

Glossary: ``q`` (..., 4) unit quaternions; products are Hamilton products, ``a ⊗ b`` applies b first.
scipy's ``Rotation`` is the reference implementation; these are the array forms that hot paths need
(per-sample blends, forward kinematics) without building ``Rotation`` objects.
"""

from __future__ import annotations

import numpy as np


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternion arrays in (x, y, z, w) order, broadcasting. Written on the last-axis
    components directly (no ``moveaxis``/``stack``): forward kinematics calls it once per skeleton level."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 1] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 2] = aw * bz + ax * by - ay * bx + az * bw
    out[..., 3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of 3-vector arrays along the last axis, broadcasting; ``np.cross`` without its axis
    bookkeeping, which costs more than the product on the small arrays of a cycle or a clip."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def quat_apply(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v`` (..., 3) rotated by unit quaternions ``q`` (..., 4), broadcasting:
    v + w·t + u × t with t = 2 u × v (u, w the vector and scalar parts)."""
    u, w = q[..., :3], q[..., 3:]
    t = 2 * cross(u, v)
    return v + w * t + cross(u, t)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of unit quaternions (x, y, z, w)."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def normalize_quaternions(q: np.ndarray) -> np.ndarray:
    """Unit quaternions along the last axis."""
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in (x, y, z, w) order."""
    q = normalize_quaternions(q)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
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
