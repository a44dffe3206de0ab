"""Leave-one-subject-out evaluation of synthesis against the person's OTHER walks, with baselines.

For every subject of a subjects table (two or more walks each) and every choice of one of their walks as the
query:

* the database is the given database minus every walk of that subject (matched by file content), and the pair
  model is trained on that reduced database only, with identity labels (two walks of one known subject
  similar, any other pair dissimilar: real recordings carry no perceptual answers);
* the query is the walk as recorded and, separately, a Kinect-like capture of it (``motion.noise.
  kinect_capture`` seen by a camera) WRITTEN TO A FILE and read back through ``motion.io.load``, the path a
  user's capture takes;
* the target is the subject's other walks, never the query: each output is scored by its mean distance to
  them, with two metrics: the paper's 24-number descriptor (z-scored by the reduced database's spread; what
  the methods select and blend by) and the independent kinematic signature of ``analysis.kinematics``
  (z-scored by the reduced database's spread; no method optimizes it);
* methods in the same run: ``gaitweb`` and ``paper`` (``synthesis.pipeline.synthesize`` with that
  ``method``), ``nearest`` (the database walk nearest the query by descriptor) and ``median`` (the database's
  medoid walk under the metric being scored: the walk with the least summed distance to the other database
  walks), the last two delivered through the same fitting, planting and looping as a synthesized gait; the
  raw query is scored too, as a reference (``query``), not as a method.

A case that fails (unreadable capture, no gait cycle, a method's error) is kept with its reason and counts
as not nearer in every share. Descriptors and signatures of each file are computed once per run.
"""

from __future__ import annotations

import csv
import inspect
import tempfile
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial.distance import pdist, squareform
from sklearn.exceptions import ConvergenceWarning

from analysis.classifier import DISSIMILAR, SIMILAR, PairClassifier, stack_pairs
from analysis.descriptor import DESCRIPTOR_NAMES
from analysis.kinematics import (
    GROUPS,
    KinematicScale,
    KinematicSignature,
    kinematic_distance,
    kinematic_scale,
    kinematic_signature,
    kinematic_terms,
    medoid,
)
from analysis.models import FeatureSettings, TrainedModel
from analysis.simulate import perceptual_parameters
from motion import Motion, Skeleton
from motion.contacts import SIDES, stance_foot
from motion.errors import GaitwebError
from motion.io import load
from motion.noise import kinect_capture, write_capture
from motion.walker import WalkerParams, generate_walker

from .database import GaitDatabase, descriptor_distances, file_sha256, pairwise_distances
from .pipeline import (
    DescriptorDistanceModel,
    Query,
    fitted_skeleton,
    gait_from_weights,
    read_query,
    synthesize,
)

QUERY_KINDS: tuple[str, ...] = ("recorded", "kinect-like")
SYNTHESIS_METHODS: tuple[str, ...] = ("gaitweb", "paper")
BASELINES: tuple[str, ...] = ("nearest", "median")
METRICS: tuple[str, ...] = ("descriptor", "kinematic")
REFERENCE = "query"
DEFAULT_CAMERA = "side"
N_CYCLES = 4
MIN_CYCLES = 3
"""Outputs are described by detecting their cycles afresh: fewer looped cycles leave no complete one."""

SIMILAR_QUANTILE = 0.25
DISSIMILAR_QUANTILE = 0.5


# ------------------------------------------------------------------ pair models
def fit_pair_model(descriptors: np.ndarray, pairs: np.ndarray, labels: np.ndarray, ids: Sequence[str],
                   card: dict, *, seed: int = 0) -> TrainedModel:
    """The analysis wing's pair classifier (as ``gaitweb train`` builds it) fitted on labelled index pairs,
    both pair orders."""
    if len(set(np.asarray(labels).tolist())) < 2:
        raise GaitwebError("pair labels hold a single class; give more gaits")
    both = np.vstack([pairs, pairs[:, ::-1]])
    settings = FeatureSettings()
    classifier = settings.classifier(random_state=seed)
    assert isinstance(classifier, PairClassifier)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # a proxy fit; its quality shows in the results
        classifier.fit(stack_pairs(descriptors, both), np.concatenate([labels, labels]))
    return TrainedModel(classifier, settings, [str(i) for i in ids], np.asarray(descriptors),
                        {**card, "pairs": int(len(labels))})


