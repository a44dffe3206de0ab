"""One registry of the gait descriptors a walk can be described by, under the names the CLI and model cards
use (``gaitweb features --descriptor KIND``, ``gaitweb train --descriptor KIND``).

* ``paper``            the paper's 24 numbers (:mod:`analysis.descriptor`), cycles of the reference foot;
* ``robust``           the 19 robust features (:mod:`analysis.robust`) over both feet's cycles (quarters of
                       right-foot cycles rolled into left-foot order): twice the cycles of a short clip;
* ``robust-body``      the 19 plus cadence, stride and step width per leg length and the leg length in
                       metres (:func:`analysis.robust.body_cycles`): identifies people better on one sensor,
                       partly by body size, which is not gait (docs/identity.md);
* ``robust-curves``    the 19 plus the shape of the walk (:func:`analysis.robust.curve_cycles`): hip and knee
                       flexion and arm swing sampled over the cycle, stride and step width per leg length,
                       trunk lean; compared by :func:`descriptor_distances`, where the 19 robust features,
                       each curve and each scalar weigh as one group. The best gait descriptor for telling
                       people apart (docs/identity.md); no body size, nothing learned;
* ``robust-weighted``  the same 19 numbers, meant to be standardized and weighted by repeatability weights
                       learned on labelled walks (:class:`analysis.robust.RepeatabilityWeighting`); this
                       module returns them raw, the learner that holds the weights applies them
                       (``gaitweb features --weights-from``, a trained model).

A walk is given as a Motion (its cycles are found here) or as a recording's cycles
(:func:`motion.cycles.recording_cycles`): then every usable segment contributes its cycles, so a Kinect
take split by a gap is described by all of it, as ``motion info`` lists it. Learned repeatability weights
need labels, so ``robust-weighted`` is described raw here (see above).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from motion.cycles import GaitCycle, RecordingCycles, recording_cycles
from motion.motion import Motion

from .descriptor import (
    DESCRIPTOR_NAMES,
    DESCRIPTOR_VERSION,
    PHASE_COLUMNS,
    DescriptorError,
    describe_cycles,
    mean_descriptor,
)
from .evaluation import feature_distances
from .robust import (
    BODY_NAMES,
    CURVE_GROUPS,
    CURVE_NAMES,
    DEFAULT_CUTOFF_HZ,
    ROBUST_NAMES,
    ROBUST_VERSION,
    body_cycles,
    curve_cycles,
    robust_cycles,
)


@dataclass(frozen=True)
class DescriptorKind:
    """A descriptor: its feature names, version (model cards record it), whether it uses both feet's cycles,
    how one segment's cycles become rows and how rows become the walk's vector. ``groups`` names each
    feature's group for :func:`descriptor_distances` (empty: every feature is its own group)."""

    name: str
    names: tuple[str, ...]
    version: int
    both_feet: bool
    weighted: bool
    per_cycle: Callable[[Motion, list[GaitCycle], str], np.ndarray]
    mean: Callable[[np.ndarray], np.ndarray]
    summary: str
    groups: tuple[str, ...] = ()

    def column_weights(self) -> np.ndarray:
        """Per-feature weight 1/√(size of its group), so each group weighs as one z-scored feature."""
        if not self.groups:
            return np.ones(len(self.names))
        labels, sizes = np.unique(self.groups, return_counts=True)
        size = dict(zip(labels, sizes, strict=True))
        return np.array([1.0 / np.sqrt(size[g]) for g in self.groups])


def _paper(motion: Motion, cycles: list[GaitCycle], foot: str) -> np.ndarray:
    return describe_cycles(motion, cycles=cycles, foot=foot)


def _robust(motion: Motion, cycles: list[GaitCycle], foot: str) -> np.ndarray:
    return robust_cycles(motion, cycles=cycles, foot="both", cutoff_hz=DEFAULT_CUTOFF_HZ)


def _robust_body(motion: Motion, cycles: list[GaitCycle], foot: str) -> np.ndarray:
    return np.hstack([_robust(motion, cycles, foot), body_cycles(motion, _both_feet_ordered(cycles))])


def _both_feet_ordered(cycles: list[GaitCycle]) -> list[GaitCycle]:
    """Left-foot cycles, then right-foot ones: the row order of :func:`analysis.robust.robust_cycles`."""
    return [c for side in ("left", "right") for c in cycles if c.foot == side]


