"""The gait database: clean rotational walks cut into phase-normalized cycles once, cached on disk.

Every walk becomes one entry: its mean gait cycle (the phase-aligned average of its left-foot toe-off →
toe-off cycles) on the database's reference skeleton topology (the walker's CMU-style joints; other
skeletons are retargeted onto it by the renderer's rest-pose-aligned retargeting) and two 24-number
descriptors: of the walk as delivered (on the reference topology; what selection and the classifier use,
since that is what a blend can reproduce) and as recorded. Root paths are stored in leg lengths, so gaits of tall and
short people blend, and are scaled back by the output skeleton's legs.

Cache layout (``<folder>/.gaitweb-cache/``): ``index.json`` (format version, reference skeleton, per
source file its sha256, size, mtime and entry, skipped files with the reason) and
``entries-v<version>/<sha256>.npz`` (one per walk), plus the packed arrays ``descriptors.npy``,
``recorded.npy``, ``durations.npy``, ``rotations.npy``, ``roots.npy`` read with memory mapping, so a query touches only the rows it blends. A file is re-read
only when its size or mtime changed and its content hash differs; the packed arrays are rebuilt when the
set of entries changes.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from analysis.descriptor import PHASE_COLUMNS, SimpleCycle, describe
from motion import Motion, Skeleton
from motion.atomic import file_sha256
from motion.cycles import cycles
from motion.errors import GaitwebError, NotEnoughDataError
from motion.io import load
from motion.quaternions import average_quaternions
from motion.retarget import retarget
from motion.walker import WalkerParams, walker_skeleton

from .cycle import N_SAMPLES, PhaseCycle, extract_cycle

CACHE_DIR = ".gaitweb-cache"
CACHE_VERSION = 3  # 3: entries retargeted by bone frames from positions with flat feet mapped onto flat feet
ENTRIES = f"entries-v{CACHE_VERSION}"
MOTION_SUFFIXES = (".bvh",)
PACKED = ("descriptors", "recorded", "durations", "rotations", "roots")


def reference_skeleton() -> Skeleton:
    """The topology every database cycle is stored on: the default walker's skeleton."""
    return walker_skeleton(WalkerParams())


def same_topology(a: Skeleton, b: Skeleton) -> bool:
    return a.names == b.names and np.array_equal(a.parents, b.parents)


def walk_cycles(motion: Motion) -> list[tuple[float, float]]:
    """Left-foot toe-off → toe-off cycles as (start_frame, end_frame), by the motion core's detector."""
    bounds = [(c.start_frame, c.end_frame) for c in cycles(motion, foot="left")]
    if not bounds:
        raise NotEnoughDataError(f"{motion.source or 'motion'}: no complete left-foot gait cycle")
    return bounds


def default_cache(folder: Path) -> Path:
    """``folder/.gaitweb-cache`` when the folder is writable, else a user cache keyed by its path. A folder
    with no write bit at all counts as read-only even for root, whom ``os.access`` always lets write (shared
    data folders are laid out so: the cache must not land inside them)."""
    if os.access(folder, os.W_OK) and folder.stat().st_mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH):
        return folder / CACHE_DIR
    user = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "gaitweb"
    return user / f"db-{hashlib.sha256(str(folder.resolve()).encode()).hexdigest()[:16]}"


def descriptor_scale(descriptors: np.ndarray) -> np.ndarray:
    """Per-feature spread used to standardize descriptor distances (std, floored so that a constant
    feature does not divide by zero)."""
    if len(descriptors) < 2:
        return np.ones(descriptors.shape[1])
    std = np.asarray(descriptors, dtype=np.float64).std(axis=0)
    return np.maximum(std, 1e-3 * max(float(np.median(std)), 1e-9))