def pair_labels(distance: np.ndarray, same_subject: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index pairs (P, 2), labels (P,)) from a perceptual distance matrix: same subject or nearest quarter
    similar, farthest half dissimilar, the ambiguous middle left out (for walker populations, whose hidden
    style parameters stand in for perceptual answers)."""
    i, j = np.triu_indices(len(distance), k=1)
    d = distance[i, j]
    near, far = np.quantile(d, [SIMILAR_QUANTILE, DISSIMILAR_QUANTILE])
    labels = np.where(same_subject[i, j] | (d <= near), SIMILAR, np.where(d >= far, DISSIMILAR, 0))
    keep = labels != 0
    return np.column_stack([i, j])[keep], labels[keep]


def train_pair_model(descriptors: np.ndarray, distance: np.ndarray, subjects: Sequence[str], *,
                     seed: int = 0) -> TrainedModel:
    """A pair classifier fitted on labels from a perceptual distance matrix (see :func:`pair_labels`)."""
    subjects = np.asarray(subjects)
    pairs, labels = pair_labels(distance, subjects[:, None] == subjects[None, :])
    return fit_pair_model(descriptors, pairs, labels, [str(s) for s in subjects],
                          {"labels": "perceptual distance proxy (synthesis.evaluate)"}, seed=seed)


def identity_pair_model(descriptors: np.ndarray, identities: Sequence[str], *, seed: int = 0):
    """A pair classifier on identity labels (two walks of one person similar, others dissimilar), or, when
    no person has two walks, the descriptor-distance stand-in of the pipeline."""
    identities = np.asarray(identities)
    i, j = np.triu_indices(len(identities), k=1)
    labels = np.where(identities[i] == identities[j], SIMILAR, DISSIMILAR)
    if len(set(labels.tolist())) < 2:
        return None
    return fit_pair_model(descriptors, np.column_stack([i, j]), labels, identities.tolist(),
                          {"labels": "identity (synthesis.evaluate)"}, seed=seed)


# ------------------------------------------------------------------ subjects table
def read_subjects(path: str | Path, root: str | Path | None = None) -> dict[str, list[Path]]:
    """``subject,file`` rows → {subject: files}; relative files resolve against ``root`` (default: the
    table's folder). Raises a one-line ``GaitwebError`` naming the table and line for a missing column, a
    missing file, a repeated file or a subject with fewer than two files."""
    path = Path(path)
    base = Path(root) if root is not None else path.parent
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            columns = [(c or "").strip() for c in reader.fieldnames or []]
            rows = [{(k or "").strip(): v for k, v in row.items()} for row in reader]
    except OSError as err:
        raise GaitwebError(f"{path}: cannot read subjects table: {err.strerror or err}") from err
    missing = [c for c in ("subject", "file") if c not in columns]
    if missing:
        raise GaitwebError(f"{path}: missing column {', '.join(repr(c) for c in missing)} "
                           f"(has: {', '.join(c for c in columns if c) or 'none'}); expected subject,file")
    subjects: dict[str, list[Path]] = {}
    seen: dict[Path, int] = {}
    for line, row in enumerate(rows, start=2):
        subject, name = (row.get("subject") or "").strip(), (row.get("file") or "").strip()
        if not subject or not name:
            raise GaitwebError(f"{path}:{line}: empty subject or file")
        file = Path(name) if Path(name).is_absolute() else base / name
        if not file.is_file():
            raise GaitwebError(f"{path}:{line}: file not found: {file}")
        if file.resolve() in seen:
            raise GaitwebError(f"{path}:{line}: {name} is listed twice (first on line {seen[file.resolve()]})")
        seen[file.resolve()] = line
        subjects.setdefault(subject, []).append(file)
    if not subjects:
        raise GaitwebError(f"{path}: no subjects listed")
    for subject, files in subjects.items():
        if len(files) < 2:
            raise GaitwebError(f"{path}: subject {subject!r} has only one file ({files[0].name}); each subject "
                               "needs two or more walks (one query, the others the target)")
    return subjects


# ------------------------------------------------------------------ described walks
@dataclass(frozen=True)
class Described:
    """A walk's descriptor (as a query is described: low-pass, cycles, 24 numbers) and kinematic signature,
    each None where it could not be computed (``error`` says why)."""

    descriptor: np.ndarray | None = None
    signature: KinematicSignature | None = None
    error: str | None = None


def describe_walk(motion: Motion, path: Path | None = None) -> Described:
    """Both measures of one walk; a ``GaitwebError`` becomes the reason it is unusable. With its file's
    ``path``, the descriptor is the pipeline's reading of the file (every segment, as a user's query is read);
    the signature is of ``motion``."""
    descriptor = signature = None
    errors = []
    try:
        descriptor = read_query(path if path is not None else motion).descriptor
    except GaitwebError as err:
        errors.append(str(err))
    try:
        signature = kinematic_signature(motion)
    except GaitwebError as err:
        errors.append(str(err))
    return Described(descriptor, signature, "; ".join(errors) or None)


@dataclass
class QueryContext:
    """What a method gets: the query's file and its motion as read, the described query, the held-out
    database and its model, the output skeleton fitted to the capture, the number of cycles, and the
    database's medoid walk per metric."""

    path: Path
    motion: Motion
    query: Query
    database: GaitDatabase
    model: object
    skeleton: Skeleton
    n_cycles: int
    medoids: dict[str, int]


