"""Blend weights that reproduce the query's gait figures: a constrained least-squares fit in feature space.

Inverse-distance weights over the five nearest walks are nearly uniform, and a uniform blend is a mean
walk: it averages the person away. Here the weights w (non-negative, summing to one) minimize

    ‖ (Fᵀ w − f) / σ ‖²

over a candidate set of walks, with F their feature rows, f the query's and σ the database's spread of
each feature; features the query does not show reliably get no say. It is solved by scipy's ``nnls`` with
the sum-to-one constraint as one heavily weighted extra row. Non-negative least squares is sparse (at most
as many walks as features carry weight), so the blend keeps the character of the few walks that explain
the query instead of a mean of many.

Features (all size-free, so tall and short walkers compare): for each of the four sinusoid-fitted angles
A·cos φ, A·sin φ (a smooth form of amplitude and phase, linear under blending) and the offset c; hand
distances per quarter over the leg length; root speed per quarter as a Froude number v / √(g·leg); the
cycle duration over √(leg / g); the stride over the leg length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import nnls

from analysis.descriptor import ANGLES, DESCRIPTOR_NAMES, QUARTERS

from .database import nearest

GRAVITY = 9.81
SUM_TO_ONE_WEIGHT = 1e3
N_CANDIDATES = 8
COMPATIBILITY_POOL = 3
N_ANCHORS = 4
MAX_ROTATION_GAP_DEG = 45.0
GAP_PERCENTILE = 90
"""Walks whose joint rotations differ this much from the nearest candidate's come from a rig whose joint
conventions differ (a twist about the bone, another rest pose): averaging their quaternions is not a blend
of two gaits, so they are left out of the fit (measured on the shared walks: CMU walks lie 3–38° apart by
this figure, Bandai walks retargeted onto the reference 130–175° from CMU ones, whose 20 % in a blend
doubled the step width)."""

FEATURE_NAMES: tuple[str, ...] = (
    *(f"{angle}_{part}" for angle in ANGLES for part in ("cos", "sin", "offset")),
    *(f"hand_distance_per_leg_q{q + 1}" for q in range(QUARTERS)),
    *(f"root_froude_q{q + 1}" for q in range(QUARTERS)),
    "duration_froude", "stride_per_leg",
    *(f"{side}_knee_{part}" for side in ("left", "right") for part in ("cos", "sin", "offset")),
    "step_width_per_leg", "trunk_lean",
)
_SOURCE = {  # descriptor figures each feature is made of: a feature is unreliable when one of them is
    **{f"{a}_{p}": (f"{a}_amplitude", f"{a}_phase") for a in ANGLES for p in ("cos", "sin")},
    **{f"{a}_offset": (f"{a}_offset",) for a in ANGLES},
    **{f"hand_distance_per_leg_q{q + 1}": (f"hand_distance_max_q{q + 1}",) for q in range(QUARTERS)},
    **{f"root_froude_q{q + 1}": (f"root_speed_mean_q{q + 1}",) for q in range(QUARTERS)},
    "duration_froude": ("duration",), "stride_per_leg": ("stride",),
    **{f"{s}_knee_{p}": (f"{s}_knee_amplitude", f"{s}_knee_phase") for s in ("left", "right") for p in ("cos", "sin")},
    **{f"{s}_knee_offset": (f"{s}_knee_offset",) for s in ("left", "right")},
    "step_width_per_leg": ("step_width_per_leg",), "trunk_lean": ("trunk_lean",),
}


def _col(name: str) -> int:
    return DESCRIPTOR_NAMES.index(name)


def fit_features(descriptors: np.ndarray, figures: np.ndarray, durations_s: np.ndarray, strides_m: np.ndarray,
                 leg_m: np.ndarray | float) -> np.ndarray:
    """Feature rows (N, 30) from paper descriptors (N, 24), the extra figures (N, 8; ``synthesis.figures``),
    cycle durations (s), strides (m) and leg lengths (m) (see the module docstring)."""
    x = np.atleast_2d(np.asarray(descriptors, dtype=np.float64))
    extra = np.atleast_2d(np.asarray(figures, dtype=np.float64))
    leg = np.broadcast_to(np.asarray(leg_m, dtype=np.float64), (len(x),))
    columns = []
    for angle in ANGLES:
        amp, phase = x[:, _col(f"{angle}_amplitude")], x[:, _col(f"{angle}_phase")]
        columns += [amp * np.cos(phase), amp * np.sin(phase), x[:, _col(f"{angle}_offset")]]
    hands = x[:, _col("hand_distance_max_q1"):_col("hand_distance_max_q1") + QUARTERS] / leg[:, None]
    speed = x[:, _col("root_speed_mean_q1"):_col("root_speed_mean_q1") + QUARTERS] / np.sqrt(GRAVITY * leg)[:, None]
    timing = np.asarray(durations_s, dtype=np.float64) / np.sqrt(leg / GRAVITY)
    stride = np.asarray(strides_m, dtype=np.float64) / leg
    knees = []
    for k in (0, 3):
        amp, phase = extra[:, k], extra[:, k + 1]
        knees += [amp * np.cos(phase), amp * np.sin(phase), extra[:, k + 2]]
    return np.column_stack([*columns, hands, speed, timing, stride, *knees, extra[:, 6], extra[:, 7]])


def feature_mask(unreliable: dict[str, str]) -> np.ndarray:
    """True for the features whose every source figure the query shows reliably."""
    return np.array([not any(s in unreliable for s in _SOURCE[name]) for name in FEATURE_NAMES])


def feature_scale(features: np.ndarray) -> np.ndarray:
    """Per-feature spread of the database's feature rows (std, floored so a constant feature counts little)."""
    if len(features) < 2:
        return np.ones(features.shape[1])
    std = features.std(axis=0)
    return np.maximum(std, 1e-3 * max(float(np.median(std)), 1e-9))


