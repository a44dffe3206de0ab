"""Walks from every rig in ../shared/data are delivered flat-footed, whatever the rig's rest pose.

A flat foot's toe pitch (ankle → toe bone below the horizontal) depends on the rig: 10–20° for CMU's
skeletons, 40° for Bandai's, 30° for the synthesis reference (the walker), 15° for the default avatar and
64° for CesiumMan, whose toe joint sits just below the ankle. So "flat-footed" is measured on the output
against the target's own flat foot (its rest pose, which stands on the floor): at its flattest in stance
the output's toe pitch is within 10° of the target's rest pitch and its ankle within 3 cm of the rest
ankle height above the floor. Before rest poses were compensated, Bandai's (every bone along its parent's
x axis) gave twisted local rotations whose blends with CMU walks stood at 60–80° toe pitch, the ankle
10–15 cm up; and a CMU foot was copied onto the walker heel-down, toes up by ~18°.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pytest

from motion import Motion, Skeleton
from motion.contacts import flat_mask, rest_foot, stance_foot
from motion.cycles import cycles
from motion.filters import lowpass
from motion.io import load
from motion.retarget import retarget
from motion.walker import generate_walker
from renderer.avatar import default_avatar
from renderer.gltf import load_glb
from synthesis.database import GaitDatabase, reference_skeleton
from synthesis.pipeline import DescriptorDistanceModel, synthesize

RIGS = {
    "cmu-motionbuilder": "mocap/cmu_mb_bvh_01-09/08_01.bvh",
    "cmu-mixed-line-ends": "mocap/cmu_bvh_misc/cmu_12_01_walk.bvh",
    "imusim-16_15": "mocap/cmu_bvh_misc/16_15.bvh",
    "cmu-asf-amc": "mocap/cmu_asfamc/S16/16_15.amc",
    "bandai": "mocap/bandai_namco/dataset-2_walk_normal_001.bvh",
    "xia": "mocap/xia_style/neutral_01_000.bvh",
    "pymo": "mocap/pymo_emotional/AV_8Walk_Meredith_HVHA_Rep1.bvh",
    "kinect-v1": "kinect/andersson_kinectgait/Person002/1.txt",  # all 16 Andersson walks: see below
    "kinect-v2": "kinect/ucalgary_btlabs/sub13/Run1/subject13_Seq_1_Gen_M_GeometricPositions_N.csv",
    "walker": None,
}
PITCH_TOL = np.radians(10.0)
ANKLE_TOL = 0.03  # m
MAX_OUTPUT_PITCH = np.radians(35.0)  # the must-show, on the synthesis reference skeleton


@dataclass(frozen=True)
class Target:
    """A retargeting target and its flat foot: rest toe pitch (rad) and rest ankle height above the floor."""

    name: str
    target: object
    skeleton: Skeleton
    pitch: float
    ankle: float


def flat_target(name: str, target) -> Target:
    skeleton = getattr(target, "skeleton", target)
    rest = rest_foot(skeleton, "left")
    if hasattr(target, "sole_points"):  # an avatar: its mesh's sole is the floor of its rest pose
        sole = float(target.sole_points()[1][:, 1].min())
        rest = rest_foot(skeleton, "left", sole=sole)
    return Target(name, target, skeleton, rest.pitch, rest.ankle_height)


@pytest.fixture(scope="module")
def targets(shared_data) -> dict[str, Target]:
    return {t.name: t for t in (
        flat_target("reference", reference_skeleton()),
        flat_target("default-avatar", default_avatar({"height": 1.62, "gender": "female"})),
        flat_target("cesiumman", load_glb(shared_data / "avatars" / "CesiumMan.glb")))}


def source_walk(shared_data, rig: str) -> Motion:
    if RIGS[rig] is None:
        return generate_walker(5, duration_s=4.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        motion = load(shared_data / RIGS[rig])
    # sensor positions are low-passed first, as the study pipeline and synthesis do (a Kinect foot joint
    # jitters by centimetres, i.e. by tens of degrees of toe pitch over an 8 cm foot)
    return motion.in_walker_frame() if motion.is_rotational else lowpass(motion)


def ankle_above_floor(motion: Motion, side: str) -> float:
    """The output's ankle height above the floor (y = 0, where retargeting puts the feet) at the foot's
    flattest: the lower quartile over the frames the foot stands."""
    standing = flat_mask(motion, side)
    return float(np.percentile(motion.world_positions()[standing, motion.skeleton.canonical[f"{side}_ankle"], 1], 25))


def flat_footed_problems(motion: Motion, target: Target, what: str) -> list[str]:
    """What keeps the output from standing flat on the target's feet (empty when it does)."""
    problems = []
    for side in ("left", "right"):
        stance = stance_foot(motion, side)
        if stance is None or stance.frames < 0.1 * motion.n_frames:
            problems.append(f"{what}: {side} foot never stands")
            continue
        ankle = ankle_above_floor(motion, side)
        if abs(stance.pitch - target.pitch) > PITCH_TOL or abs(ankle - target.ankle) > ANKLE_TOL:
            problems.append(f"{what} {side}: stance toe pitch {stance.pitch_deg:.1f}° ankle {100 * ankle:.1f} cm; "
                            f"{target.name}'s flat foot {np.degrees(target.pitch):.1f}° {100 * target.ankle:.1f} cm")
    return problems