Method = Callable[[QueryContext, str], Motion]
"""A method: (context, metric) → output motion. Most ignore the metric; ``median`` delivers the medoid of it."""


DETAILS = "evaluation_details"
"""Key of ``Motion.meta`` where a method may say what it did (walks blended, mode); kept in the case."""


def stance_feet(motion: Motion) -> dict[str, dict | None]:
    """Each foot of an output at its flattest in stance (``motion.contacts.stance_foot``): toe pitch (°,
    ankle → toe below the horizontal) and ankle height above its floor (cm); None for a foot that never
    stands. Kept in every case's details, so a run shows whether any output walks on tiptoe."""
    out: dict[str, dict | None] = {}
    for side in SIDES:
        stance = stance_foot(motion, side)
        out[side] = None if stance is None else {"toe_pitch_deg": round(stance.pitch_deg, 2),
                                                 "ankle_cm": round(100 * stance.ankle_height, 2)}
    return out


def _deliver(context: QueryContext, index: int) -> Motion:
    """One database walk through the same fitting, planting and looping as a synthesized gait."""
    motion, _ = gait_from_weights(context.database, np.array([index]), np.ones(1), context.skeleton,
                                  context.n_cycles)
    motion.meta[DETAILS] = {"walk": context.database.info[index]["id"], "stance_feet": stance_feet(motion)}
    return motion


def nearest_walk(context: QueryContext, metric: str) -> Motion:
    return _deliver(context, int(np.argmin(context.database.distances(context.query.descriptor))))


def median_walk(context: QueryContext, metric: str) -> Motion:
    return _deliver(context, context.medoids[metric])


def synthesis_method(name: str) -> Method:
    """``synthesize(..., method=name)``; on a pipeline without a ``method`` argument, its one method."""
    takes_method = "method" in inspect.signature(synthesize).parameters

    def run(context: QueryContext, metric: str) -> Motion:
        options = {"method": name} if takes_method else {}
        motion, report = synthesize(context.path, context.database, context.model, n_cycles=context.n_cycles,
                                    quality=False, **options)
        motion.meta[DETAILS] = {"mode": report.get("mode"),
                                "blend": {b["id"]: round(b["weight"], 3) for b in report.get("blend", [])},
                                "stance_feet": stance_feet(motion)}
        return motion

    return run


