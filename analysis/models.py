"""Trained similarity models on disk: a joblib file and a JSON card per version.

Layout: ``models/NAME/v1/``, ``models/NAME/v2/`` … each holding ``model.joblib`` (the fitted
``PairClassifier`` with the gait table it was trained on) and ``card.json``: when and with which versions
it was made, the gait-webs (studies, sha256 of each file), counts, feature settings, the cross-validation
tables, and — for a retrained model — what changed against the previous version. Retraining after a
new study is training on the merged gait-webs into the same NAME, which adds the next version.

Loading checks the card against this installation (card format, scikit-learn version, descriptor
version, feature settings) and refuses an incompatible model with a one-line ``ModelError``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import asdict, dataclass, fields
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import joblib
import numpy as np
import sklearn
from sklearn.base import BaseEstimator

from motion.atomic import file_sha256
from motion.errors import GaitwebError
from motion.io import load
from motion.motion import Motion

from .classifier import (
    AUTO_CANDIDATES,
    DISSIMILAR,
    MODEL_CHOICES,
    PAPER_NAME,
    SIMILAR,
    THRESHOLD_NAME,
    PairClassifier,
    baseline_models,
    candidate_models,
    stack_pairs,
)
from .descriptor import describe
from .descriptors import describe as describe_kind
from .descriptors import descriptor_kind as registered_kind
from .descriptors import descriptor_names
from .evaluation import (
    DEFAULT_SPLITS,
    SELECTED_NAME,
    PairData,
    SelectedPairModel,
    TooFewPairsError,
    auto_candidates,
    evaluate,
    format_table,
    summary,
)
from .gaitweb import GaitWeb
from .robust import (
    DEFAULT_CUTOFF_HZ,
    RepeatabilityWeighting,
    robust_cycles,
    robust_features,
)

CARD_FORMAT = 2
READABLE_CARD_FORMATS = (1, 2)
MODEL_FILE, CARD_FILE = "model.joblib", "card.json"
_VERSION_DIR = re.compile(r"^v(\d+)$")


class ModelError(GaitwebError):
    """A model file or card is missing, unreadable or incompatible with this installation."""


DESCRIPTOR_KINDS = ("paper", "robust", "robust-weighted", "robust-curves")
"""Per-gait features a model can take: the paper's 24 numbers; `analysis.robust.robust_features` (19,
both feet); the robust features weighted by their within-walk repeatability (learned at training); the
robust features with the walk's hip, knee and arm curves, stride, step width and trunk lean
(`analysis.descriptors`, 55)."""


@dataclass(frozen=True)
class FeatureSettings:
    """How gaits become feature vectors and which pair model is trained (recorded in the card).

    ``model`` is a key of `analysis.classifier.MODEL_CHOICES`: ``auto`` chooses by nested grouped CV.
    """

    descriptor: str = "paper"
    foot: str = "left"                 # reference foot of the paper's descriptor (robust uses both feet)
    cutoff_hz: float = DEFAULT_CUTOFF_HZ
    model: str = "auto"
    n_components: int = 6
    pair_mode: str = "concat"
    hidden: int = 16
    alpha: float = 1.0

    def __post_init__(self) -> None:
        if self.descriptor not in DESCRIPTOR_KINDS:
            raise GaitwebError(f"descriptor must be one of {', '.join(DESCRIPTOR_KINDS)}, got {self.descriptor!r}")
        if self.model not in MODEL_CHOICES:
            raise GaitwebError(f"model must be one of {', '.join(MODEL_CHOICES)}, got {self.model!r}")

    @property
    def feature_names(self) -> tuple[str, ...]:
        return descriptor_names(self.descriptor)

    @property
    def feature_version(self) -> int:
        return registered_kind(self.descriptor).version

    def features(self, motion: Motion, weighting: RepeatabilityWeighting | None = None) -> np.ndarray:
        """The feature vector of one walk under these settings (``weighting``: the model's, for
        ``robust-weighted``)."""
        if self.descriptor == "paper":
            return describe(motion, foot=self.foot)
        if self.descriptor == "robust-curves":
            return describe_kind(motion, self.descriptor)
        features = robust_features(motion, cutoff_hz=self.cutoff_hz)
        if self.descriptor == "robust-weighted":
            if weighting is None:
                raise ModelError("robust-weighted features need the model's repeatability weights")
            return weighting.transform(features[None])[0]
        return features

    def classifier(self, random_state: int = 0) -> PairClassifier:
        """The paper's MLP with these settings (what ``--model paper-mlp`` trains)."""
        return PairClassifier(n_components=self.n_components, pair_mode=self.pair_mode, hidden=self.hidden,
                              alpha=self.alpha, random_state=random_state)

    def estimator(self, random_state: int = 0) -> BaseEstimator:
        """The estimator ``model`` names (``auto``: the nested grouped-CV selection among the candidates)."""
        candidates = candidate_models(self.classifier(random_state))
        name = MODEL_CHOICES[self.model]
        return SelectedPairModel(auto_candidates(candidates), seed=random_state) if name is None else candidates[name]

    @classmethod
    def from_card(cls, values: dict, where: str) -> FeatureSettings:
        values = dict(values)
        if "robust" in values:          # cards before descriptor kinds: robust=True was the robust features
            values.setdefault("descriptor", "robust" if values.pop("robust") else "paper")
            values.setdefault("model", "paper-mlp")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ModelError(f"{where}: unknown feature settings {', '.join(unknown)} (made by a newer gaitweb?)")
        try:
            return cls(**values)
        except GaitwebError as err:
            raise ModelError(f"{where}: {err}") from None


