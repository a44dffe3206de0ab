"""Quaternion helpers, written once for every wing (scipy's x, y, z, w order, arrays broadcasting).

Glossary: ``q`` (..., 4) unit quaternions; products are Hamilton products, ``a ⊗ b`` applies b first.
scipy's ``Rotation`` is the reference implementation; these are the array forms that hot paths need
(per-sample blends, forward kinematics) without building ``Rotation`` objects.
"""

from __future__ import annotations

import numpy as np


def hamilton_components(a, b) -> tuple[np.ndarray, ...]:
    """Components (x, y, z, w) of the Hamilton product of quaternions given as their four components."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def cross_components(a, b) -> tuple[np.ndarray, ...]:
    """Components of the cross product of 3-vectors given as their three components."""
    ax, ay, az = a
    bx, by, bz = b
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


def _last_axis(x: np.ndarray, n: int) -> list[np.ndarray]:
    return [x[..., k] for k in range(n)]


def _stacked(components: tuple[np.ndarray, ...], shape: tuple[int, ...]) -> np.ndarray:
    out = np.empty(shape)
    for k, c in enumerate(components):
        out[..., k] = c
    return out


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternion arrays in (x, y, z, w) order, broadcasting. Written on the last-axis
    components directly (no ``moveaxis``/``stack``), which costs less than the axis bookkeeping."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    shape = a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape)
    return _stacked(hamilton_components(_last_axis(a, 4), _last_axis(b, 4)), shape)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of 3-vector arrays along the last axis, broadcasting; ``np.cross`` without its axis
    bookkeeping, which costs more than the product on the small arrays of a cycle or a clip."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    shape = a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape)
    return _stacked(cross_components(_last_axis(a, 3), _last_axis(b, 3)), shape)


def quat_apply(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v`` (..., 3) rotated by unit quaternions ``q`` (..., 4), broadcasting:
    v + w·t + u × t with t = 2 u × v (u, w the vector and scalar parts)."""
    u, w = q[..., :3], q[..., 3:]
    t = 2 * cross(u, v)
    return v + w * t + cross(u, t)


def forward_chain(parents: np.ndarray, levels: list[np.ndarray], local: np.ndarray, offsets: np.ndarray,
                  root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(global quaternions (F, J, 4), positions (F, J, 3)) of a joint hierarchy from unit local quaternions
    (F, J, 4), offsets from the parents ((J, 3) or (F, J, 3)) and the root path (F, 3). Computed with the
    components first and the frames last, (4, J, F), so every product works on contiguous rows of frames:
    one step per level of the hierarchy (``levels``: joints by depth), then every offset rotated at once."""
    q = np.ascontiguousarray(local.transpose(2, 1, 0))
    off = offsets.T[..., None] if offsets.ndim == 2 else offsets.transpose(2, 1, 0)
    glob = np.empty_like(q)
    glob[:, 0] = q[:, 0]
    for level in levels:
        glob[:, level] = np.stack(hamilton_components(glob[:, parents[level]], q[:, level]))
    g = glob[:, parents[1:]]
    v = off[:, 1:]
    t = 2 * np.stack(cross_components(g[:3], v))
    rotated = v + g[3] * t + np.stack(cross_components(g[:3], t))
    pos = np.empty((3,) + q.shape[1:])
    pos[:, 0] = np.asarray(root, dtype=np.float64).T
    for level in levels:
        pos[:, level] = pos[:, parents[level]] + rotated[:, level - 1]
    return np.ascontiguousarray(glob.transpose(2, 1, 0)), np.ascontiguousarray(pos.transpose(2, 1, 0))


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of unit quaternions (x, y, z, w)."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def normalize_quaternions(q: np.ndarray) -> np.ndarray:
    """Unit quaternions along the last axis."""
    return q / np.sqrt(np.einsum("...k,...k->...", q, q))[..., None]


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
