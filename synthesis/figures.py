"""Gait figures the paper's descriptor leaves out but a blend carries: knees, step width, trunk lean.

The descriptor watches thighs, forearms, hands and the root; a blend also decides how the knees bend,
how wide the feet are set and how the trunk leans, and the edit does not touch those. So the weight fit
also asks the blend to reproduce, per cycle, from joint positions (sensor captures work too):

* each knee's flexion (π − the hip–knee–ankle angle) as a sinusoid over the cycle, (A, φ, c) on the left
  foot's clock;
* the step width: the median lateral distance between the ankles, over the leg length;
* the trunk lean: the mean sagittal angle of pelvis → neck against the vertical (positive forward).

``FIGURE_NAMES`` orders them: knee fits left then right (A, φ, c), step width, trunk lean.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from analysis.descriptor import CycleLike, fit_sinusoids
from motion import Motion, Skeleton
from motion.quaternions import cross
from motion.signal import norm_last

FIGURE_NAMES: tuple[str, ...] = (
    *(f"{side}_knee_{part}" for side in ("left", "right") for part in ("amplitude", "phase", "offset")),
    "step_width_per_leg", "trunk_lean",
)
FIGURE_PHASES = np.array([1, 4])
"""Columns of FIGURE_NAMES on the circle (the knee phases)."""
SAMPLES = 64
_UP = np.array([0.0, 1.0, 0.0])


def _joints(skeleton: Skeleton) -> dict[str, int]:
    names = [f"{s}_{j}" for s in ("left", "right") for j in ("hip", "knee", "ankle")]
    index = dict(zip(names, skeleton.require(*names, context="gait figures"), strict=True))
    index["pelvis"] = skeleton.canonical.get("pelvis", -1)
    index["neck"] = skeleton.canonical.get("neck", skeleton.canonical.get("chest", skeleton.canonical.get("head", -1)))
    return index


def figures_of_samples(pos: np.ndarray, forward: np.ndarray, skeleton: Skeleton, leg_m: float) -> np.ndarray:
    """Per-cycle figures (C, 8) from joint positions at uniform phases of each cycle (C, S, J, 3) (the
    first sample at the cycle's starting toe-off, the last before its end) and each cycle's unit
    horizontal forward direction (C, 3)."""
    j = _joints(skeleton)
    phase = np.arange(pos.shape[1]) / pos.shape[1]
    rows = []
    for side in ("left", "right"):
        thigh = pos[:, :, j[f"{side}_knee"]] - pos[:, :, j[f"{side}_hip"]]
        shank = pos[:, :, j[f"{side}_ankle"]] - pos[:, :, j[f"{side}_knee"]]
        cosine = np.einsum("csk,csk->cs", -thigh, shank) / (norm_last(thigh) * norm_last(shank))
        rows.append(fit_sinusoids(np.pi - np.arccos(np.clip(cosine, -1.0, 1.0)), phase))
    lateral = cross(_UP, forward)
    ankles = pos[:, :, j["left_ankle"]] - pos[:, :, j["right_ankle"]]
    width = np.median(np.abs(np.einsum("csk,ck->cs", ankles, lateral)), axis=1) / leg_m
    pelvis = pos[:, :, j["pelvis"]] if j["pelvis"] >= 0 else (pos[:, :, j["left_hip"]] + pos[:, :, j["right_hip"]]) / 2
    if j["neck"] >= 0:
        trunk = pos[:, :, j["neck"]] - pelvis
        lean = np.arctan2(np.einsum("csk,ck->cs", trunk, forward), trunk @ _UP).mean(axis=1)
    else:
        lean = np.full(len(pos), np.nan)
    return np.column_stack([*rows, width, lean])


def motion_figures(motion: Motion, cycles: Sequence[CycleLike], leg_m: float) -> np.ndarray:
    """Per-cycle figures (C, 8) of a motion's cycles, sampled at ``SAMPLES`` uniform phases of each."""
    pos = motion.world_positions()
    phase = np.arange(SAMPLES) / SAMPLES
    starts = np.array([c.start_frame for c in cycles], dtype=np.float64)
    ends = np.array([c.end_frame for c in cycles], dtype=np.float64)
    at = starts[:, None] + phase[None] * (ends - starts)[:, None]
    below = np.clip(np.floor(at).astype(int), 0, len(pos) - 2)
    w = (at - below)[..., None, None]
    samples = pos[below] * (1 - w) + pos[below + 1] * w
    j = _joints(motion.skeleton)
    root = samples[:, :, j["pelvis"]] if j["pelvis"] >= 0 else samples[:, :, [j["left_hip"], j["right_hip"]]].mean(2)
    travel = (root[:, -1] - root[:, 0]) * np.array([1.0, 0.0, 1.0])
    norm = norm_last(travel)[:, None]
    forward = np.where(norm > 1e-6, travel / np.maximum(norm, 1e-9), np.array([0.0, 0.0, 1.0]))
    return figures_of_samples(samples, forward, motion.skeleton, leg_m)


def database_figures(rotations: np.ndarray, roots: np.ndarray, skeleton: Skeleton, chunk: int = 256) -> np.ndarray:
    """Figures (N, 8) of stored database cycles (N, S+1, J, 4) and roots (N, S+1, 3) in leg lengths on
    ``skeleton``, in their heading frames (+Z forward); ``chunk`` walks at a time, so a large memory-mapped
    database is never loaded whole."""
    legs = skeleton.leg_length()
    rows = []
    for start in range(0, len(rotations), chunk):
        rot = np.asarray(rotations[start:start + chunk], dtype=np.float64)
        n, s1 = rot.shape[:2]
        flat = Motion(skeleton, 30.0, rotations=rot.reshape(n * s1, -1, 4),
                      root_positions=np.asarray(roots[start:start + chunk], dtype=np.float64).reshape(n * s1, 3) * legs)
        pos = flat.world_positions().reshape(n, s1, -1, 3)[:, :-1]
        rows.append(figures_of_samples(pos, np.tile([0.0, 0.0, 1.0], (n, 1)), skeleton, legs))
    return np.vstack(rows)