def default_methods() -> dict[str, Method]:
    return {**{m: synthesis_method(m) for m in SYNTHESIS_METHODS}, "nearest": nearest_walk, "median": median_walk}


def metric_independent(name: str) -> bool:
    """Whether a method's output does not depend on the metric scored (only ``median``'s does)."""
    return name != "median"


# ------------------------------------------------------------------ cases
@dataclass(frozen=True)
class Case:
    """One (subject, query file, query kind, method): mean distances to the subject's other walks per metric
    (None where it failed), and what the database and target held."""

    subject: str
    query_file: str
    query_kind: str
    method: str
    descriptor_distance: float | None
    kinematic_distance: float | None
    target_files: tuple[str, ...]
    database_size: int
    failure: str | None = None
    source: str = ""
    """How the person was recorded: ``mocap`` or the Kinect format of the recorded query (e.g. ``kinect-v2``)."""
    kinematic_terms: dict[str, float] | None = None
    """Mean z-scored difference to the target walks per kinematic component group (NaN → None in JSON)."""
    details: dict | None = None
    """What the method did (blend and mode, or the database walk delivered; per metric for ``median``)."""

    def as_dict(self) -> dict:
        terms = None if self.kinematic_terms is None else {
            g: (v if np.isfinite(v) else None) for g, v in self.kinematic_terms.items()}
        return asdict(self) | {"target_files": list(self.target_files), "kinematic_terms": terms}


@dataclass
class Evaluation:
    """Every case, the run's settings and the database walks each subject was evaluated against."""

    cases: list[Case]
    settings: dict
    held_out: dict[str, dict] = field(default_factory=dict)

    def summary(self) -> dict:
        return summarize(self.cases)

    def as_dict(self) -> dict:
        return {"settings": self.settings, "held_out": self.held_out, "summary": self.summary(),
                "summary_by_source": summarize(self.cases, by_kind_and_source),
                "cases": [c.as_dict() for c in self.cases]}


def _label(path: Path, root: Path | None) -> str:
    try:
        return path.resolve().relative_to(root.resolve()).as_posix() if root else str(path)
    except ValueError:
        return str(path)


class _Cache:
    """Loaded motions and described walks by path, so each file is read and measured once per run."""

    def __init__(self) -> None:
        self.motions: dict[Path, Motion | str] = {}
        self.described: dict[Path, Described] = {}

    def motion(self, path: Path) -> Motion | str:
        if path not in self.motions:
            try:
                self.motions[path] = load(path)
            except GaitwebError as err:
                self.motions[path] = str(err)
        return self.motions[path]

    def describe(self, path: Path) -> Described:
        if path not in self.described:
            motion = self.motion(path)
            self.described[path] = (describe_walk(motion, path) if isinstance(motion, Motion)
                                    else Described(error=motion))
        return self.described[path]


def recorded_source(motion: Motion | str) -> str:
    """``mocap`` for rotational recordings, else the sensor format (``kinect-v1``, ``kinect-v2``…)."""
    if isinstance(motion, str):
        return "unreadable"
    return "mocap" if motion.is_rotational else motion.format


def kinect_like_query(motion: Motion, folder: Path, name: str, *, seed: int, camera: str | None) -> Motion:
    """A Kinect-like capture of ``motion`` written as the sensor's CSV (camera space) — or as Kinect JSON
    without a camera — and read back through the ordinary reader (its ``source`` is the written file)."""
    capture = kinect_capture(motion, seed=seed, camera=camera)
    path = folder / f"{name}.{'csv' if camera else 'json'}"
    write_capture(capture, path)
    return load(path)