def assert_flat_footed(motion: Motion, target: Target, what: str) -> None:
    problems = flat_footed_problems(motion, target, what)
    assert not problems, problems


TARGETS = ("reference", "default-avatar", "cesiumman")


@pytest.mark.parametrize("rig", list(RIGS))
@pytest.mark.parametrize("target_name", TARGETS)
def test_every_rig_is_retargeted_flat_footed(shared_data, targets, target_name, rig):
    source = source_walk(shared_data, rig)
    for side in ("left", "right"):  # the source stands: there is a flat foot to carry over
        assert stance_foot(source, side) is not None, f"{rig}: the recording's {side} foot never stands"
    target = targets[target_name]
    assert_flat_footed(retarget(source, target.target), target, f"{rig} on {target_name}")


@pytest.mark.parametrize(("target_name", "allowed"), [("default-avatar", 2), ("cesiumman", 3)])
def test_nearly_every_kinect_v1_walk_stands_flat_on_the_avatars(shared_data, targets, target_name, allowed):
    """All 16 Andersson Kinect v1 walks. The exceptions are a foot that hovers (its ankle 10–13 cm up where the
    flat foot has it at 6–9 cm, pitch right): Person001/1.txt (a take where the sensor followed the walker and
    the reader rebuilt the ground translation from the stance foot) and Person008/1–2.txt, whose left foot
    the sensor hardly ever sees still."""
    target = targets[target_name]
    problems = {path.relative_to(shared_data).as_posix(): flat_footed_problems(
        retarget(lowpass(load(path)), target.target), target, path.name)
        for path in sorted((shared_data / "kinect/andersson_kinectgait").glob("Person*/*.txt"))}
    failing = sorted(name for name, found in problems.items() if found)
    assert len(problems) == 16 and len(failing) <= allowed, failing


def test_a_rigs_flat_foot_comes_from_its_walk_not_its_rest_pose(shared_data):
    """Bandai's rest pose lays the foot level (0°), yet its walking foot stands at 40°: the rest pose says
    nothing about the flat foot, so retargeting measures it from the walk."""
    bandai = source_walk(shared_data, "bandai")
    assert abs(rest_foot(bandai.skeleton, "left").pitch_deg) < 1.0
    assert 35.0 < stance_foot(bandai, "left").pitch_deg < 45.0
    result = retarget(bandai, reference_skeleton())
    assert result.meta["foot_pitch_correction_deg"]["left"] == pytest.approx(
        rest_foot(reference_skeleton(), "left").pitch_deg - stance_foot(bandai, "left").pitch_deg, abs=0.01)


def _walks(shared_data, folder: str, pattern: str, count: int) -> list[Motion]:
    return [load(p) for p in sorted((shared_data / folder).glob(pattern))[:count]]


QUERIES = ["mocap/cmu_mb_bvh_01-09/07_01.bvh", "kinect/andersson_kinectgait/Person002/2.txt",
           "kinect/ucalgary_btlabs/sub3/Run2"]


def _query(shared_data, name: str):
    path = shared_data / name
    return sorted(path.glob("*.csv"))[0] if path.is_dir() else path


@pytest.mark.parametrize("database_kind", ["bandai-only", "bandai-and-cmu"])
def test_synthesized_walks_stand_flat_on_any_database(shared_data, targets, database_kind):
    walks = _walks(shared_data, "mocap/bandai_namco", "*.bvh", 16 if database_kind == "bandai-only" else 4)
    if database_kind == "bandai-and-cmu":  # the mix whose blends stood on tiptoe (60–80°)
        walks += _walks(shared_data, "mocap/cmu_mb_bvh_01-09", "0[5-8]_0*.bvh", 4)
    database = GaitDatabase.from_motions(walks)
    model = DescriptorDistanceModel(database)
    reference = targets["reference"]
    for name in QUERIES:
        output, _ = synthesize(_query(shared_data, name), database, model, n_cycles=3, quality=False)
        for side in ("left", "right"):
            stance = stance_foot(output, side)
            assert stance is not None and stance.pitch <= MAX_OUTPUT_PITCH, (name, side, stance)
        fitted = Target("fitted reference", output.skeleton, output.skeleton,
                        rest_foot(output.skeleton, "left").pitch, rest_foot(output.skeleton, "left").ankle_height)
        assert_flat_footed(output, fitted, f"{database_kind} ← {name}")
        assert reference.pitch - PITCH_TOL < stance_foot(output, "left").pitch
        assert cycles(output, foot="left")  # a walk whose gait cycle the motion core finds again


def test_foot_skate_says_no_contact_found_rather_than_zero():
    from synthesis.feet import describe_skate, foot_skate

    walk = generate_walker(2, duration_s=2.0)
    gliding = walk.copy(root_positions=walk.root_positions + np.outer(walk.times, [0.0, 0.0, 3.0]))  # never still
    skate = foot_skate(gliding)
    assert skate == {"max_m": None, "mean_m": None, "contacts": 0}
    assert describe_skate(skate) == "no contact found"
    planted = foot_skate(walk)
    assert planted["contacts"] >= 4 and planted["max_m"] < 0.02
    assert describe_skate(planted).endswith(f"(largest of {planted['contacts']} contacts)")
