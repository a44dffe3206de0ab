"""A person's proportions from a capture, and fitting a skeleton to them (same topology, offsets rescaled).

Bone lengths are measured between canonical joints (e.g. knee → ankle) as the median distance over the
frames where both are tracked, which is robust to a sensor's jitter and dropouts. Each segment of the
target skeleton between two canonical joints is scaled to the measured length (the joints in between,
such as CMU's ``LHipJoint``, scale with it); joints outside any measured segment (fingers, end sites, a
segment the sensor does not see) scale by the median of the measured ratios. Left and right are made
equal (their mean). Ratios are clipped to
``RATIO_LIMITS`` so that one bad joint cannot deform the body.
"""

from __future__ import annotations

import numpy as np

from motion import Motion, Skeleton
from motion.errors import GaitwebError
from motion.motion import TRACKED
from motion.signal import nanmedian

RATIO_LIMITS = (0.6, 1.6)


def canonical_parent(skeleton: Skeleton, joint: int) -> int | None:
    """Nearest strict ancestor of ``joint`` that carries a canonical name."""
    j = int(skeleton.parents[joint])
    while j >= 0 and skeleton.canonical_of[j] is None:
        j = int(skeleton.parents[j])
    return j if j >= 0 else None


def segments(skeleton: Skeleton) -> list[tuple[str, str]]:
    """(canonical parent, canonical child) pairs of the skeleton's segments."""
    pairs = []
    for j, name in enumerate(skeleton.canonical_of):
        parent = canonical_parent(skeleton, j) if name is not None else None
        if parent is not None:
            pairs.append((skeleton.canonical_of[parent], name))
    return pairs


def measure_segments(capture: Motion, pairs: list[tuple[str, str]]) -> dict[tuple[str, str], float]:
    """Median length (m) of each (canonical, canonical) segment the capture has, over the frames where both
    ends are tracked (at least 3); every segment in one pass."""
    sk = capture.skeleton
    present = [(a, b) for a, b in pairs if sk.has(a, b)]
    if not present:
        return {}
    ends = np.array([sk.require(a, b) for a, b in present])
    positions = capture.world_positions()
    d = np.linalg.norm(positions[:, ends[:, 1]] - positions[:, ends[:, 0]], axis=2)
    ok = np.isfinite(d)
    if capture.tracking is not None:
        ok &= (capture.tracking[:, ends[:, 0]] == TRACKED) & (capture.tracking[:, ends[:, 1]] == TRACKED)
    median = nanmedian(np.where(ok, d, np.nan))
    return {pair: float(m) for pair, m, n in zip(present, median, ok.sum(axis=0), strict=True) if n >= 3}


def symmetric(lengths: dict[str, float]) -> dict[str, float]:
    """Left and right segment lengths replaced by their mean: a sensor's noise differs per side, a body's
    bones hardly do, and unequal legs could not both reach the floor."""
    out = dict(lengths)
    for name, length in lengths.items():
        if name.startswith("left_") and f"right_{name[5:]}" in lengths:
            out[name] = out[f"right_{name[5:]}"] = (length + lengths[f"right_{name[5:]}"]) / 2
    return out


def fit_to_capture(skeleton: Skeleton, capture: Motion) -> tuple[Skeleton, dict]:
    """``skeleton`` with its offsets rescaled to the capture's bone lengths, and a summary (measured
    segments, ratios, the leg-length ratio used to scale the root path)."""
    pairs = segments(skeleton)
    measured = measure_segments(capture, pairs)
    if not measured:
        raise GaitwebError(f"{capture.source or 'capture'}: no bone length can be measured "
                           "(no pair of canonical joints shared with the synthesis skeleton)")
    ratio = np.full(skeleton.n_joints, np.nan)
    by_child = symmetric({b: length for (_, b), length in measured.items()})
    for j, name in enumerate(skeleton.canonical_of):
        if name not in by_child:
            continue
        top = canonical_parent(skeleton, j)
        chain_length = skeleton.chain_length(top, j)
        if chain_length <= 1e-9:
            continue
        r = float(np.clip(by_child[name] / chain_length, *RATIO_LIMITS))
        k = j
        while k != top:
            if np.isnan(ratio[k]):
                ratio[k] = r
            k = int(skeleton.parents[k])
    fallback = float(np.nanmedian(ratio)) if np.isfinite(ratio).any() else 1.0
    ratio = np.where(np.isnan(ratio), fallback, ratio)
    ratio[0] = 1.0
    fitted = Skeleton(skeleton.names, skeleton.parents.copy(), skeleton.offsets * ratio[:, None],
                      {j: o * ratio[j] for j, o in skeleton.end_sites.items()})
    leg_ratio = fitted.leg_length() / skeleton.leg_length() if skeleton.has("left_hip", "left_ankle") else fallback
    return fitted, {"segments_measured": {f"{a}-{b}": round(v, 4) for (a, b), v in measured.items()},
                    "ratio_median": fallback, "leg_ratio": float(leg_ratio)}


def parent_names(skeleton: Skeleton) -> dict[str, str | None]:
    """Each joint's parent, by name (None for the root)."""
    return {n: (skeleton.names[p] if p >= 0 else None) for n, p in zip(skeleton.names, skeleton.parents, strict=True)}


def adopt_skeleton(skeleton: Skeleton, target: Skeleton) -> tuple[Skeleton, float]:
    """``target``'s offsets on ``skeleton``'s joints (matched by name; the hierarchies must agree), and the
    leg-length ratio. Other topologies need retargeting (:func:`motion.retarget.retarget`)."""
    if parent_names(skeleton) != parent_names(target):
        raise GaitwebError(f"skeleton to retarget to ({target.n_joints} joints, root {target.names[0]!r}) does not "
                           f"have the synthesis skeleton's joints and hierarchy ({skeleton.n_joints} joints)")
    order = [target.index_of[n] for n in skeleton.names]
    fitted = Skeleton(skeleton.names, skeleton.parents.copy(), target.offsets[order],
                      {skeleton.index_of[target.names[j]]: o for j, o in target.end_sites.items()})
    return fitted, fitted.leg_length() / skeleton.leg_length()