@dataclass(frozen=True)
class WeightFit:
    """The fitted blend: walk indices with non-zero weight, their weights (sum 1), the candidates tried,
    the standardized residual of the fit and that of the best single candidate, and how many near
    candidates were left out as not blendable with the nearest."""

    indices: np.ndarray
    weights: np.ndarray
    candidates: np.ndarray
    residual: float
    nearest_residual: float
    incompatible: int


def rotation_gap_deg(rotations: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """How far each cycle's joint rotations (K, S+1, J, 4) are from each anchor cycle's (``anchors``, A
    indices into the K): per joint the mean angle over phase samples, then the ``GAP_PERCENTILE``-th
    percentile over joints, in degrees, (A, K); every anchor in one pass."""
    r = np.asarray(rotations, dtype=np.float64)
    dot = np.abs(np.einsum("ksjq,asjq->aksj", r, r[np.asarray(anchors)], optimize=True))
    np.minimum(dot, 1.0, out=dot)
    per_joint = np.degrees(2 * np.arccos(dot).mean(axis=2))
    return np.percentile(per_joint, GAP_PERCENTILE, axis=2)


def _nnls_blend(query: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, float]:
    """Weights (K,) ≥ 0 summing to one with rows (K, F) blended nearest ``query`` (F,), and the residual."""
    design = np.vstack([rows.T, np.full(len(rows), SUM_TO_ONE_WEIGHT)])
    w, _ = nnls(design, np.concatenate([query, [SUM_TO_ONE_WEIGHT]]))
    w = w / w.sum() if w.sum() > 0 else np.eye(len(rows))[0]
    return w, float(np.linalg.norm(w @ rows - query))


def fit_weights(query: np.ndarray, features: np.ndarray, scale: np.ndarray, mask: np.ndarray,
                candidates: np.ndarray, rotations, n_candidates: int = N_CANDIDATES) -> WeightFit:
    """Non-negative weights summing to one over walks of ``candidates`` near the query in standardized
    feature space, minimizing the standardized residual of the blended features. Only walks that blend
    with each other take part (joint rotations within ``MAX_ROTATION_GAP_DEG`` of an anchor walk's): each
    of the ``N_ANCHORS`` nearest candidates is tried as the anchor, with the ``n_candidates`` nearest walks
    blendable with it, and the fit with the least residual wins. ``rotations`` are the database's cycles
    (N, S+1, J, 4), indexed by candidate."""
    use = np.flatnonzero(mask)
    if len(use) == 0:  # nothing reliable to fit: the candidate nearest by every feature
        use = np.arange(len(scale))
    z = (features[candidates][:, use] - query[use]) / scale[use]
    distance = np.linalg.norm(z, axis=1)
    order = nearest(distance, COMPATIBILITY_POOL * n_candidates)
    near = candidates[order]
    rows = np.sort(near)
    loaded = np.asarray(rotations[rows], dtype=np.float64)
    position = {int(r): k for k, r in enumerate(rows)}
    best = None
    anchors = near[:N_ANCHORS]
    gaps = rotation_gap_deg(loaded, [position[int(a)] for a in anchors])
    for gap in gaps:
        pool = np.array([k for k in near if gap[position[int(k)]] <= MAX_ROTATION_GAP_DEG][:n_candidates])
        w, residual = _nnls_blend(query[use] / scale[use], features[pool][:, use] / scale[use])
        if best is None or residual < best[2] - 1e-9:
            best = (pool, w, residual, len(near) - int(np.sum(gap <= MAX_ROTATION_GAP_DEG)))
    pool, w, residual, incompatible = best
    keep = w > 1e-4
    return WeightFit(pool[keep], w[keep] / w[keep].sum(), pool, residual, float(distance[order[0]]), incompatible)
