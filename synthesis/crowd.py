"""Crowds: many distinct gaits from a small database (families around several seed walks), placed on one
floor, optionally rendered as one scene through the renderer.

Seeds are spread over the database by farthest-point sampling in the standardized descriptor space. Each
seed's family blends the seed (half the weight, more for an outlying seed) with the other walks the
classifier calls similar to it (the rest, by inverse distance), and random-walks those weights; members
must stay similar to the seed (checked at the reference body size). Bodies vary too: each accepted member
is then put on the reference skeleton scaled to a height drawn around the reference's, and planted again.
"""

from __future__ import annotations

import math
import os

import numpy as np

from analysis.classifier import SIMILAR
from motion import Motion
from motion.errors import GaitwebError

from .blend import inverse_distance_weights
from .database import GaitDatabase, descriptor_distances, pairwise_distances
from .family import Member, grow_family
from .pipeline import K_FALLBACK, MAX_BLEND, OUTPUT_FPS, SimilarityModel, gait_from_weights, output_descriptor

MEMBERS_PER_SEED = 4
SEED_SHARES = (0.5, 0.7, 0.85)
EPSILON_RETRIES = 2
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


def seed_blend(database: GaitDatabase, model: SimilarityModel, seed_index: int,
               share: float = 0.5) -> tuple[np.ndarray, np.ndarray, str]:
    """(indices, weights, mode) to blend around a seed walk: the seed with ``share`` of the weight and
    the other walks the model calls similar to it (the nearest others when none is) sharing the rest by
    inverse distance, so members stay near their seed while the random walk varies them."""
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
    weights = np.concatenate([[share], (1 - share) * inverse_distance_weights(np.maximum(d[pick], 1e-9))])
    return np.concatenate([[seed_index], others[pick]]), weights, mode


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
        heights = np.clip(1.0 + HEIGHT_SPREAD * rng.standard_normal(size), 0.85, 1.15)
        members, weights = [], None
        for h in heights:
            member, indices, mode = grow_member(database, model, seed_index, weights, epsilon,
                                                int(rng.integers(1 << 31)), n_cycles, fps)
            weights = member.weights
            resized, _ = gait_from_weights(database, indices, weights, database.skeleton.scaled(float(h)), n_cycles, fps)
            members.append(Member(resized, weights, output_descriptor(resized), member.probability))
        groups.append({"seed": database.info[seed_index]["id"], "mode": mode, "members": size,
                       "blended_walks": [database.info[i]["id"] for i in indices],
                       "height_scales": heights.round(4).tolist()})
        motions.extend(m.motion for m in members)
        descriptors.extend(m.descriptor for m in members)
    placed = [place(m, k, count, rng) for k, m in enumerate(motions)]
    X = np.stack(descriptors)
    pairwise = pairwise_distances(X, database.scale)
    report = {"count": len(placed), "seeds": groups, "epsilon": epsilon,
              "min_pairwise_distance": float(pairwise.min()) if pairwise.size else None,
              "median_pairwise_distance": float(np.median(pairwise)) if pairwise.size else None,
              "all_distinct": bool(pairwise.size == 0 or pairwise.min() > 1e-6)}
    return placed, report


def grow_member(database: GaitDatabase, model: SimilarityModel, seed_index: int, weights: np.ndarray | None,
                epsilon: float, seed: int, n_cycles: int, fps: float) -> tuple[Member, np.ndarray, str]:
    """The next member of a seed's family (and the walks it blends, and how they were chosen). It steps from
    ``weights`` (the previous member's) when given; if no step stays similar to the seed, ε is halved, and
    for a first member the seed's share is raised (an outlying seed is far from every other walk)."""
    shares = SEED_SHARES[:1] if weights is not None else SEED_SHARES
    last_error = None
    for share in shares:
        indices, start, mode = seed_blend(database, model, seed_index, share)
        start = start if weights is None else weights
        for halvings in range(EPSILON_RETRIES + 1):
            try:
                grown, _, _ = grow_family(database.descriptors[seed_index], database, model, indices, start, database.skeleton,
                                          count=1, epsilon=epsilon / 2 ** halvings, seed=seed, n_cycles=n_cycles, fps=fps)
                return grown[0], indices, mode
            except GaitwebError as err:
                last_error = err
    raise GaitwebError(f"crowd: no member similar to seed {database.info[seed_index]['id']}: {last_error}")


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