def require_finite(descriptor: np.ndarray, what: str) -> None:
    """Raise naming the descriptor entries that are NaN (e.g. a forearm fit over an unfilled wrist gap)."""
    missing = [n for n, v in zip(DESCRIPTOR_NAMES, descriptor, strict=True) if not np.isfinite(v)]
    if missing:
        raise GaitwebError(f"{what}: descriptor holds NaN ({', '.join(missing)})")


def _score(out: Described, targets: Sequence[Described], database: GaitDatabase,
           scale: KinematicScale) -> tuple[float, float, dict[str, float]]:
    """Mean descriptor and kinematic distance of a described output to the target walks, and the mean
    z-scored term of each kinematic component group."""
    d = float(np.mean(descriptor_distances(out.descriptor, np.stack([t.descriptor for t in targets]),
                                           database.scale)))
    k = float(np.mean([kinematic_distance(out.signature, t.signature, scale) for t in targets]))
    require_finite(out.descriptor, "walk")
    if not np.isfinite(k):
        raise GaitwebError("kinematic signature shares no component with the target: no kinematic distance")
    per_target = [kinematic_terms(out.signature, t.signature, scale) for t in targets]
    return d, k, {g: float(np.mean([t[g] for t in per_target])) for g in GROUPS}


def database_identities(database: GaitDatabase, subjects: Mapping[str, Sequence[Path]]) -> list[str]:
    """Who walks in each database walk: the subject whose listed file has the same content (sha256),
    else ``info["subject"]``, else the walk's own id (an unknown person, counted as distinct)."""
    by_sha = {file_sha256(f): s for s, files in subjects.items() for f in files}
    out = []
    for info in database.info:
        sha = info.get("sha256") or (file_sha256(Path(info["source"])) if info.get("source") else None)
        out.append(by_sha.get(sha) or info.get("subject") or info["id"])
    return out


def _medoids(database: GaitDatabase, signatures: Sequence[KinematicSignature], scale: KinematicScale) -> dict:
    kin = np.array([[kinematic_distance(a, b, scale) for b in signatures] for a in signatures])
    return {"descriptor": medoid(squareform(pairwise_distances(database.descriptors, database.scale))),
            "kinematic": medoid(kin)}