def descriptor_distances(x: np.ndarray, X: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Standardized Euclidean distances from ``x`` (24,) to each row of ``X`` (N, 24), phase columns
    compared on the circle."""
    diff = np.asarray(X, dtype=np.float64) - np.asarray(x, dtype=np.float64)
    diff[..., PHASE_COLUMNS] = np.angle(np.exp(1j * diff[..., PHASE_COLUMNS]))
    return np.linalg.norm(diff / scale, axis=-1)


def nearest(distances: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` smallest ``distances``, nearest first, ties in index order: what
    ``np.argsort(distances, kind="stable")[:k]`` gives, found by a partition (linear in the number of walks)
    and a sort of the few below the k-th distance, so a large database is not sorted for five walks."""
    distances = np.asarray(distances)
    if k >= len(distances):
        return np.argsort(distances, kind="stable")[:k]
    if k <= 0:
        return np.zeros(0, dtype=np.intp)
    kth = distances[np.argpartition(distances, k - 1)[k - 1]]
    if np.isnan(kth):  # fewer than k comparable walks: the sort puts the rest last, in index order
        return np.argsort(distances, kind="stable")[:k]
    near = np.flatnonzero(distances <= kth)  # every tie of the k-th too, in index order
    return near[np.argsort(distances[near], kind="stable")[:k]]


def pairwise_distances(X: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Standardized descriptor distances between the rows of ``X`` (N, 24), condensed as scipy's ``pdist``
    orders them (pairs i < j, row by row); one vectorized call per row."""
    X = np.asarray(X, dtype=np.float64)
    if len(X) < 2:
        return np.zeros(0)
    return np.concatenate([descriptor_distances(x, X[i + 1:], scale) for i, x in enumerate(X[:-1])])


@dataclass(frozen=True)
class Entry:
    """One walk of the database, as arrays for the packed store."""

    descriptor: np.ndarray
    rotations: np.ndarray
    root: np.ndarray
    duration_s: float
    n_cycles: int
    recorded: np.ndarray


def make_entry(motion: Motion, reference: Skeleton, n_samples: int = N_SAMPLES) -> Entry:
    """Descriptor and mean normalized cycle of one clean rotational walk. ``descriptor`` describes the walk as
    the database delivers it (on the reference topology, after retargeting where the skeleton differs);
    ``recorded`` describes it as recorded (the same numbers when no retargeting was needed)."""
    if not motion.is_rotational:
        raise GaitwebError(f"{motion.source or 'motion'}: database walks must be rotational (mocap or generated), "
                           "not sensor positions")
    walk = motion.in_walker_frame()
    bounds = walk_cycles(walk)
    cycles_found = [SimpleCycle("left", a, b) for a, b in bounds]
    recorded = describe(walk, cycles=cycles_found)
    if same_topology(walk.skeleton, reference):
        walk, descriptor = walk.copy(local_translations=None), recorded
    else:
        walk = retarget(walk, reference)
        descriptor = describe(walk, cycles=cycles_found)
    cycles = [extract_cycle(walk, a, b, n_samples) for a, b in bounds]
    equal = np.full(len(cycles), 1.0 / len(cycles))
    rotations = average_quaternions(np.stack([c.rotations for c in cycles]), equal)
    root = np.einsum("n,nsk->sk", equal, np.stack([c.root for c in cycles])) / walk.skeleton.leg_length()
    return Entry(descriptor, rotations, root, float(np.mean([c.duration_s for c in cycles])), len(cycles), recorded)


def _skeleton_json(skeleton: Skeleton) -> dict:
    return {"names": skeleton.names, "parents": skeleton.parents.tolist(), "offsets": skeleton.offsets.tolist(),
            "end_sites": {str(j): o.tolist() for j, o in skeleton.end_sites.items()}}


def _skeleton_from_json(data: dict) -> Skeleton:
    return Skeleton(data["names"], np.array(data["parents"]), np.array(data["offsets"]),
                    {int(j): np.array(o) for j, o in data["end_sites"].items()})


@dataclass(eq=False)
class GaitDatabase:
    """Walks as arrays: ``descriptors`` (N, 24) of the walks as delivered, ``recorded`` (N, 24) as recorded
    (they differ where retargeting onto the reference topology changed a walk), ``durations`` (N,) s, ``rotations`` (N, S+1, J, 4) and
    ``roots`` (N, S+1, 3) in leg lengths, on ``skeleton``'s topology; ``info[i]`` describes walk i
    (``id``, ``source``, ``n_cycles`` …). ``skipped`` lists files that are not usable walks, with why."""

    skeleton: Skeleton
    descriptors: np.ndarray
    recorded: np.ndarray
    durations: np.ndarray
    rotations: np.ndarray
    roots: np.ndarray
    info: list[dict]
    skipped: dict[str, str] = field(default_factory=dict)
    folder: Path | None = None

    def __post_init__(self) -> None:
        n = len(self.info)
        if not (len(self.descriptors) == len(self.recorded) == len(self.durations) == len(self.rotations)
                == len(self.roots) == n):
            raise GaitwebError("gait database arrays disagree in length")
        self.scale = descriptor_scale(self.descriptors)

    def __len__(self) -> int:
        return len(self.info)

    @property
    def ids(self) -> list[str]:
        return [i["id"] for i in self.info]

    def distances(self, x: np.ndarray) -> np.ndarray:
        """Standardized descriptor distance (N,) of every walk to the descriptor ``x``."""
        return descriptor_distances(x, self.descriptors, self.scale)

    def cycle(self, i: int, leg_length: float | None = None) -> PhaseCycle:
        """Walk i's mean cycle on the reference skeleton (root in metres for ``leg_length``)."""
        legs = leg_length or self.skeleton.leg_length()
        return PhaseCycle(self.skeleton, np.asarray(self.rotations[i], dtype=np.float64),
                          np.asarray(self.roots[i], dtype=np.float64) * legs, float(self.durations[i]))

    def subset(self, keep: np.ndarray | Sequence[int]) -> GaitDatabase:
        """The database restricted to some walks (a boolean mask or indices); its distance scale is
        recomputed, as if the others had never been in it."""
        keep = np.asarray(keep)
        idx = np.flatnonzero(keep) if keep.dtype == bool else keep.astype(int)
        if len(idx) == 0:
            raise GaitwebError("a gait database subset needs at least one walk")
        return GaitDatabase(self.skeleton, self.descriptors[idx], self.recorded[idx], self.durations[idx],
                            self.rotations[idx],
                            self.roots[idx], [self.info[i] for i in idx], dict(self.skipped), self.folder)

    # ------------------------------------------------------------ building
    @classmethod
    def from_entries(cls, entries: Sequence[Entry], info: list[dict], skeleton: Skeleton | None = None,
                     **fields) -> GaitDatabase:
        if not entries:
            raise GaitwebError("a gait database needs at least one usable walk")
        return cls(skeleton or reference_skeleton(), np.stack([e.descriptor for e in entries]),
                   np.stack([e.recorded for e in entries]), np.array([e.duration_s for e in entries]),
                   np.stack([e.rotations for e in entries]).astype(np.float32),
                   np.stack([e.root for e in entries]).astype(np.float32), info, **fields)

    @classmethod
    def from_motions(cls, motions: Iterable[Motion], ids: Sequence[str] | None = None,
                     extra: Sequence[dict] | None = None) -> GaitDatabase:
        """An in-memory database of clean rotational walks (e.g. generated walkers)."""
        reference = reference_skeleton()
        entries, info = [], []
        for k, motion in enumerate(motions):
            entry = make_entry(motion, reference)
            entries.append(entry)
            info.append({"id": ids[k] if ids else (motion.source or f"walk{k}"), "source": motion.source,
                         "n_cycles": entry.n_cycles, **(extra[k] if extra else {})})
        return cls.from_entries(entries, info, reference)

    @classmethod
    def open(cls, folder: str | os.PathLike, *, cache: str | os.PathLike | None = None,
             progress: Callable[[str], None] | None = None) -> GaitDatabase:
        """The database of the walks under ``folder`` (recursively), from its cache where up to date
        (``cache`` defaults to ``folder/.gaitweb-cache``, or a per-folder user cache if that is read-only)."""
        root = Path(folder)
        if not root.is_dir():
            raise GaitwebError(f"{root}: gait database folder not found")
        cache = Path(cache) if cache is not None else default_cache(root)
        index = _read_index(cache)
        reference = reference_skeleton()
        if index.get("version") != CACHE_VERSION or (index.get("skeleton") and not same_topology(
                _skeleton_from_json(index["skeleton"]), reference)):
            index = {}
        known = index.get("files", {})
        files, skipped, info = {}, {}, []
        entries: list[Entry | Path] = []
        (cache / ENTRIES).mkdir(parents=True, exist_ok=True)
        for path in sorted(p for p in root.rglob("*") if p.suffix.lower() in MOTION_SUFFIXES
                           and CACHE_DIR not in p.relative_to(root).parts and p.is_file()):
            rel = path.relative_to(root).as_posix()
            stat = path.stat()
            old = known.get(rel, {})
            same = old.get("size") == stat.st_size and old.get("mtime_ns") == stat.st_mtime_ns
            sha = old["sha256"] if same else file_sha256(path)
            record = {"sha256": sha, "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}
            stored = cache / ENTRIES / f"{sha}.npz"
            if old.get("sha256") == sha and "skipped" in old:
                skipped[rel] = old["skipped"]
                files[rel] = record | {"skipped": old["skipped"]}
                continue
            if stored.exists():
                # read the cached entry only when needed: for its cycle count, or to rebuild the packed arrays
                entry = stored if old.get("sha256") == sha and "n_cycles" in old else _load_entry(stored)
            else:
                if progress:
                    progress(rel)
                try:
                    entry = make_entry(load(path), reference)
                except GaitwebError as err:
                    skipped[rel] = str(err)
                    files[rel] = record | {"skipped": str(err)}
                    continue
                _save_entry(stored, entry)
            n_cycles = old["n_cycles"] if isinstance(entry, Path) else entry.n_cycles
            files[rel] = record | {"n_cycles": n_cycles}
            entries.append(entry)
            info.append({"id": rel, "source": str(path), "sha256": sha, "n_cycles": n_cycles})
        if not entries:
            raise GaitwebError(f"{root}: no usable walk in the gait database folder "
                               f"({len(skipped)} files skipped)")
        order = [i["sha256"] for i in info]
        if index.get("packed") != order or not all((cache / f"{name}.npy").exists() for name in PACKED):
            entries = [_load_entry(e) if isinstance(e, Path) else e for e in entries]
            cls.from_entries(entries, info, reference, skipped=skipped, folder=root).write_packed(cache)
        n_samples = np.load(cache / "rotations.npy", mmap_mode="r").shape[1] - 1
        _write_index(cache, {"version": CACHE_VERSION, "n_samples": n_samples,
                             "skeleton": _skeleton_json(reference), "files": files, "packed": order,
                             "info": info})
        return cls.load_packed(cache, skipped=skipped, folder=root)

    # ------------------------------------------------------------- packing
    def write_packed(self, cache: Path) -> None:
        """Write the packed arrays and index of this database into ``cache`` (e.g. for generated walkers)."""
        cache.mkdir(parents=True, exist_ok=True)
        for name in PACKED:
            tmp = cache / f"{name}.tmp.npy"
            np.save(tmp, np.ascontiguousarray(getattr(self, name)))
            os.replace(tmp, cache / f"{name}.npy")
        index = _read_index(cache)
        index.update({"version": CACHE_VERSION, "skeleton": _skeleton_json(self.skeleton), "info": self.info,
                      "packed": [i.get("sha256", i["id"]) for i in self.info]})
        _write_index(cache, index)

    @classmethod
    def load_packed(cls, cache: str | os.PathLike, **fields) -> GaitDatabase:
        """A database from packed arrays (memory-mapped: only the rows a query blends are read)."""
        cache = Path(cache)
        index = _read_index(cache)
        if index.get("version") != CACHE_VERSION or "info" not in index:
            raise GaitwebError(f"{cache}: not a gaitweb database cache (version {CACHE_VERSION})")
        arrays = {name: np.load(cache / f"{name}.npy", mmap_mode="r") for name in PACKED}
        for name in ("descriptors", "recorded", "durations"):
            arrays[name] = np.array(arrays[name])
        return cls(_skeleton_from_json(index["skeleton"]), info=index["info"], **arrays, **fields)


def _read_index(cache: Path) -> dict:
    try:
        return json.loads((cache / "index.json").read_text())
    except (OSError, ValueError):
        return {}


def _write_index(cache: Path, index: dict) -> None:
    tmp = cache / "index.json.tmp"
    tmp.write_text(json.dumps(index))
    os.replace(tmp, cache / "index.json")


def _save_entry(path: Path, entry: Entry) -> None:
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, descriptor=entry.descriptor, recorded=entry.recorded, rotations=entry.rotations.astype(np.float32),
             root=entry.root.astype(np.float32), duration_s=entry.duration_s, n_cycles=entry.n_cycles)
    os.replace(tmp, path)


def _load_entry(path: Path) -> Entry:
    with np.load(path) as data:
        return Entry(data["descriptor"], data["rotations"], data["root"], float(data["duration_s"]),
                     int(data["n_cycles"]), data["recorded"])
