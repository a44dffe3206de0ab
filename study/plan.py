"""The per-participant plan of trials, reproducible from the study seed.

Section 1: ``k`` two-alternative forced-choice pairs comparing two conditions the researcher chooses
(default: own gait on the own avatar vs own gait on a generic avatar), one walk clip each. Section 2: the
participant's own gait against every other (same-gender, when asked) participant's gait, both on the
participant's own avatar; each pair asks Q1 and Q2. Within each section the own gait (condition A) is on
the left in half the pairs and on the right in the other half; order is shuffled per participant. Catch
trials show the same gait on both sides (expected answer: "No difference"); repeats show a pair again
with its sides swapped.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from motion.errors import GaitwebError

GENERIC = "generic"
CONDITIONS = ("own-gait/own-avatar", "own-gait/generic-avatar", "generic-gait/own-avatar")
EXPECTED_CATCH_ANSWER = 4  # "No difference"


class PlanError(GaitwebError):
    """The study's design cannot be planned (bad setting, too few participants)."""


@dataclass(frozen=True)
class Design:
    """The study settings the plan depends on."""

    seed: int = 0
    same_gender: bool = True
    n_2afc_pairs: int = 4
    section1_a: str = "own-gait/own-avatar"
    section1_b: str = "own-gait/generic-avatar"
    catch_trials: int = 0
    repeat_trials: int = 0

    def __post_init__(self) -> None:
        for name in ("section1_a", "section1_b"):
            if getattr(self, name) not in CONDITIONS:
                raise PlanError(f"{name}: unknown condition {getattr(self, name)!r}; use one of {', '.join(CONDITIONS)}")
        if self.section1_a == self.section1_b and self.n_2afc_pairs:
            raise PlanError("section 1 compares a condition with itself")
        for name in ("n_2afc_pairs", "catch_trials", "repeat_trials"):
            if getattr(self, name) < 0:
                raise PlanError(f"{name} must be ≥ 0")


@dataclass(frozen=True)
class Person:
    """A participant as the plan sees them."""

    code: str
    gender: str
    excluded: bool = False


@dataclass(frozen=True)
class TrialSpec:
    """One trial: what is shown on each side (``{"gait", "avatar", "clip"}``) and where the own gait is."""

    position: int
    section: int
    kind: str  # "2afc" | "pair" | "catch" | "repeat"
    own_side: str  # "left" | "right"
    left: dict = field(hash=False)
    right: dict = field(hash=False)
    other: str | None = None
    repeat_of: int | None = None


def stimulus(condition: str, code: str, clip: int) -> dict:
    """The stimulus of a section-1 condition for participant ``code``."""
    gait, avatar = (part.split("-")[0] for part in condition.split("/"))
    return {"gait": code if gait == "own" else GENERIC, "avatar": code if avatar == "own" else GENERIC,
            "clip": clip}


def participant_rng(seed: int, code: str) -> np.random.Generator:
    """A generator for one participant, stable across runs and Python versions (no ``hash()``)."""
    digest = int.from_bytes(hashlib.sha256(code.encode()).digest()[:8], "big")
    return np.random.default_rng([seed, digest])


def balanced_sides(n: int, rng: np.random.Generator) -> list[str]:
    """``n`` sides, half "left" and half "right" (the odd one drawn at random), in random order."""
    n_left = n // 2 + (int(rng.integers(2)) if n % 2 else 0)
    sides = np.array(["left"] * n_left + ["right"] * (n - n_left))
    return list(rng.permutation(sides))


def _placed(own: dict, other: dict, side: str) -> tuple[dict, dict]:
    return (own, other) if side == "left" else (other, own)


def plan_participant(design: Design, person: Person, others: Sequence[Person]) -> list[TrialSpec]:
    """The ordered trials of ``person``; ``others`` are the candidates for section 2 (filtered here)."""
    rng = participant_rng(design.seed, person.code)
    rivals = [o for o in others if o.code != person.code and not o.excluded
              and (not design.same_gender or o.gender == person.gender)]
    if design.repeat_trials > len(rivals):
        raise PlanError(f"participant {person.code}: {design.repeat_trials} repeats asked but only "
                        f"{len(rivals)} section-2 pairs")

    section1: list[dict] = []
    for clip, side in enumerate(balanced_sides(design.n_2afc_pairs, rng)):
        left, right = _placed(stimulus(design.section1_a, person.code, clip),
                              stimulus(design.section1_b, person.code, clip), side)
        section1.append({"section": 1, "kind": "2afc", "own_side": side, "left": left, "right": right})

    own = {"gait": person.code, "avatar": person.code, "clip": 0}
    section2: list[dict] = []
    for rival, side in zip(rivals, balanced_sides(len(rivals), rng), strict=True):
        theirs = {"gait": rival.code, "avatar": person.code, "clip": 0}
        left, right = _placed(own, theirs, side)
        section2.append({"section": 2, "kind": "pair", "own_side": side, "left": left, "right": right,
                         "other": rival.code})
    catches = [{"section": 2, "kind": "catch", "own_side": side, "left": own, "right": own}
               for side in balanced_sides(design.catch_trials, rng)]

    order1 = [section1[i] for i in rng.permutation(len(section1))]
    originals = [section2[i] for i in rng.permutation(len(section2))]
    repeated = rng.choice(len(originals), size=design.repeat_trials, replace=False) if originals else []
    repeats = [{**originals[i], "kind": "repeat", "own_side": _swap(originals[i]["own_side"]),
                "left": originals[i]["right"], "right": originals[i]["left"], "original": int(i)}
               for i in repeated]
    mixed = originals + catches + repeats
    order2 = [mixed[i] for i in rng.permutation(len(mixed))]
    # Repeats come after their originals, whatever the shuffle did: swap each repeat behind its original.
    order2 = _repeats_after_originals(order2, originals)

    trials = order1 + order2
    position_of = {id(t): n for n, t in enumerate(trials)}
    specs = []
    for n, t in enumerate(trials):
        repeat_of = position_of[id(originals[t["original"]])] if t["kind"] == "repeat" else None
        specs.append(TrialSpec(position=n, section=t["section"], kind=t["kind"], own_side=t["own_side"],
                               left=t["left"], right=t["right"], other=t.get("other"), repeat_of=repeat_of))
    return specs


def _swap(side: str) -> str:
    return "right" if side == "left" else "left"


def _repeats_after_originals(order: list[dict], originals: list[dict]) -> list[dict]:
    order = list(order)
    for i, trial in enumerate(order):
        if trial["kind"] != "repeat":
            continue
        j = next(k for k, t in enumerate(order) if t is originals[trial["original"]])
        if j > i:
            order[i], order[j] = order[j], order[i]
    return order


def plan_study(design: Design, people: Iterable[Person]) -> dict[str, list[TrialSpec]]:
    """Plans of every non-excluded participant, by code."""
    people = list(people)
    codes = [p.code for p in people]
    if len(set(codes)) != len(codes):
        raise PlanError("participant codes are not unique")
    return {p.code: plan_participant(design, p, people) for p in people if not p.excluded}