def evaluate_synthesis(database: GaitDatabase, subjects: Mapping[str, Sequence[Path]], *,
                       methods: Mapping[str, Method] | None = None, query_kinds: Sequence[str] = QUERY_KINDS,
                       camera: str | None = DEFAULT_CAMERA, n_cycles: int = N_CYCLES, seed: int = 0,
                       root: Path | None = None, progress: bool = True,
                       work_dir: str | Path | None = None) -> Evaluation:
    """Run the evaluation (see the module notes) over ``subjects`` ({subject: files}) against ``database``
    (its walks carry their ``source`` file). ``methods`` maps names to :data:`Method` callables
    (default: gaitweb, paper, nearest, median)."""
    from tqdm import tqdm

    methods = dict(methods if methods is not None else default_methods())
    if n_cycles < MIN_CYCLES:
        raise GaitwebError(f"outputs need at least {MIN_CYCLES} cycles to be measured, got {n_cycles}")
    unknown = [k for k in query_kinds if k not in QUERY_KINDS]
    if unknown:
        raise GaitwebError(f"unknown query kind {unknown[0]!r} (known: {', '.join(QUERY_KINDS)})")
    cache = _Cache()
    identities = np.array(database_identities(database, subjects))
    db_walks = [cache.describe(Path(i["source"])) for i in database.info]
    usable = np.array([w.signature is not None for w in db_walks])     # their descriptors come from the database
    cases: list[Case] = []
    held_out: dict[str, dict] = {}
    models: dict[bytes, object] = {}
    total = sum(len(files) for files in subjects.values()) * len(query_kinds)
    bar = tqdm(total=total, unit="query", desc="evaluate synthesis", disable=not progress)
    with tempfile.TemporaryDirectory(dir=work_dir) as tmp:
        for s_index, (subject, files) in enumerate(subjects.items()):
            keep = (identities != subject) & usable
            if keep.sum() < 3:
                raise GaitwebError(f"subject {subject}: fewer than 3 usable database walks remain without them")
            reduced = database.subset(keep)
            signatures = [w.signature for w, k in zip(db_walks, keep, strict=True) if k]
            scale = kinematic_scale(signatures)
            key = keep.tobytes()
            if key not in models:
                models[key] = identity_pair_model(reduced.descriptors, identities[keep], seed=seed) \
                    or DescriptorDistanceModel(reduced)
            model = models[key]
            medoids = _medoids(reduced, signatures, scale)
            held_out[subject] = {"database_walks": len(reduced), "database_ids": reduced.ids,
                                 "excluded": int((identities == subject).sum()),
                                 "model": getattr(model, "card", {}).get("labels", "descriptor distance"),
                                 "medoid": {m: reduced.info[i]["id"] for m, i in medoids.items()},
                                 "kinematic_scale": scale.as_dict()}
            for q_index, query_file in enumerate(files):
                targets = [f for f in files if f != query_file]
                described = [cache.describe(f) for f in targets]
                good = [d for d in described if d.error is None and np.isfinite(d.descriptor).all()]
                for kind in query_kinds:
                    bar.update(1)
                    base = dict(subject=subject, query_file=_label(query_file, root), query_kind=kind,
                                target_files=tuple(_label(f, root) for f in targets), database_size=len(reduced),
                                source=recorded_source(cache.motion(query_file)))
                    names = [REFERENCE, *methods]
                    failure = None if good else "no usable target walk: " + "; ".join(
                        d.error or "descriptor holds NaN" for d in described)
                    context = None
                    if failure is None:
                        try:
                            motion = cache.motion(query_file)
                            if isinstance(motion, str):
                                raise GaitwebError(motion)
                            if kind == "kinect-like":
                                motion = kinect_like_query(motion, Path(tmp), f"q{s_index}_{q_index}",
                                                           seed=seed + 1000 * s_index + q_index, camera=camera)
                            path = Path(motion.source) if kind == "kinect-like" else query_file
                            query = read_query(path)
                            require_finite(query.descriptor, str(path))
                            skeleton, _ = fitted_skeleton(reduced, query, None)
                            context = QueryContext(path, motion, query, reduced, model, skeleton, n_cycles,
                                                   medoids)
                        except GaitwebError as err:
                            failure = f"query: {err}"
                    for name in names:
                        cases.append(_run_case(name, methods.get(name), context, good, reduced, scale, base,
                                               failure))
    bar.close()
    settings = {"query_kinds": list(query_kinds), "methods": list(methods), "camera": camera,
                "n_cycles": n_cycles, "seed": seed, "database": {
                    "folder": str(database.folder) if database.folder else None, "walks": len(database),
                    "usable": int(usable.sum()), "ids": database.ids,
                    "unusable": {i["id"]: w.error for i, w in zip(database.info, db_walks, strict=True)
                                 if w.signature is None},
                    "skipped": dict(database.skipped)},
                "subjects": {s: [_label(f, root) for f in files] for s, files in subjects.items()}}
    return Evaluation(cases, settings, held_out)