def _robust_curves(motion: Motion, cycles: list[GaitCycle], foot: str) -> np.ndarray:
    return np.hstack([_robust(motion, cycles, foot), curve_cycles(motion, _both_feet_ordered(cycles))])


def _linear_mean(rows: np.ndarray) -> np.ndarray:
    return rows.mean(axis=0)


DESCRIPTOR_KINDS: dict[str, DescriptorKind] = {
    kind.name: kind for kind in (
        DescriptorKind("paper", DESCRIPTOR_NAMES, DESCRIPTOR_VERSION, False, False, _paper, mean_descriptor,
                       "the paper's 24 numbers (sinusoid fits, hand distances, root speeds), reference foot"),
        DescriptorKind("robust", ROBUST_NAMES, ROBUST_VERSION, True, False, _robust, _linear_mean,
                       "19 robust features (low-passed, relative phases, leg-normalized), both feet"),
        DescriptorKind("robust-body", ROBUST_NAMES + BODY_NAMES, ROBUST_VERSION, True, False, _robust_body,
                       _linear_mean, "the robust features plus cadence, stride, step width and leg length"),
        DescriptorKind("robust-curves", ROBUST_NAMES + CURVE_NAMES, ROBUST_VERSION, True, False, _robust_curves,
                       _linear_mean, "the robust features plus hip, knee and arm curves, stride, step width and "
                       "trunk lean, weighed by group", ("robust",) * len(ROBUST_NAMES) + CURVE_GROUPS),
        DescriptorKind("robust-weighted", ROBUST_NAMES, ROBUST_VERSION, True, True, _robust, _linear_mean,
                       "the 19 robust features, weighted by repeatability learned on labelled walks"),
    )
}


def descriptor_kind(kind: str) -> DescriptorKind:
    """The registered descriptor ``kind``; a DescriptorError naming the known ones otherwise."""
    if kind not in DESCRIPTOR_KINDS:
        raise DescriptorError(f"unknown descriptor {kind!r}; known: {', '.join(DESCRIPTOR_KINDS)}")
    return DESCRIPTOR_KINDS[kind]


def descriptor_names(kind: str) -> tuple[str, ...]:
    """Feature names of ``kind``, in vector order."""
    return descriptor_kind(kind).names


def _recording(walk: Motion | RecordingCycles) -> RecordingCycles:
    return walk if isinstance(walk, RecordingCycles) else recording_cycles([walk])


def describe_per_cycle(walk: Motion | RecordingCycles, kind: str = "paper", *, foot: str = "left") -> np.ndarray:
    """Per-cycle rows (n_cycles, n_features) of ``kind`` over every usable segment of ``walk``; ``foot`` is the
    reference foot of single-foot kinds."""
    spec = descriptor_kind(kind)
    recording = _recording(walk)
    rows = []
    for segment in recording.usable:
        cycles = segment.cycles(None if spec.both_feet else foot)
        if cycles:
            rows.append(spec.per_cycle(segment.motion, cycles, foot))
    if not rows:
        which = "" if spec.both_feet else f"{foot}-foot "
        where = f" in any of its {len(recording.segments)} segments" if len(recording.segments) > 1 else ""
        why = f" ({'; '.join(recording.notes)})" if recording.notes else ""
        raise DescriptorError(f"{recording.source}: no complete {which}gait cycle (toe-off to toe-off){where}{why}")
    return np.vstack(rows)


def describe(walk: Motion | RecordingCycles, kind: str = "paper", *, foot: str = "left") -> np.ndarray:
    """The walk's ``kind`` vector: the mean of its per-cycle rows over all usable segments."""
    return descriptor_kind(kind).mean(describe_per_cycle(walk, kind, foot=foot))


def descriptor_distances(X: np.ndarray, kind: str) -> np.ndarray:
    """Pairwise distances (n, n) between walks' ``kind`` vectors: each feature z-scored over the rows (the
    paper's phases compared circularly), each group of the kind weighing as one feature."""
    spec = descriptor_kind(kind)
    return feature_distances(X, PHASE_COLUMNS if kind == "paper" else None, weights=spec.column_weights())
