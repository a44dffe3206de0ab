"""Gait families (paper section 5.4): many distinct gaits that all stay similar to one query.

A random walk on the blend weight vector: each step adds ε times a random unit direction, scaled
elementwise by the current weights (so a walk keeps its share's order of magnitude and an unused walk stays
unused); weights are clipped at zero and renormalized. Every proposed member is synthesized, described
and classified against the query; a member the classifier no longer calls similar is rejected and the
step retried from the last accepted weights. Members are the accepted states in order; the report holds
their weights, probabilities and pairwise descriptor distances.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import squareform

from analysis.classifier import SIMILAR
from motion import Motion, Skeleton
from motion.errors import GaitwebError

from .database import GaitDatabase, descriptor_distances, pairwise_distances
from .pipeline import (
    OUTPUT_FPS,
    SimilarityModel,
    fitted_skeleton,
    gait_from_weights,
    output_descriptor,
    read_query,
    select,
)

MAX_TRIES_PER_MEMBER = 25
MIN_SUPPORT = 3


def random_step(weights: np.ndarray, epsilon: float, rng: np.random.Generator) -> np.ndarray:
    """One step of the weight random walk: w + ε·u⊙w for a random unit vector u, clipped ≥ 0, normalized."""
    u = rng.standard_normal(len(weights))
    u /= np.linalg.norm(u)
    stepped = np.clip(weights + epsilon * u * weights, 0.0, None)
    return stepped / stepped.sum() if stepped.sum() > 0 else weights


@dataclass
class Member:
    motion: Motion
    weights: np.ndarray
    descriptor: np.ndarray
    probability: float


def family_support(x_query: np.ndarray, database: GaitDatabase, indices: np.ndarray,
                   weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The walks a family blends: the selection, widened to the ``MIN_SUPPORT`` nearest walks when it has
    fewer (a one-walk selection could not vary), with a small weight share for the added ones."""
    if len(indices) >= MIN_SUPPORT or len(database) <= len(indices):
        return indices, weights
    extra = [i for i in np.argsort(database.distances(x_query)) if i not in set(indices.tolist())]
    extra = np.array(extra[:MIN_SUPPORT - len(indices)], dtype=int)
    widened = np.concatenate([weights, np.full(len(extra), 0.1 * weights.min())])
    return np.concatenate([indices, extra]), widened / widened.sum()


def grow_family(x_query: np.ndarray, database: GaitDatabase, model: SimilarityModel, indices: np.ndarray,
                weights: np.ndarray, skeleton: Skeleton, *, count: int, epsilon: float, seed: int = 0,
                n_cycles: int = 4, fps: float = OUTPUT_FPS) -> tuple[list[Member], np.ndarray, int]:
    """``count`` members around the blend (indices, weights), each still similar to ``x_query``; also the
    walks blended (the support) and the number of rejected proposals."""
    if count < 1:
        raise GaitwebError(f"--count must be at least 1, got {count}")
    if not epsilon > 0:
        raise GaitwebError(f"--epsilon must be positive, got {epsilon}")
    rng = np.random.default_rng(seed)
    indices, current = family_support(x_query, database, np.asarray(indices), np.asarray(weights, dtype=np.float64))
    members: list[Member] = []
    rejected = 0
    while len(members) < count:
        for _ in range(MAX_TRIES_PER_MEMBER):
            proposal = random_step(current, epsilon, rng)
            motion, _ = gait_from_weights(database, indices, proposal, skeleton, n_cycles, fps)
            x = output_descriptor(motion)
            labels, probabilities = model.predict_similar(x_query, x[None])
            if labels[0] == SIMILAR:
                break
            rejected += 1
        else:
            raise GaitwebError(f"family: no similar member found in {MAX_TRIES_PER_MEMBER} tries after "
                               f"{len(members)} members; try a smaller --epsilon than {epsilon}")
        current = proposal
        members.append(Member(motion, proposal, x, float(probabilities[0])))
    return members, indices, rejected


def family_report(members: list[Member], x_query: np.ndarray, database: GaitDatabase, indices: np.ndarray,
                  rejected: int, epsilon: float) -> dict:
    """Weights, probabilities, distances to the query and pairwise descriptor distances of the members."""
    X = np.stack([m.descriptor for m in members])
    pairwise = squareform(pairwise_distances(X, database.scale))
    off_diagonal = pairwise[~np.eye(len(members), dtype=bool)]
    return {
        "epsilon": epsilon,
        "rejected_proposals": rejected,
        "blended_walks": [database.info[i]["id"] for i in indices],
        "members": [{"weights": m.weights.round(6).tolist(), "probability_similar": m.probability,
                     "distance_to_query": float(descriptor_distances(x_query, m.descriptor[None], database.scale)[0])}
                    for m in members],
        "pairwise_distances": pairwise.round(6).tolist(),
        "min_pairwise_distance": float(off_diagonal.min()) if off_diagonal.size else None,
        "all_distinct": bool(off_diagonal.size == 0 or off_diagonal.min() > 1e-6),
    }


def family(query: Motion | str | os.PathLike, database: GaitDatabase, model: SimilarityModel, *, count: int,
           epsilon: float, seed: int = 0, n_cycles: int = 4, skeleton: Skeleton | None = None,
           fps: float = OUTPUT_FPS) -> tuple[list[Motion], dict]:
    """A family of ``count`` gaits similar to the capture ``query``, with its report."""
    q = read_query(query)
    chosen = select(q.descriptor, database, model)
    target, proportions = fitted_skeleton(database, q, skeleton)
    members, support, rejected = grow_family(q.descriptor, database, model, chosen.indices, chosen.weights, target,
                                    count=count, epsilon=epsilon, seed=seed, n_cycles=n_cycles, fps=fps)
    report = family_report(members, q.descriptor, database, support, rejected, epsilon)
    report.update({"query": q.capture.source, "mode": chosen.mode, "fallback_used": chosen.mode == "fallback_nearest",
                   "proportions": proportions})
    return [m.motion for m in members], report