def _run_case(name: str, method: Method | None, context: QueryContext | None, targets: Sequence[Described],
              database: GaitDatabase, scale: KinematicScale, base: dict, failure: str | None) -> Case:
    """Score one method (or the raw query, ``method`` None) on one query; errors become the failure."""
    if failure is not None or context is None:
        return Case(method=name, descriptor_distance=None, kinematic_distance=None, failure=failure, **base)
    details = {}
    try:
        scores = {}
        for metric in METRICS[:1] if metric_independent(name) else METRICS:
            output = context.motion if method is None else method(context, metric)
            if method is not None and DETAILS in output.meta:
                details[metric] = output.meta[DETAILS]
            out = describe_walk(output, context.path if method is None else None)
            if out.error:
                raise GaitwebError(out.error if method is None else f"output: {out.error}")
            scores[metric] = _score(out, targets, database, scale)
    except GaitwebError as err:
        return Case(method=name, descriptor_distance=None, kinematic_distance=None, failure=str(err), **base)
    except Exception as err:  # noqa: BLE001 - a method's bug is that case's failure, recorded, not the run's end
        return Case(method=name, descriptor_distance=None, kinematic_distance=None,
                    failure=f"error: {type(err).__name__}: {err}", **base)
    _, k, terms = scores.get("kinematic", scores["descriptor"])
    return Case(method=name, descriptor_distance=scores["descriptor"][0], kinematic_distance=k,
                kinematic_terms=terms, details=details.get("descriptor") if metric_independent(name) else details,
                **base)


# ------------------------------------------------------------------ summary
def _finite_median(values: Sequence[float | None]) -> float | None:
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(finite)) if finite else None


def by_kind(case: Case) -> str:
    return case.query_kind


def by_kind_and_source(case: Case) -> str:
    return f"{case.query_kind}, {case.source}"


def delivered_stance_feet(details: dict | None) -> list[tuple[str, dict | None]]:
    """(side, stance foot of :func:`stance_feet`) of every output a case's details record (one per metric
    for ``median``); empty for the raw query and for failed cases."""
    details = details or {}
    found = [details] if "stance_feet" in details else [d for d in details.values()
                                                          if isinstance(d, dict) and "stance_feet" in d]
    return [item for d in found for item in d["stance_feet"].items()]


def summarize(cases: Sequence[Case], group: Callable[[Case], str] = by_kind) -> dict:
    """Per group (default: query kind) and method: cases, failures, and per metric the share (and count) of
    cases nearer the person than the median walk and than the nearest-to-query walk (a failure, or a failed
    baseline, counts as not nearer), how many cases both were scored in, and the median distance over the
    scored cases; for delivered outputs, the largest stance toe pitch and the number of feet that never
    stand."""
    by = {(c.query_kind, c.method, c.subject, c.query_file): c for c in cases}
    out: dict[str, dict] = {}
    for label in dict.fromkeys(group(c) for c in cases):
        out[label] = {}
        for method in dict.fromkeys(c.method for c in cases):
            mine = [c for c in cases if group(c) == label and c.method == method]
            row = {"cases": len(mine), "failed": sum(c.failure is not None for c in mine)}
            terms = [c.kinematic_terms for c in mine if c.kinematic_terms is not None]
            row["kinematic_terms_median"] = {g: _finite_median([t[g] for t in terms]) for g in GROUPS}
            feet = [f for c in mine for _, f in delivered_stance_feet(c.details)]
            if feet:
                pitches = [f["toe_pitch_deg"] for f in feet if f is not None]
                row["stance_toe_pitch_max_deg"] = max(pitches) if pitches else None
                row["feet_never_standing"] = sum(f is None for f in feet)
            for metric in METRICS:
                attr = f"{metric}_distance"
                values = [getattr(c, attr) for c in mine if getattr(c, attr) is not None]
                row[metric] = {"median_distance": float(np.median(values)) if values else None}
                for baseline in BASELINES:
                    if baseline == method:
                        continue
                    wins = scored = 0
                    for c in mine:
                        other = by.get((c.query_kind, baseline, c.subject, c.query_file))
                        mine_d = getattr(c, attr)
                        theirs = getattr(other, attr) if other else None
                        if mine_d is not None and theirs is not None:
                            scored += 1
                            wins += mine_d < theirs
                    row[metric][f"nearer_than_{baseline}"] = wins
                    row[metric][f"share_nearer_than_{baseline}"] = wins / len(mine) if mine else None
                    row[metric][f"scored_against_{baseline}"] = scored
            out[label][method] = row
    return out


