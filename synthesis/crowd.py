"""Crowds: many distinct gaits from a small database (families around several seed walks), placed on one
floor, optionally rendered as one scene through the renderer.

Seeds are spread over the database by farthest-point sampling in the standardized descriptor space. Each
seed's family blends the seed with the other walks the classifier calls similar to it, weighted by inverse
distance, and random-walks those weights. Bodies vary
too: each member's skeleton is the reference scaled to a height drawn around the reference's.
"""

from __future__ import annotations

import math
import os

import numpy as np
from scipy.spatial.distance import pdist

from analysis.classifier import SIMILAR
from motion import Motion
from motion.errors import GaitwebError

from .blend import inverse_distance_weights
from .database import GaitDatabase, descriptor_distances
from .family import grow_family
from .pipeline import K_FALLBACK, MAX_BLEND, OUTPUT_FPS, SimilarityModel

MEMBERS_PER_SEED = 4
HEIGHT_SPREAD = 0.06
LANE_M = 1.2
ROW_M = 1.8


def spread_seeds(database: GaitDatabase, n: int) -> list[int]:
    """``n`` walks far apart in descriptor space: start from the walk nearest the centre, then repeatedly
    take the walk farthest from those chosen."""
    X = database.descriptors
    centre = np.median(X, axis=0)
    chosen = [int(np.argmin(descriptor_distances(centre, X, database.scale)))]
    nearest = descriptor_distances(X[chosen[0]], X, database.scale)
    while len(chosen) < min(n, len(database)):
        chosen.append(int(np.argmax(nearest)))
        nearest = np.minimum(nearest, descriptor_distances(X[chosen[-1]], X, database.scale))
    return chosen


def seed_blend(database: GaitDatabase, model: SimilarityModel, seed_index: int) -> tuple[np.ndarray, np.ndarray, str]:
    """(indices, weights, mode) to blend around a seed walk: the seed and the other walks the model calls
    similar to it (the nearest others when none is), by inverse distance, the seed counted at half the
    nearest other's distance (at its true distance, 0, it would take all the weight)."""
    x = database.descriptors[seed_index]
    others = np.array([i for i in range(len(database)) if i != seed_index], dtype=int)
    if len(others) == 0:
        return np.array([seed_index]), np.ones(1), "seed_only"
    labels, _ = model.predict_similar(x, database.descriptors[others])
    d = database.distances(x)[others]
    similar = np.flatnonzero(np.asarray(labels) == SIMILAR)
    if len(similar):
        pick, mode = similar[np.argsort(d[similar], kind="stable")[:MAX_BLEND - 1]], "similar"
    else:
        pick, mode = np.argsort(d, kind="stable")[:K_FALLBACK], "fallback_nearest"
    distances = np.concatenate([[0.5 * max(float(d[pick].min()), 1e-6)], d[pick]])
    return np.concatenate([[seed_index], others[pick]]), inverse_distance_weights(distances), mode


def crowd(database: GaitDatabase, model: SimilarityModel, *, count: int, epsilon: float = 0.2, seed: int = 0,
          n_cycles: int = 4, fps: float = OUTPUT_FPS) -> tuple[list[Motion], dict]:
    """``count`` distinct walkers laid out in lanes and rows on one floor, with the crowd report."""
    if count < 1:
        raise GaitwebError(f"--count must be at least 1, got {count}")
    rng = np.random.default_rng(seed)
    seeds = spread_seeds(database, math.ceil(count / MEMBERS_PER_SEED))
    sizes = [count // len(seeds) + (k < count % len(seeds)) for k in range(len(seeds))]
    motions, descriptors, groups = [], [], []
    for seed_index, size in zip(seeds, sizes, strict=True):
        if size == 0:
            continue
        indices, weights, mode = seed_blend(database, model, seed_index)
        heights = np.clip(1.0 + HEIGHT_SPREAD * rng.standard_normal(size), 0.85, 1.15)
        members = []
        for h in heights:
            grown, _, _ = grow_family(database.descriptors[seed_index], database, model, indices, weights,
                                      database.skeleton.scaled(float(h)), count=1, epsilon=epsilon,
                                      seed=int(rng.integers(1 << 31)), n_cycles=n_cycles, fps=fps)
            members.append(grown[0])
            weights = grown[0].weights
        groups.append({"seed": database.info[seed_index]["id"], "mode": mode, "members": size,
                       "blended_walks": [database.info[i]["id"] for i in indices],
                       "height_scales": heights.round(4).tolist()})
        motions.extend(m.motion for m in members)
        descriptors.extend(m.descriptor for m in members)
    placed = [place(m, k, count, rng) for k, m in enumerate(motions)]
    X = np.stack(descriptors)
    pairwise = pdist(X, lambda a, b: descriptor_distances(a, b[None], database.scale)[0]) if len(X) > 1 else np.zeros(0)
    report = {"count": len(placed), "seeds": groups, "epsilon": epsilon,
              "min_pairwise_distance": float(pairwise.min()) if pairwise.size else None,
              "median_pairwise_distance": float(np.median(pairwise)) if pairwise.size else None,
              "all_distinct": bool(pairwise.size == 0 or pairwise.min() > 1e-6)}
    return placed, report


def place(motion: Motion, k: int, count: int, rng: np.random.Generator) -> Motion:
    """Walker ``k`` moved to its lane and row (lanes side by side along X, rows staggered along Z)."""
    lanes = max(1, math.ceil(math.sqrt(count)))
    lane, row = k % lanes, k // lanes
    offset = np.array([(lane - (lanes - 1) / 2) * LANE_M, 0.0, -row * ROW_M + rng.uniform(-0.3, 0.3)])
    return motion.copy(root_positions=motion.root_positions + offset, source=f"crowd member {k}")


def render_crowd_scene(motions: list[Motion], path: str | os.PathLike, seed: int = 0) -> dict:
    """Render the crowd as one scene: default avatars of the members' heights in varied clothes."""
    from renderer.avatar import AvatarAttributes, default_avatar
    from renderer.clips import render_crowd

    rng = np.random.default_rng(seed)
    palette = ["#4a6fa5", "#a54a4a", "#4aa56f", "#a5924a", "#6f4aa5", "#4a9aa5", "#a56f4a", "#5a5a5a"]
    avatars = [default_avatar(AvatarAttributes(height=float(m.skeleton.height()) + 0.1,
                                               top=palette[k % len(palette)],
                                               bottom=palette[int(rng.integers(len(palette)))]))
               for k, m in enumerate(motions)]
    info = render_crowd(motions, avatars, path)
    return {"video": str(path), "frames": getattr(info, "n_frames", None)}
