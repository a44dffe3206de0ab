"""Skeleton: joint names, parents and rest offsets (metres), with canonical-joint lookup."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import GaitwebError, MissingJointsError
from .names import CANONICAL_JOINTS, canonical_name, mirror_name, priority


@dataclass(eq=False)
class Skeleton:
    """A joint hierarchy in topological order (every parent before its children).

    ``offsets[j]`` is joint j's rest position relative to its parent, in metres; ``end_sites`` maps a
    joint index to the offset of its BVH ``End Site`` (kept so files round-trip). ``canonical`` maps the
    canonical vocabulary of :mod:`motion.names` to joint indices; unknown joints are kept, unmapped.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.names = list(self.names)
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        n = len(self.names)
        if self.parents.shape != (n,) or self.offsets.shape != (n, 3):
            raise GaitwebError(f"skeleton: {n} names but parents {self.parents.shape}, offsets {self.offsets.shape}")
        if n == 0:
            raise GaitwebError("skeleton has no joints")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise GaitwebError(f"skeleton has duplicate joint names: {', '.join(dup)}")
        for j, p in enumerate(self.parents):
            if p >= j or (p < 0 and j != 0) or (j == 0 and p != -1):
                raise GaitwebError(f"skeleton joint {self.names[j]!r}: parent {p} breaks topological order")

    # ------------------------------------------------------------------ lookup
    def __len__(self) -> int:
        return len(self.names)

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @cached_property
    def index_of(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    def index(self, name: str) -> int:
        """Index of a joint given by its own name or by a canonical name."""
        if name in self.index_of:
            return self.index_of[name]
        if name in self.canonical:
            return self.canonical[name]
        raise MissingJointsError([name])

    @cached_property
    def canonical(self) -> dict[str, int]:
        """Canonical joint name → index; when several joints map to one name the best-ranked, then the
        one nearest the root, wins."""
        best: dict[str, tuple[int, int, int]] = {}
        for j, name in enumerate(self.names):
            c = canonical_name(name)
            if c is None:
                continue
            key = (priority(name), self.depth[j], j)
            if c not in best or key < best[c]:
                best[c] = key
        return {c: best[c][2] for c in CANONICAL_JOINTS if c in best}

    @cached_property
    def canonical_of(self) -> list[str | None]:
        """For each joint, the canonical name it carries (or None)."""
        inverse = {j: c for c, j in self.canonical.items()}
        return [inverse.get(j) for j in range(self.n_joints)]

    def require(self, *canonical: str, context: str = "") -> list[int]:
        """Indices of canonical joints, raising one error that names every missing joint."""
        missing = [c for c in canonical if c not in self.canonical]
        if missing:
            raise MissingJointsError(missing, context)
        return [self.canonical[c] for c in canonical]

    def has(self, *canonical: str) -> bool:
        return all(c in self.canonical for c in canonical)

    # ------------------------------------------------------------- structure
    @cached_property
    def depth(self) -> np.ndarray:
        d = np.zeros(self.n_joints, dtype=np.int64)
        for j in range(1, self.n_joints):
            d[j] = d[self.parents[j]] + 1
        return d

    @cached_property
    def levels(self) -> list[np.ndarray]:
        """Joints grouped by depth below the root (depth 1, 2, …), so forward kinematics takes one
        vectorized step per level instead of one per joint."""
        return [np.flatnonzero(self.depth == d) for d in range(1, int(self.depth.max(initial=0)) + 1)]

    @cached_property
    def _ancestry(self) -> np.ndarray:
        """(J, J) booleans: [k, j] when j is k or one of its ancestors; one vectorized step per level."""
        inside = np.eye(self.n_joints, dtype=bool)
        for level in self.levels:
            inside[level] |= inside[self.parents[level]]
        return inside

    def subtree(self, joint: int) -> np.ndarray:
        """The joint and every joint below it, in index order."""
        return np.flatnonzero(self._ancestry[:, joint])

    @cached_property
    def children(self) -> list[list[int]]:
        kids: list[list[int]] = [[] for _ in self.names]
        for j, p in enumerate(self.parents):
            if p >= 0:
                kids[p].append(j)
        return kids

    @property
    def bone_lengths(self) -> np.ndarray:
        """Length of each joint's offset from its parent (0 for the root)."""
        lengths = np.linalg.norm(self.offsets, axis=1)
        lengths[0] = 0.0
        return lengths

    def rest_positions(self) -> np.ndarray:
        """World joint positions in the rest pose (root at its offset)."""
        pos = np.zeros((self.n_joints, 3))
        pos[0] = self.offsets[0]
        for j in range(1, self.n_joints):
            pos[j] = pos[self.parents[j]] + self.offsets[j]
        return pos

    def height(self) -> float:
        """Rest-pose vertical extent (head-top excluded), a size estimate used for unit detection."""
        pos = self.rest_positions()
        ends = [pos[j] + o for j, o in self.end_sites.items()]
        allpos = np.vstack([pos, *ends]) if ends else pos
        return float(np.ptp(allpos[:, 1]))

    def leg_length(self) -> float:
        """Hip-to-ankle length in the rest pose (mean of both legs), summing bone lengths; measured once
        per skeleton (a synthesis asks about a hundred times; the offsets are never changed in place)."""
        return self._leg_length

    @cached_property
    def _leg_length(self) -> float:
        lengths = []
        for side in ("left", "right"):
            if self.has(f"{side}_hip", f"{side}_ankle"):
                hip, ankle = self.require(f"{side}_hip", f"{side}_ankle")
                lengths.append(self.chain_length(hip, ankle))
        if not lengths:
            raise MissingJointsError(["left_hip", "left_ankle"], "leg length")
        return float(np.mean(lengths))

    def chain_length(self, ancestor: int, descendant: int) -> float:
        """Sum of bone lengths from ``ancestor`` down to ``descendant``."""
        total, j = 0.0, descendant
        while j != ancestor:
            if j < 0:
                raise GaitwebError(f"{self.names[descendant]} is not below {self.names[ancestor]}")
            total += float(np.linalg.norm(self.offsets[j]))
            j = int(self.parents[j])
        return total

    # ------------------------------------------------------------- derived
    def scaled(self, factor: float) -> Skeleton:
        return Skeleton(self.names, self.parents.copy(), self.offsets * factor,
                        {j: o * factor for j, o in self.end_sites.items()})

    def mirror_map(self) -> np.ndarray:
        """Index permutation that swaps left and right joints (identity for central joints)."""
        perm = np.arange(self.n_joints)
        for j, name in enumerate(self.names):
            other = mirror_name(name)
            if other != name and other in self.index_of:
                perm[j] = self.index_of[other]
        return perm

    def subset(self, keep: list[int]) -> Skeleton:
        """Skeleton with only the joints ``keep`` (sorted; each kept joint's parent must be kept or be
        reached through dropped joints, whose offsets are folded into the child)."""
        keep = sorted(set(keep))
        if keep[0] != 0:
            raise GaitwebError("subset must keep the root")
        remap = {old: new for new, old in enumerate(keep)}
        parents, offsets = [], []
        rest = self.rest_positions()
        for old in keep:
            p = int(self.parents[old])
            while p >= 0 and p not in remap:
                p = int(self.parents[p])
            parents.append(remap[p] if p >= 0 else -1)
            offsets.append(self.offsets[old] if p < 0 else rest[old] - rest[p])
        return Skeleton([self.names[i] for i in keep], np.array(parents), np.array(offsets),
                        {remap[j]: o for j, o in self.end_sites.items() if j in remap})

    def content_hash(self) -> str:
        h = hashlib.sha256()
        h.update("\n".join(self.names).encode())
        h.update(self.parents.astype("<i8").tobytes())
        h.update(np.round(self.offsets, 9).astype("<f8").tobytes())
        return h.hexdigest()

    def __repr__(self) -> str:
        return f"Skeleton({self.n_joints} joints, root={self.names[0]!r}, canonical={len(self.canonical)})"
