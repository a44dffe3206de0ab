"""The per-participant plan: sections, same-gender matching, side counterbalancing, reproducibility,
catch trials and repeats."""

from __future__ import annotations

from collections import Counter

import pytest

from study.plan import Design, Person, PlanError, plan_participant, plan_study

PEOPLE = [Person("F1", "female"), Person("F2", "female"), Person("F3", "female"), Person("F4", "female"),
          Person("F5", "female"), Person("M1", "male"), Person("M2", "male"), Person("X", "female", excluded=True)]


def test_sections_and_same_gender_matching():
    plans = plan_study(Design(seed=3), PEOPLE)
    assert "X" not in plans
    f1 = plans["F1"]
    assert [t.section for t in f1] == [1] * 4 + [2] * 4  # section 1 first, then every other woman
    assert {t.other for t in f1 if t.section == 2} == {"F2", "F3", "F4", "F5"}
    assert {t.other for t in plans["M1"] if t.section == 2} == {"M2"}
    for trial in f1[4:]:  # both on the participant's own avatar, one side is the own gait
        assert trial.left["avatar"] == trial.right["avatar"] == "F1"
        own = trial.left if trial.own_side == "left" else trial.right
        theirs = trial.right if trial.own_side == "left" else trial.left
        assert own["gait"] == "F1" and theirs["gait"] == trial.other
    assert [t.position for t in f1] == list(range(len(f1)))


def test_any_gender_matching_pairs_everyone():
    plans = plan_study(Design(same_gender=False), PEOPLE)
    assert {t.other for t in plans["M1"] if t.section == 2} == {"F1", "F2", "F3", "F4", "F5", "M2"}


def test_section_one_compares_the_chosen_conditions_with_sides_balanced():
    trials = plan_participant(Design(seed=1, n_2afc_pairs=6, section1_b="generic-gait/own-avatar"), PEOPLE[0], PEOPLE)
    first = [t for t in trials if t.section == 1]
    assert len(first) == 6 and all(t.kind == "2afc" for t in first)
    assert Counter(t.own_side for t in first) == {"left": 3, "right": 3}
    for t in first:
        a = t.left if t.own_side == "left" else t.right
        b = t.right if t.own_side == "left" else t.left
        assert (a["gait"], a["avatar"]) == ("F1", "F1") and (b["gait"], b["avatar"]) == ("generic", "F1")
    assert sorted(t.left["clip"] for t in first) == list(range(6))


@pytest.mark.parametrize("seed", range(12))
def test_own_gait_left_in_half_the_pairs(seed):
    for person in PEOPLE[:5]:
        pairs = [t for t in plan_participant(Design(seed=seed), person, PEOPLE) if t.kind == "pair"]
        sides = Counter(t.own_side for t in pairs)
        assert sides["left"] == sides["right"] == 2


def test_odd_number_of_pairs_differs_by_one():
    people = PEOPLE[:4]  # three rivals each
    counts = Counter(t.own_side for t in plan_participant(Design(), people[0], people) if t.kind == "pair")
    assert sorted(counts.values()) == [1, 2]


def test_reproducible_from_seed_and_different_across_seeds():
    a, b, c = (plan_study(Design(seed=s), PEOPLE) for s in (7, 7, 8))
    assert a == b
    assert a != c
    orders = {tuple(t.other for t in plan if t.section == 2) for plan in (p["F1"] for p in
                                                                         (plan_study(Design(seed=s), PEOPLE)
                                                                          for s in range(10)))}
    assert len(orders) > 3  # the order really is shuffled per seed


def test_catch_trials_and_repeats():
    trials = plan_participant(Design(seed=5, catch_trials=2, repeat_trials=2), PEOPLE[0], PEOPLE)
    catches = [t for t in trials if t.kind == "catch"]
    assert len(catches) == 2
    assert all(t.left == t.right and t.left["gait"] == "F1" for t in catches)
    repeats = [t for t in trials if t.kind == "repeat"]
    assert len(repeats) == 2
    for repeat in repeats:
        original = trials[repeat.repeat_of]
        assert original.kind == "pair" and original.position < repeat.position
        assert (repeat.left, repeat.right) == (original.right, original.left)
        assert repeat.own_side != original.own_side and repeat.other == original.other


def test_bad_designs_are_refused():
    with pytest.raises(PlanError, match="section1_a"):
        Design(section1_a="own-gait/own-shoes")
    with pytest.raises(PlanError, match="itself"):
        Design(section1_a="own-gait/own-avatar", section1_b="own-gait/own-avatar")
    with pytest.raises(PlanError, match="M1: 3 repeats"):
        plan_study(Design(repeat_trials=3), PEOPLE)
    with pytest.raises(PlanError, match="unique"):
        plan_study(Design(), [Person("A", "female"), Person("A", "male")])