def format_table(summary: Mapping[str, Mapping[str, dict]]) -> str:
    """The summary as a Markdown table: one row per query kind and method; shares are of all cases (failures
    count as not nearer), then of the cases where both the method and the baseline were scored."""
    head = ("| query | method | cases | failed | kinematic: nearer than median walk | nearer than nearest walk "
            "| median distance | descriptor: nearer than median walk | nearer than nearest walk | median distance |")
    lines = [head, "|" + "---|" * 10]

    def share(row: dict, metric: str, baseline: str) -> str:
        if f"nearer_than_{baseline}" not in row[metric]:
            return "—"
        wins, scored = row[metric][f"nearer_than_{baseline}"], row[metric][f"scored_against_{baseline}"]
        return f"{wins}/{row['cases']} ({100 * wins / row['cases']:.0f} %) · {wins}/{scored} scored"

    def dist(row: dict, metric: str) -> str:
        value = row[metric]["median_distance"]
        return "—" if value is None else f"{value:.2f}"

    for label, methods in summary.items():
        for method, row in methods.items():
            lines.append(f"| {label} | {method} | {row['cases']} | {row['failed']} | "
                         f"{share(row, 'kinematic', 'median')} | {share(row, 'kinematic', 'nearest')} | "
                         f"{dist(row, 'kinematic')} | {share(row, 'descriptor', 'median')} | "
                         f"{share(row, 'descriptor', 'nearest')} | {dist(row, 'descriptor')} |")
    return "\n".join(lines)


def format_terms(summary: Mapping[str, Mapping[str, dict]]) -> str:
    """Median z-scored difference to the person per kinematic component (Markdown): which parts of the gait
    a method carries over."""
    lines = ["| query | method | " + " | ".join(GROUPS) + " |", "|" + "---|" * (len(GROUPS) + 2)]
    for label, methods in summary.items():
        for method, row in methods.items():
            cells = [("—" if row["kinematic_terms_median"][g] is None else f"{row['kinematic_terms_median'][g]:.2f}")
                     for g in GROUPS]
            lines.append(f"| {label} | {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def failure_counts(cases: Iterable[Case]) -> dict[str, int]:
    """How many cases failed for each reason (the reason's text before any detail in parentheses)."""
    counts: dict[str, int] = {}
    for c in cases:
        if c.failure:
            reason = c.failure.split(" (")[0]
            counts[reason] = counts.get(reason, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


# ------------------------------------------------------------------ generated populations
def walker_walks(n_subjects: int, *, seed: int = 0, duration_s: float = 5.0) -> tuple[list[tuple[str, Motion]], Callable]:
    """A walker population (one walk per subject) and its perceptual label distance function."""
    rng = np.random.default_rng(seed)
    params = [WalkerParams.random(int(s)) for s in rng.integers(0, 2**31, n_subjects)]
    walks = [(f"walker{k:03d}", generate_walker(p, duration_s=duration_s)) for k, p in enumerate(params)]
    table = np.vstack([perceptual_parameters(p) for p in params])
    table = (table - table.mean(axis=0)) / np.where(table.std(axis=0) > 0, table.std(axis=0), 1.0)
    perceptual = squareform(pdist(table))

    def distance_fn(database: GaitDatabase) -> np.ndarray:
        return perceptual

    return walks, distance_fn


def repeat_walks(params: WalkerParams, n_walks: int, *, seed: int = 0, duration_s: float = 5.0) -> list[Motion]:
    """Several walks of one generated person, as on different days: cadence and stride vary by a few
    per cent, the starting phase anywhere (the person's style parameters stay)."""
    rng = np.random.default_rng(seed)
    walks = []
    for _ in range(n_walks):
        varied = replace(params, cadence_steps_s=params.cadence_steps_s * rng.uniform(0.96, 1.04),
                         stride_length_m=params.stride_length_m * rng.uniform(0.97, 1.03),
                         phase_offset=float(rng.uniform(0.0, 1.0)))
        walks.append(generate_walker(varied, duration_s=duration_s))
    return walks
