"""ASF/AMC reader on the real CMU files, and the cross-check against BVH conversions of the same takes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA

from motion.errors import MotionFormatError
from motion.formats import INCH
from motion.formats.asfamc import AsfSkeleton, parse_amc, parse_asf, read_amc, read_asf
from motion.formats.bvh import read_bvh

S16 = "mocap/cmu_asfamc/S16"
FAIRMOTION = "edge/fairmotion"
#: every AMC staged, with its ASF and its frame count from SOURCES.md
REAL_AMC = [(f"{S16}/16_15.amc", f"{S16}/16.asf", 471), (f"{S16}/origin1.amc", f"{S16}/16.asf", 510),
            (f"{FAIRMOTION}/01_01.amc", f"{FAIRMOTION}/01.asf", 2751),
            (f"{FAIRMOTION}/11_01.amc", f"{FAIRMOTION}/11.asf", 597)]
LOWER_BODY = ["pelvis", "left_hip", "left_knee", "left_ankle", "left_toe",
              "right_hip", "right_knee", "right_ankle", "right_toe"]


def test_read_asf_skeleton(shared_data: Path) -> None:
    sk = read_asf(shared_data / S16 / "16.asf")
    assert isinstance(sk, AsfSkeleton)
    assert sk.n_joints == 31 and sk.names[0] == "root"  # root + 30 bones
    assert sk.length_scale == pytest.approx(INCH / 0.45) and sk.angle_scale == pytest.approx(np.pi / 180)
    assert sk.dofs[0] == ["tx", "ty", "tz", "rx", "ry", "rz"]
    assert sk.dofs[sk.index("ltibia")] == ["rx"] and sk.dofs[sk.index("lfoot")] == ["rx", "rz"]
    assert sk.dofs[sk.index("lhipjoint")] == []
    # ltibia sits at the end of lfemur: direction (0.34202, -0.939693, 0) × length 7.03469 units
    np.testing.assert_allclose(sk.offsets[sk.index("ltibia")],
                               np.array([0.34202, -0.939693, 0]) * 7.03469 * INCH / 0.45, rtol=1e-6)
    # lfemur's axis is "0 0 20 XYZ"
    np.testing.assert_allclose(sk.axes[sk.index("lfemur")].as_euler("xyz", degrees=True), [0, 0, 20], atol=1e-9)
    assert sk.canonical["left_knee"] == sk.index("ltibia") and sk.canonical["pelvis"] == 0
    assert set(sk.end_sites) == {sk.index(n) for n in ("ltoes", "rtoes", "head", "lfingers", "lthumb",
                                                        "rfingers", "rthumb")}
    assert 0.75 < sk.leg_length() < 1.0


@pytest.mark.parametrize(("amc", "asf", "frames"), REAL_AMC, ids=[a for a, _, _ in REAL_AMC])
def test_every_real_amc_parses(amc: str, asf: str, frames: int, shared_data: Path) -> None:
    motion = read_amc(shared_data / amc, shared_data / asf)
    assert motion.n_frames == frames and motion.fps == 120.0 and motion.format == "amc"
    assert motion.warnings == ["AMC stores no frame rate: assumed 120 Hz (CMU's capture rate)"]
    assert read_amc(shared_data / amc, shared_data / asf, fps=60).fps == 60 and not read_amc(
        shared_data / amc, shared_data / asf, fps=60).warnings
    assert motion.meta["units"] == "cmu"
    pos = motion.world_positions()
    assert np.isfinite(pos).all()
    # a person: head above the ankles by a standing height, feet near a common floor
    head, ankle = motion.joint("head"), motion.joint("left_ankle")
    assert 1.2 < np.median(head[:, 1] - ankle[:, 1]) < 1.9


def test_first_amc_frame_by_hand(shared_data: Path) -> None:
    """Root translation and the L = C·M·C⁻¹ rule checked on frame 1 of 16_15 for the left femur."""
    from scipy.spatial.transform import Rotation

    motion = read_amc(shared_data / S16 / "16_15.amc", shared_data / S16 / "16.asf")
    unit = INCH / 0.45
    np.testing.assert_allclose(motion.root_positions[0], np.array([1.22935, 17.2598, -26.9208]) * unit)
    c = Rotation.from_euler("xyz", [0, 0, 20], degrees=True)
    m = Rotation.from_euler("xyz", [-28.6707, -0.503906, -17.9786], degrees=True)
    j = motion.skeleton.index("lfemur")
    expected = (c * m * c.inv()).as_matrix()
    np.testing.assert_allclose(Rotation.from_quat(motion.rotations[0, j]).as_matrix(), expected, atol=1e-12)


# --------------------------------------------------------------------- cross-check
def _fit_scale_offset(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """Least-squares s, t with s·a + t ≈ b over all points (no rotation: both files are Y-up, same axes)."""
    a2, b2 = a.reshape(-1, 3), b.reshape(-1, 3)
    ac, bc = a2 - a2.mean(axis=0), b2 - b2.mean(axis=0)
    s = float((ac * bc).sum() / (ac * ac).sum())
    return s, b2.mean(axis=0) - s * a2.mean(axis=0)


def _common(amc, bvh, joints=None):
    names = [c for c in (joints or amc.skeleton.canonical) if c in amc.skeleton.canonical and c in bvh.skeleton.canonical]
    pa = amc.world_positions()[:, [amc.skeleton.canonical[c] for c in names]]
    pb = bvh.world_positions()[:, [bvh.skeleton.canonical[c] for c in names]]
    return names, pa, pb


def test_cmu_01_01_amc_matches_its_cgspeed_bvh(shared_data: Path) -> None:
    """fairmotion's 01_01: the BVH (cgspeed MotionBuilder release) has one extra T-pose frame, trimmed by
    the reader, then every frame matches. Lower body joints, matched by canonical name, agree to 1e-5 m
    after the fitted scale and offset (which come out as 1 and 0: both readers produce metres in the same
    axes; the residual is the BVH's 5-decimal rounding in 5.6 cm units). The MotionBuilder release rebuilds
    the upper body (clavicles start at the thorax's base, not its top), so its arms are the ASF's arms
    shifted by the thorax bone: checked separately as a constant offset of exactly that length."""
    amc = read_amc(shared_data / FAIRMOTION / "01_01.amc", shared_data / FAIRMOTION / "01.asf")
    bvh = read_bvh(shared_data / FAIRMOTION / "01_01.bvh")
    assert bvh.meta["trimmed_frames"] == [0] and bvh.n_frames == amc.n_frames
    names, pa, pb = _common(amc, bvh, LOWER_BODY)
    assert names == LOWER_BODY
    s, t = _fit_scale_offset(pa, pb)
    assert abs(s - 1) < 1e-5 and np.abs(t).max() < 1e-5
    assert np.linalg.norm(s * pa + t - pb, axis=-1).max() < 1e-5

    thorax = amc.skeleton.offsets[amc.skeleton.index("lowerneck")]  # the thorax bone (dir × length)
    for asf_name, bvh_name in (("lhumerus", "LeftArm"), ("rradius", "RightForeArm")):
        gap = np.linalg.norm(amc.joint(asf_name) - bvh.joint(bvh_name), axis=1)
        np.testing.assert_allclose(gap, np.linalg.norm(thorax), atol=1e-5)


def test_cmu_16_15_amc_matches_imusim_bvh(shared_data: Path) -> None:
    """S16 walk 16_15 vs IMUSim's AMC→BVH conversion (centimetres, ASF bone names): all 23 canonical
    joints. The scale and offset found are 1 and 0 (cm vs CMU units converted correctly). IMUSim builds
    its BVH by sampling a spline fitted to the AMC, so it is not exact: the pelvis and hips (the root's
    translation) agree to 0.3 mm, limbs to a few millimetres, with the largest errors at the spline's ends.
    Tolerances: median 3 mm, 95th percentile 1 cm over all joints and frames, root joints 0.3 mm."""
    amc = read_amc(shared_data / S16 / "16_15.amc", shared_data / S16 / "16.asf")
    bvh = read_bvh(shared_data / "mocap/cmu_bvh_misc/16_15.bvh")
    assert bvh.meta["units"] == "cm" and bvh.n_frames == amc.n_frames
    names, pa, pb = _common(amc, bvh)
    assert len(names) == 23
    s, t = _fit_scale_offset(pa, pb)
    assert abs(s - 1) < 1e-3 and np.abs(t).max() < 1e-3
    err = np.linalg.norm(s * pa + t - pb, axis=-1)
    assert np.median(err) < 0.003 and np.percentile(err, 95) < 0.01
    for c in ("pelvis", "left_hip", "right_hip", "spine"):
        assert err[:, names.index(c)].max() < 3e-4


# ------------------------------------------------------------------------ units
def _to_radians(asf_text: str, amc_text: str) -> tuple[str, str]:
    """The same skeleton and motion written with radians (ASF ``angle rad``, AMC ``:RADIANS``)."""
    def axis_line(m: re.Match) -> str:
        values = [str(np.radians(float(v))) for v in m.group(2).split()]
        return f"{m.group(1)}{' '.join(values)} {m.group(3)}"

    asf = re.sub(r"(\baxis\s+)(\S+\s+\S+\s+\S+)\s+(XYZ)", axis_line, asf_text.replace("angle deg", "angle rad"))
    out = []
    for line in amc_text.replace(":DEGREES", ":RADIANS").splitlines():
        parts = line.split()
        if len(parts) > 1 and not line.startswith(("#", ":")):
            values = [float(v) for v in parts[1:]]
            first = 3 if parts[0] == "root" else 0
            values[first:] = np.radians(values[first:])
            line = " ".join([parts[0], *map(repr, map(float, values))])
        out.append(line)
    return asf, "\n".join(out)


def test_radian_files_read_the_same(shared_data: Path) -> None:
    asf_text = (shared_data / S16 / "16.asf").read_text()
    amc_text = (shared_data / S16 / "16_15.amc").read_text()
    asf_rad, amc_rad = _to_radians(asf_text, amc_text)
    degrees = parse_amc(amc_text, parse_asf(asf_text))
    radians = parse_amc(amc_rad, parse_asf(asf_rad))
    assert radians.meta["angle_unit"] == "rad"
    np.testing.assert_allclose(radians.world_positions(), degrees.world_positions(), atol=1e-9)


# --------------------------------------------------------------------- malformed
def _asf(shared_data: Path) -> str:
    return (shared_data / S16 / "16.asf").read_text()


def _amc(shared_data: Path) -> str:
    return (shared_data / S16 / "16_15.amc").read_text()


@pytest.mark.parametrize(("mutate", "message", "line"), [
    (lambda t: t.replace(":hierarchy", ":hierarchx"), "no :hierarchy", None),
    (lambda t: t.replace("length 7.03469", "length seven"), "length: expected a number", 29),
    (lambda t: t.replace("axis 0 0 20  XYZ", "axis 0 0 20  XYQ"), "permutation of XYZ", 30),
    (lambda t: t.replace("dof rx ry rz", "dof rx ry rq", 1), "unsupported or repeated dof", 31),
    (lambda t: t.replace("lfemur ltibia", "lfemur ltibiax"), "unknown bone 'ltibiax'", None),
    (lambda t: t.replace("  end\n  begin\n     id 2", "  begin\n     id 2", 1), "missing 'end'", None),
    (lambda t: t.replace("direction 0.34202 -0.939693 0  ", "direction 0.34202 inf 0", 1), "not finite", 28),
    (lambda t: t.replace("rtibia rfoot", "rtibia"), "not connected to the root in :hierarchy: rfoot, rtoes", None),
])
def test_malformed_asf(mutate, message: str, line: int | None, shared_data: Path) -> None:
    text = _asf(shared_data).replace("\r\n", "\n")
    parse_asf(text, "16.asf")  # the original parses
    with pytest.raises(MotionFormatError) as info:
        parse_asf(mutate(text), "16.asf")
    assert message in str(info.value) and str(info.value).startswith("16.asf")
    if line is not None:
        assert info.value.line == line, str(info.value)


@pytest.mark.parametrize(("mutate", "message", "line"), [
    (lambda t: t.replace("rtibia 18.8225\n", "rtibia 18.8225 3\n"), "'rtibia' needs 1 values, found 2", 27),
    (lambda t: t.replace("rtibia 18.8225\n", ""), "frame 1 does not list bone 'rtibia'", 4),
    (lambda t: t.replace("rtibia 18.8225\n", "rtibia 18.8225\nrtibia 18.8225\n"), "frame 1 does not list bone 'rtibia'", 4),
    (lambda t: t.replace("rtibia 18.8225\n", "rtibiax 18.8225\n"), "'rtibiax' is not in the ASF", 27),
    (lambda t: t.replace("rtibia 18.8225\n", "rtibia 18.8x25\n"), "not a number", 27),
    (lambda t: t.replace("rtibia 18.8225\n", "rtibia nan\n"), "NaN or infinite", 27),
    (lambda t: t.replace("\n1\nroot", "\nroot"), "expected a frame number", 4),
    (lambda t: t[:t.index("\n2\n") + 40], "bone 'root' needs 6 values, found 4", 35),
    (lambda t: "# nothing\n", "no frames", None),
])
def test_malformed_amc(mutate, message: str, line: int | None, shared_data: Path) -> None:
    skeleton = parse_asf(_asf(shared_data))
    text = _amc(shared_data).replace("\r\n", "\n")
    with pytest.raises(MotionFormatError) as info:
        parse_amc(mutate(text), skeleton, path="16_15.amc")
    assert message in str(info.value) and str(info.value).startswith("16_15.amc")
    if line is not None:
        assert info.value.line == line, str(info.value)


def test_amc_needs_asf_skeleton(shared_data: Path) -> None:
    from motion.errors import GaitwebError

    with pytest.raises(GaitwebError, match="read_asf"):
        parse_amc(_amc(shared_data), read_bvh(SHARED_DATA / "mocap/cmu_bvh_misc/16_15.bvh").skeleton)