@dataclass
class TrainedModel:
    """A fitted pair classifier with its gait table and card; what synthesis queries."""

    classifier: BaseEstimator
    settings: FeatureSettings
    gait_ids: list[str]
    table: np.ndarray
    card: dict
    path: Path | None = None
    weighting: RepeatabilityWeighting | None = None

    @property
    def descriptor_kind(self) -> str:
        """Which per-gait features this model takes (one of `DESCRIPTOR_KINDS`)."""
        return self.settings.descriptor

    @property
    def usable_as_filter(self) -> tuple[bool, str]:
        """(True, why) only when the card's grouped CV shows the chosen model beating the distance threshold
        in the same run; otherwise (False, why). Synthesis filters by the model only when True."""
        selection = self.card.get("selection")
        if not isinstance(selection, dict):
            return False, "card written before model selection (retrain with gaitweb train)"
        return bool(selection.get("beats_threshold")), str(selection.get("reason", ""))

    def features(self, motion: Motion) -> np.ndarray:
        """The feature vector this model expects for a walk."""
        return self.settings.features(motion, self.weighting)

    def predict_similar(self, x_query: np.ndarray, X_database: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For a query gait's features and a database (gaits, d): labels (−1 similar, +1 dissimilar) and the
        probability of "similar", averaged over both pair orders (the judgement is nearly symmetric)."""
        x_query = np.asarray(x_query, dtype=np.float64).ravel()
        X_database = np.atleast_2d(np.asarray(X_database, dtype=np.float64))
        d = len(self.settings.feature_names)
        if x_query.shape != (d,) or X_database.shape[1] != d:
            raise ModelError(f"this model takes {d} features per gait ({self.descriptor_kind} descriptor), got "
                             f"query {x_query.shape} and database {X_database.shape}")
        query = np.broadcast_to(x_query, X_database.shape)
        similar_column = list(self.classifier.classes_).index(SIMILAR)
        # both orders in one call: the pipeline's per-call input checks cost far more than its arithmetic
        both = self.classifier.predict_proba(np.vstack([np.hstack([query, X_database]),
                                                        np.hstack([X_database, query])]))[:, similar_column]
        probability = (both[:len(X_database)] + both[len(X_database):]) / 2
        return np.where(probability >= 0.5, SIMILAR, DISSIMILAR), probability


def package_version() -> str:
    try:
        return version("gaitweb")
    except PackageNotFoundError:
        return "unknown"


def versions_in(name_dir: Path) -> list[tuple[int, Path]]:
    """(number, folder) of the versions of a model NAME folder, oldest first."""
    if not name_dir.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in name_dir.iterdir() if (m := _VERSION_DIR.match(p.name)) and p.is_dir()]
    return sorted(found)


def resolve_model_dir(path: str | os.PathLike) -> Path:
    """A version folder (holding card.json), or a NAME folder's latest version."""
    path = Path(path)
    if (path / CARD_FILE).is_file():
        return path
    versions = versions_in(path)
    if versions:
        return versions[-1][1]
    raise ModelError(f"{path}: no model here (expected {CARD_FILE} or version folders v1, v2, …)")


def read_card(model_dir: Path) -> dict:
    card_path = model_dir / CARD_FILE
    try:
        card = json.loads(card_path.read_text())
    except FileNotFoundError:
        raise ModelError(f"{card_path}: no model card") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ModelError(f"{card_path}: not a readable model card ({err})") from None
    if not isinstance(card, dict):
        raise ModelError(f"{card_path}: a model card is a JSON object")
    return card


def check_compatible(card: dict, where: str) -> FeatureSettings:
    """The card's feature settings, after checking that this installation can use the model."""
    if card.get("card_format") not in READABLE_CARD_FORMATS:
        raise ModelError(f"{where}: card format {card.get('card_format')!r}, this gaitweb reads "
                         f"{', '.join(map(str, READABLE_CARD_FORMATS))}")
    made_with = str(card.get("versions", {}).get("scikit-learn", "?"))
    if made_with.split(".")[:2] != sklearn.__version__.split(".")[:2]:
        raise ModelError(f"{where}: trained with scikit-learn {made_with}, this is {sklearn.__version__}; "
                         f"retrain the model (gaitweb train)")
    settings = FeatureSettings.from_card(card.get("features", {}).get("settings", {}), where)
    recorded = card.get("features", {}).get("version")
    if recorded != settings.feature_version:
        raise ModelError(f"{where}: made with {settings.descriptor} descriptor version {recorded}, this gaitweb computes version "
                         f"{settings.feature_version}; retrain the model (gaitweb train)")
    if list(card.get("features", {}).get("names", [])) != list(settings.feature_names):
        raise ModelError(f"{where}: the card's feature names differ from this gaitweb's")
    return settings


def load_model(path: str | os.PathLike, *, expect: FeatureSettings | None = None) -> TrainedModel:
    """Load a model version (or a NAME folder's latest), checking compatibility; ``expect`` also demands
    the given feature settings."""
    model_dir = resolve_model_dir(path)
    card = read_card(model_dir)
    settings = check_compatible(card, str(model_dir / CARD_FILE))
    if expect is not None and expect != settings:
        raise ModelError(f"{model_dir}: feature settings {asdict(settings)} differ from the expected {asdict(expect)}")
    try:
        stored = joblib.load(model_dir / MODEL_FILE)
    except FileNotFoundError:
        raise ModelError(f"{model_dir / MODEL_FILE}: model file missing") from None
    except Exception as err:      # unpickling failures come in many types; all mean "unusable file"
        raise ModelError(f"{model_dir / MODEL_FILE}: cannot be loaded ({type(err).__name__}: {err})") from None
    if stored.get("sha256") != card.get("model_sha256"):
        raise ModelError(f"{model_dir}: model file does not match its card (sha256 differs)")
    return TrainedModel(stored["classifier"], settings, list(stored["gait_ids"]), np.asarray(stored["table"]),
                        card, model_dir, stored.get("weighting"))


def save_model(out: str | os.PathLike, classifier: BaseEstimator, settings: FeatureSettings, gait_ids: list[str],
               table: np.ndarray, card: dict, weighting: RepeatabilityWeighting | None = None) -> Path:
    """Write the next version under the NAME folder ``out`` (v1, v2 …) atomically; returns its folder."""
    name_dir = Path(out)
    name_dir.mkdir(parents=True, exist_ok=True)
    versions = versions_in(name_dir)
    number = versions[-1][0] + 1 if versions else 1
    target = name_dir / f"v{number}"
    staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=name_dir))
    try:
        payload_hash = hashlib.sha256(np.ascontiguousarray(table, dtype="<f8").tobytes()
                                      + "\n".join(gait_ids).encode()).hexdigest()
        joblib.dump({"classifier": classifier, "gait_ids": list(gait_ids), "table": np.asarray(table),
                     "weighting": weighting, "sha256": payload_hash}, staging / MODEL_FILE)
        card = {**card, "name": name_dir.name, "version": number, "model_sha256": payload_hash,
                "features": {"settings": asdict(settings), "version": settings.feature_version,
                             "names": list(settings.feature_names)}}
        (staging / CARD_FILE).write_text(json.dumps(card, indent=2, sort_keys=False) + "\n")
        staging.rename(target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return target


def card_changes(previous: dict, current: dict) -> dict:
    """What changed from the previous model's card to this one: studies, gait-web files, gaits (compared by
    their motion's content hash, so renamed codes are not new gaits), pair counts, feature settings, the
    chosen model and every candidate's grouped-CV macro F1."""
    def gaits(card: dict) -> dict[str, str]:
        entry = card.get("gaits", {})
        return dict(zip(entry.get("motion_sha256", []), entry.get("ids", []), strict=False))

    def webs(card: dict) -> dict[str, str]:
        return {w["sha256"]: w["path"] for w in card.get("gaitwebs", [])}

    prev_studies, cur_studies = set(previous.get("studies", [])), set(current.get("studies", []))
    prev_webs, cur_webs = webs(previous), webs(current)
    prev_gaits, cur_gaits = gaits(previous), gaits(current)
    change = {
        "previous": f"{previous.get('name')}/v{previous.get('version')}",
        "studies_added": sorted(cur_studies - prev_studies),
        "studies_removed": sorted(prev_studies - cur_studies),
        "gaitwebs_added": sorted(cur_webs[h] for h in set(cur_webs) - set(prev_webs)),
        "gaitwebs_removed": sorted(prev_webs[h] for h in set(prev_webs) - set(cur_webs)),
        "gaits_added": sorted(cur_gaits[h] for h in set(cur_gaits) - set(prev_gaits)),
        "gaits_removed": sorted(prev_gaits[h] for h in set(prev_gaits) - set(cur_gaits)),
        "counts": {k: {"before": previous.get("counts", {}).get(k), "after": v}
                   for k, v in current.get("counts", {}).items() if previous.get("counts", {}).get(k) != v},
    }
    prev_settings = previous.get("features", {}).get("settings", {})
    cur_settings = current.get("features", {}).get("settings", {})
    change["settings"] = {k: {"before": prev_settings.get(k), "after": v} for k, v in cur_settings.items()
                          if prev_settings.get(k) != v}
    change["chosen_model"] = {"before": previous.get("selection", {}).get("chosen", PAPER_NAME),
                              "after": current.get("selection", {}).get("chosen")}
    names = [n for n in {**_grouped(previous), **_grouped(current)} if not n.startswith("n_")]
    change["grouped_f1_macro"] = {name: {"before": _macro(previous, name), "after": _macro(current, name)}
                                  for name in names}
    change["grouped_f1_macro"]["headline"] = {"before": headline_f1(previous), "after": headline_f1(current)}
    return change


def _grouped(card: dict) -> dict:
    grouped = card.get("cv", {}).get("grouped", {})
    return grouped if isinstance(grouped, dict) else {}


def _macro(card: dict, name: str) -> float | None:
    try:
        return _grouped(card)[name]["macro avg"]["f1"]
    except (KeyError, TypeError):
        return None


def headline_f1(card: dict) -> float | None:
    """The card's honest headline: the grouped-CV macro F1 of the chosen model (for ``auto``, of the nested
    selection); cards before model selection: the paper MLP's."""
    selection = card.get("selection", {})
    return _macro(card, selection.get("headline", PAPER_NAME))


@dataclass
class TrainingResult:
    model_dir: Path
    card: dict
    tables: str


def resolve_motion(motions_dir: Path, node: str, attributes: dict) -> Path:
    """The motion file of a gait vertex, looked up in ``motions_dir/STUDY/`` (each study of the vertex) first,
    then in ``motions_dir``: its ``motion`` attribute (a file name or path; several joined by ";" — the first
    present wins), else a single file named after the subject."""
    subject = str(attributes.get("subject", node))
    studies = [s for s in str(attributes.get("study") or "").split(";") if plain_folder_name(s)]
    folders = [(motions_dir / s, subject.removeprefix(f"{s}/")) for s in studies if (motions_dir / s).is_dir()]
    for folder, code in [*folders, (motions_dir, subject)]:
        for candidate in str(attributes.get("motion") or "").split(";"):
            if candidate and (folder / candidate).is_file():
                return folder / candidate
        matches = sorted(p for p in folder.glob(f"{glob_escape(code)}.*") if p.is_file())
        if len(matches) == 1:
            return matches[0]
        if len(matches) > 1:
            raise GaitwebError(f"{folder}: several motion files for subject {subject!r}: "
                               f"{', '.join(p.name for p in matches)}")
    raise GaitwebError(f"{motions_dir}: no motion file for subject {subject!r} "
                       f"(motion attribute {attributes.get('motion')!r}, nor {subject}.*)")


def plain_folder_name(name: str) -> bool:
    """Whether a study name can be a subfolder of the motions folder as it is (one path component)."""
    return bool(name) and name not in (".", "..") and not any(c in name for c in "/\\\0")


def glob_escape(text: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", text)


def gait_table(vertices: list[str], motions: dict[str, Motion], settings: FeatureSettings
               ) -> tuple[np.ndarray, list[int], RepeatabilityWeighting | None]:
    """Feature table over the distinct gaits (vertices whose motions have the same content hash are one
    gait), each vertex's row, and the repeatability weighting learned for ``robust-weighted``.

    The weighting is learned from the gaits' per-cycle robust features (groups = gaits): it uses no pair
    label, but in cross-validation it has seen the test gaits' cycles (as a scaler fitted on all gaits)."""
    hashes = [motions[v].content_hash() for v in vertices]
    distinct = list(dict.fromkeys(hashes))
    first = {h: vertices[hashes.index(h)] for h in distinct}
    rows = [distinct.index(h) for h in hashes]
    if settings.descriptor != "robust-weighted":
        return np.vstack([settings.features(motions[first[h]]) for h in distinct]), rows, None
    cycles = [robust_cycles(motions[first[h]], cutoff_hz=settings.cutoff_hz) for h in distinct]
    weighting = RepeatabilityWeighting().fit(np.vstack(cycles), np.repeat(np.arange(len(cycles)), list(map(len, cycles))))
    return weighting.transform(np.vstack([c.mean(axis=0) for c in cycles])), rows, weighting


def selection_record(settings: FeatureSettings, cv: dict, chosen: str) -> dict:
    """The card's ``selection``: what was chosen, how, and whether it beat the distance threshold."""
    nested = MODEL_CHOICES[settings.model] is None
    headline = SELECTED_NAME if nested else chosen
    record = {"chosen": chosen, "requested": settings.model,
              "candidates": list(AUTO_CANDIDATES) if nested else [chosen], "cross_validated": list(candidate_models()),
              "criterion": "grouped-CV macro F1 (folds over gaits)", "nested": nested, "headline": headline,
              "selection_note": ("chosen by an inner grouped CV on each training split; the 'selected (nested)' "
                                 "row is the honest figure for the choice, the candidates' rows are optimistic for "
                                 "the winner; the paper's MLP is reported, not chosen automatically (its "
                                 "grouped-CV F1 is too unstable at a study's size to pick it by CV)" if nested else f"fixed by --model {settings.model}; no selection")}
    if "skipped" in cv:
        return {**record, "beats_threshold": False,
                "reason": f"no grouped cross-validation ({cv['skipped']}); not used as a filter"}
    mine, threshold = cv["grouped"][headline]["macro avg"], cv["grouped"][THRESHOLD_NAME]["macro avg"]
    figures = (f"macro F1 {mine['f1']:.2f} [{mine['f1_lo']:.2f}, {mine['f1_hi']:.2f}] vs "
               f"{threshold['f1']:.2f} [{threshold['f1_lo']:.2f}, {threshold['f1_hi']:.2f}]")
    beats = chosen != THRESHOLD_NAME and mine["f1"] > threshold["f1"]
    if chosen == THRESHOLD_NAME:
        reason = f"the distance threshold itself was chosen ({figures} for the choice); nothing learned to filter by"
    else:
        verb = "beats" if beats else "does not beat"
        reason = f"{headline if nested else chosen} {verb} the distance threshold under grouped CV: {figures}"
    return {**record, "beats_threshold": bool(beats), "reason": reason}


def untrainable_reason(labels: Iterable[int]) -> str | None:
    """Why a study's labels cannot train a pair model (none, or one label only: a small pilot such as the
    4-participant demo can call every pair "dissimilar"), or None when they hold both."""
    found = set(np.asarray(list(labels), dtype=int).tolist())
    if not found:
        return "no labelled pair"
    if len(found) < 2:
        return f"every labelled pair is {'similar' if found == {SIMILAR} else 'dissimilar'}"
    return None


def train(webs: list[str | os.PathLike], motions_dir: str | os.PathLike, out: str | os.PathLike, *,
          settings: FeatureSettings | None = None, previous: str | os.PathLike | None = None,
          n_repeats: int = 6, seed: int = 0, n_boot: int = 1000,
          people: dict[tuple[str, str], str] | None = None) -> TrainingResult:
    """Train on the merged gait-webs (``people``: who is who across studies, see `GaitWeb.merge`): features of every labelled gait, both CV protocols for every candidate
    and the majority-class baseline, the nested grouped-CV selection (``model="auto"``), a final fit on all
    pairs; writes the next version of ``out`` with its card."""
    settings = settings or FeatureSettings()
    if not webs:
        raise GaitwebError("train: give at least one gait-web or responses CSV")
    motions_dir = Path(motions_dir)
    if not motions_dir.is_dir():
        raise GaitwebError(f"{motions_dir}: motions folder not found")
    web = GaitWeb.read_many(webs, people)
    labelled = web.labelled_pairs()
    if not labelled:
        raise GaitwebError(f"train: the gait-web(s) {', '.join(map(str, webs))} hold no labelled pairs")
    vertices = sorted({g for i, j, _ in labelled for g in (i, j)})
    files = {g: resolve_motion(motions_dir, g, dict(web.nodes[g])) for g in vertices}
    motions = {g: load(path) for g, path in files.items()}
    table, rows, weighting = gait_table(vertices, motions, settings)
    row_of = dict(zip(vertices, rows, strict=True))
    gait_ids = [next(v for v in vertices if row_of[v] == r) for r in range(len(table))]
    pairs = np.array([(row_of[i], row_of[j]) for i, j, _ in labelled])
    labels = np.array([lab for _, _, lab in labelled])
    keep = pairs[:, 0] != pairs[:, 1]                  # two codes of one gait judging each other: no pair
    pairs, labels = pairs[keep], labels[keep]
    data = PairData(table, pairs, labels, gait_ids)

    if (why := untrainable_reason(labels)) is not None:
        raise GaitwebError(f"train: {', '.join(map(str, webs))}: {why}; a classifier needs similar and dissimilar pairs")
    requested = MODEL_CHOICES[settings.model]
    try:
        reports = evaluate(data, baseline_models(settings.classifier(seed)), n_repeats=n_repeats, seed=seed, n_boot=n_boot,
                           nested=requested is None)
        cv = {**summary(reports), "n_repeats": n_repeats, "seed": seed, "n_splits": DEFAULT_SPLITS}
    except TooFewPairsError as err:  # a pilot study: the model is still trained, its card says why no CV
        reports, cv = {}, {"skipped": str(err)}
    fitted = settings.estimator(random_state=seed).fit(stack_pairs(table, pairs), labels)
    chosen = fitted.chosen_ if isinstance(fitted, SelectedPairModel) else requested
    classifier = fitted.model_ if isinstance(fitted, SelectedPairModel) else fitted
    vertex_hash = [motions[v].content_hash() for v in vertices]
    card = {
        "card_format": CARD_FORMAT,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": {"gaitweb": package_version(), "scikit-learn": sklearn.__version__, "numpy": np.__version__},
        "studies": web.studies,
        "gaitwebs": [{"path": str(p), "sha256": file_sha256(p)} for p in webs],
        "descriptor_kind": settings.descriptor,
        "counts": {"gaits": len(gait_ids), "vertices": len(vertices), "pairs": int(len(labels)),
                   "similar": int((labels == SIMILAR).sum()), "dissimilar": int((labels != SIMILAR).sum())},
        "gaits": {"ids": gait_ids, "motion_sha256": [vertex_hash[vertices.index(g)] for g in gait_ids],
                  "files": [files[g].name for g in gait_ids],
                  "same_gait": {g: [v for v in vertices if row_of[v] == r and v != g]
                                for r, g in enumerate(gait_ids) if sum(x == r for x in rows) > 1}},
        "cv": cv,
        "selection": selection_record(settings, cv, chosen),
    }
    if weighting is not None:
        card["features_note"] = ("repeatability weights learned from the training gaits' per-cycle robust "
                                 "features (no pair labels); grouped CV reuses them for the test gaits")
    name_dir = Path(out)
    previous_dir = resolve_model_dir(previous) if previous else (
        versions_in(name_dir)[-1][1] if versions_in(name_dir) else None)
    if previous_dir is not None:
        card["changes"] = card_changes(read_card(previous_dir), {**card, "features": {"settings": asdict(settings)}})
    model_dir = save_model(name_dir, classifier, settings, gait_ids, table, card, weighting)
    tables = "\n\n".join(format_table(per_model, f"{protocol} cross-validation ({n_repeats} trials), "
                                                 f"{len(labels)} pairs over {len(gait_ids)} gaits")
                         for protocol, per_model in reports.items()) or f"cross-validation skipped: {cv.get('skipped')}"
    return TrainingResult(model_dir, read_card(model_dir), tables)


def list_models(root: str | os.PathLike = "models") -> list[dict]:
    """One row per model version under ``root``: name, version, created, counts, studies, headline F1."""
    root = Path(root)
    if not root.is_dir():
        raise GaitwebError(f"{root}: models folder not found")
    rows = []
    for name_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        for number, folder in versions_in(name_dir):
            try:
                card = read_card(folder)
            except ModelError as err:
                rows.append({"name": name_dir.name, "version": number, "error": str(err)})
                continue
            rows.append({"name": name_dir.name, "version": number, "created": card.get("created"),
                         "gaits": card.get("counts", {}).get("gaits"), "pairs": card.get("counts", {}).get("pairs"),
                         "studies": card.get("studies", []), "grouped_f1_macro": headline_f1(card),
                         "descriptor": card.get("descriptor_kind") or FeatureSettings.from_card(
                             card.get("features", {}).get("settings", {}), str(folder)).descriptor,
                         "chosen": card.get("selection", {}).get("chosen", PAPER_NAME)})
    return rows
