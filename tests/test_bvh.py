"""BVH reader/writer on the real recordings in ../shared/data and on hand-written edge cases."""

from __future__ import annotations

import re
from pathlib import Path

import bvhio
import numpy as np
import pytest
from conftest import SHARED_DATA
from scipy.spatial.transform import Rotation

from motion.cycles import find_cycles
from motion.errors import GaitwebError, MotionFormatError
from motion.formats import UNIT_SCALES
from motion.formats.bvh import (
    change_up_axis,
    detect_units,
    find_glitch_frames,
    format_bvh,
    parse_bvh,
    read_bvh,
    write_bvh,
)
from motion.names import canonical_name
from motion.walker import generate_walker

REAL_BVH = sorted(p for folder in ("mocap", "edge") for p in (SHARED_DATA / folder).rglob("*.bvh"))
CMU_MB = "mocap/cmu_mb_bvh_01-09"


def _rel(path: Path) -> str:
    return str(path.relative_to(SHARED_DATA))


def _bvhio_positions(path: Path, frames: np.ndarray) -> tuple[list[str], np.ndarray]:
    """World joint positions (frames, joints, 3) in file units from bvhio, an independent reader."""
    root = bvhio.readAsHierarchy(str(path))
    joints = [j for j, _, _ in root.layout()]
    out = np.empty((len(frames), len(joints), 3))
    for k, frame in enumerate(frames):
        root.loadPose(int(frame))
        out[k] = [tuple(j.PositionWorld) for j in joints]
    return [j.Name for j in joints], out


def _with_frames(path: Path, frames: np.ndarray, folder: Path) -> Path:
    """A copy of the BVH holding only the given frame rows (bvhio poses each frame on its own, and it
    reads long files slowly: 14 s for the 2,752 frames of 01_01)."""
    text = path.read_text()
    time_line = re.search(r"^\s*Frame\s+Time:.*$", text, re.MULTILINE)
    rows = [row for row in text[time_line.end():].splitlines() if row.strip()]
    header = re.sub(r"Frames:\s*\d+", f"Frames: {len(frames)}", text[:time_line.end()])
    out = folder / path.name
    out.write_text(header + "\n" + "\n".join(rows[i] for i in frames) + "\n")
    return out


def _rotation_matrices(motion) -> np.ndarray:
    return motion.global_rotation_matrices()


# ----------------------------------------------------------------- agreement with bvhio
@pytest.mark.parametrize("path", REAL_BVH, ids=_rel)
def test_world_positions_agree_with_bvhio(path: Path, shared_data: Path, tmp_path: Path) -> None:
    """Every real BVH: our FK equals bvhio's within 1e-5 m (bvhio computes in float32, in file units) on
    30 frames spread over the take (first and last included). Read in the file's own axes (``up="y"``), as
    bvhio reads it; Z-up files are turned on reading otherwise (test_z_up_files_are_turned_to_y_up)."""
    motion = read_bvh(path, trim_glitches=False, up="y")
    frames = np.unique(np.linspace(0, motion.n_frames - 1, 30).astype(int))
    names, reference = _bvhio_positions(_with_frames(path, frames, tmp_path), np.arange(len(frames)))
    assert names == motion.skeleton.names
    ours = motion.world_positions()[frames]
    assert np.abs(reference * motion.meta["unit_scale"] - ours).max() < 1e-5


@pytest.mark.parametrize("path", REAL_BVH, ids=_rel)
def test_write_read_round_trip_real_files(path: Path, shared_data: Path) -> None:
    """write → read reproduces world positions and world rotations to 1e-6 on every real file."""
    motion = read_bvh(path, trim_glitches=False)
    again = parse_bvh(format_bvh(motion), units="m", trim_glitches=False)
    order = [again.skeleton.names.index(n) for n in motion.skeleton.names]
    assert again.n_frames == motion.n_frames and again.fps == pytest.approx(motion.fps, rel=1e-12)
    assert np.abs(again.world_positions()[:, order] - motion.world_positions()).max() < 1e-6
    assert np.abs(_rotation_matrices(again)[:, order] - _rotation_matrices(motion)).max() < 1e-6
    for j, site in motion.skeleton.end_sites.items():
        np.testing.assert_allclose(again.skeleton.end_sites[order[j]], site, atol=1e-9)


# -------------------------------------------------------------------------- units
@pytest.mark.parametrize(("rel", "unit"), [
    (f"{CMU_MB}/02_01.bvh", "cmu"),
    ("mocap/cmu_bvh_misc/cmu_12_01_walk.bvh", "cmu"),
    ("mocap/cmu_bvh_misc/16_15.bvh", "cm"),            # IMUSim's conversion, documented as centimetres
    ("mocap/bandai_namco/dataset-1_walk_normal_001.bvh", "cm"),
    ("edge/imusim/walk.bvh", "cm"),                    # lower body only: leg length still decides
])
def test_units_detected_on_real_files(rel: str, unit: str, shared_data: Path) -> None:
    motion = read_bvh(shared_data / rel)
    assert motion.meta["units"] == unit
    assert motion.meta["unit_scale"] == UNIT_SCALES[unit]


@pytest.mark.parametrize("path", REAL_BVH, ids=_rel)
def test_detected_units_give_human_leg_lengths(path: Path, shared_data: Path) -> None:
    """Whatever unit is chosen, a body ends up human-sized: leg 0.6–1.1 m, or (no canonical legs)
    a standing height of 1–2.2 m."""
    motion = read_bvh(path)
    if motion.skeleton.has("left_hip", "left_ankle"):
        assert 0.6 < motion.skeleton.leg_length() < 1.1
    elif motion.skeleton.n_joints >= 10:
        assert 1.0 < np.ptp(motion.world_positions()[:, :, 1], axis=1).mean() < 2.2
    else:
        pytest.skip("synthetic fixture of a few joints, not a body")


@pytest.mark.parametrize("unit", sorted(UNIT_SCALES))
def test_units_detected_after_rescaling_a_real_skeleton(unit: str, shared_data: Path) -> None:
    """The CMU 02_01 take written in m, cm, mm, inch and CMU units is detected as such and reads back the
    same metres."""
    motion = read_bvh(shared_data / CMU_MB / "02_01.bvh")
    factor = 1.0 / UNIT_SCALES[unit]
    scaled = motion.copy(skeleton=motion.skeleton.scaled(factor), root_positions=motion.root_positions * factor)
    again = parse_bvh(format_bvh(scaled))
    assert again.meta["units"] == unit
    assert np.abs(again.world_positions() - motion.world_positions()).max() < 1e-6


def test_units_override(shared_data: Path) -> None:
    auto = read_bvh(shared_data / CMU_MB / "02_01.bvh")
    forced = read_bvh(shared_data / CMU_MB / "02_01.bvh", units="cm")
    assert forced.meta["units"] == "cm"
    np.testing.assert_allclose(forced.world_positions() / 0.01, auto.world_positions() / UNIT_SCALES["cmu"],
                               atol=1e-9)
    with pytest.raises(MotionFormatError, match="unknown units"):
        read_bvh(shared_data / CMU_MB / "02_01.bvh", units="furlong")


def test_detect_units_thresholds() -> None:
    """Leg lengths on either side of the documented thresholds pick the neighbouring units."""
    from motion.skeleton import Skeleton

    def legs(length: float) -> Skeleton:
        half = length / 2
        return Skeleton(["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot"], [-1, 0, 1, 2],
                        [[0, 0, 0], [1, 0, 0], [0, -half, 0], [0, -half, 0]])

    cases = [(3.5, "m"), (3.7, "cmu"), (22, "cmu"), (23, "inch"), (52, "inch"), (54, "cm"), (260, "cm"),
             (280, "mm")]
    assert [detect_units(legs(length))[0] for length, _ in cases] == [u for _, u in cases]


# ------------------------------------------------------------------------ glitches
def test_cmu_tpose_first_frame_is_trimmed(shared_data: Path) -> None:
    path = shared_data / CMU_MB / "02_01.bvh"
    declared = int(re.search(r"Frames:\s*(\d+)", path.read_text()).group(1))
    trimmed = read_bvh(path)
    kept = read_bvh(path, trim_glitches=False)
    assert kept.n_frames == declared and trimmed.n_frames == declared - 1
    assert trimmed.meta["trimmed_frames"] == [0]
    assert any("#1 (T-pose reference)" in w for w in trimmed.warnings)
    assert any("kept" in w and "#1" in w for w in kept.warnings)
    np.testing.assert_array_equal(trimmed.rotations, kept.rotations[1:])
    # the reference frame really is a T-pose: almost every joint at identity
    identity = np.isclose(np.abs(kept.rotations[0, :, 3]), 1.0)
    assert identity.mean() > 0.7 and np.isclose(np.abs(kept.rotations[5, :, 3]), 1.0).mean() < 0.5


def _zero_row(path: Path, row: int) -> str:
    """The file's text with frame row ``row`` (0-based) replaced by zeros — the 07_12 glitch."""
    text = path.read_text()
    head, data = text.split("Frame Time:", 1)
    time_line, *rows = data.split("\n")
    rows[row] = " ".join(["0"] * len(rows[row].split()))
    return head + "Frame Time:" + "\n".join([time_line, *rows])


def test_all_zero_second_frame_is_trimmed_like_07_12(shared_data: Path) -> None:
    """07_12.bvh (T-pose frame 1, all-zero frame 2) is not staged; the same glitch is made on 07_01."""
    path = shared_data / CMU_MB / "07_01.bvh"
    original = read_bvh(path, trim_glitches=False)
    motion = parse_bvh(_zero_row(path, 1), path=path)
    assert motion.meta["trimmed_frames"] == [0, 1]
    assert motion.n_frames == original.n_frames - 2
    assert "#1 (T-pose reference), #2 (all-zero)" in motion.warnings[0]
    np.testing.assert_allclose(motion.world_positions(), original.world_positions()[2:])


def test_interior_zero_frame_is_bridged(shared_data: Path) -> None:
    path = shared_data / CMU_MB / "07_01.bvh"
    original = read_bvh(path)
    motion = parse_bvh(_zero_row(path, 100), path=path)
    assert motion.n_frames == original.n_frames  # only the T-pose frame is cut
    assert any("#101 (all-zero) replaced by interpolation" in w for w in motion.warnings)
    k = 99  # frame 100 of the file is index 99 once the T-pose frame is trimmed
    root = motion.root_positions
    np.testing.assert_allclose(root[k], (root[k - 1] + root[k + 1]) / 2)
    # a bridged frame is close to the true one (120 Hz: neighbours barely differ)
    assert np.abs(motion.world_positions()[k] - original.world_positions()[k]).max() < 0.01
    kept = parse_bvh(_zero_row(path, 100), path=path, trim_glitches=False)
    assert np.all(kept.root_positions[100] == 0)


@pytest.mark.parametrize("rel", ["edge/fairmotion/pfnn_hierarchy.bvh", "edge/deep-motion-editing/rest.bvh",
                                 "mocap/bandai_namco/dataset-1_walk_normal_001.bvh", "mocap/cmu_bvh_misc/16_15.bvh"])
def test_static_or_clean_files_have_no_glitches(rel: str, shared_data: Path) -> None:
    """Static templates and rest poses (every frame alike) and takes without a reference frame: no trimming."""
    motion = read_bvh(shared_data / rel)
    assert motion.meta["trimmed_frames"] == [] and not motion.warnings


def test_find_glitch_frames_on_raw_rows() -> None:
    rotation_columns = np.arange(3, 9)  # a 6-channel root (positions first) and a 3-channel joint
    rows = np.random.default_rng(0).normal(size=(6, 9)) + 1
    rows[0, 3:] = 0          # T-pose: positions set, rotations zero
    rows[3] = 0              # all-zero
    assert find_glitch_frames(rows, rotation_columns) == {0: "T-pose reference", 3: "all-zero"}
    rows[2, 4:] = 0          # 5 of 6 rotations zero (83 %): also a reference frame
    assert find_glitch_frames(rows, rotation_columns) == {0: "T-pose reference", 2: "T-pose reference",
                                                          3: "all-zero"}
    assert find_glitch_frames(np.zeros((4, 9)), rotation_columns) == {}  # every frame alike: none


# -------------------------------------------------------------------- layout variants
def _fk_reference(text: str, tmp_path: Path, scale: float) -> np.ndarray:
    path = tmp_path / "variant.bvh"
    path.write_text(text.replace("\r", ""))  # bvhio reads with universal newlines anyway
    motion_rows = int(re.search(r"Frames:\s*(\d+)", text).group(1))
    return _bvhio_positions(path, np.arange(motion_rows))[1] * scale


VARIANT = """HIERARCHY
ROOT mixamorig:Hips
{
\tOFFSET 0 90 0
\tCHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition
\tJOINT mixamorig:Spine
\t{
\t\tOFFSET 0 1.0e1 0
\t\tCHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
\t\tJOINT mixamorig:LeftUpLeg
\t\t{
\t\t\tOFFSET 10 -40 0
\t\t\tCHANNELS 3 Xrotation Zrotation Yrotation
\t\t\tJOINT mixamorig:LeftLeg
\t\t\t{
\t\t\t\tOFFSET 0 -45 0
\t\t\t\tCHANNELS 3 Yrotation Zrotation Xrotation
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 0 -40 5
\t\t\t\t}
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: .0083333
10 20 30 1.5 91 -2 0.5 10.5 0.25 5 -6 7 12 -3 4 30 1e1 -5
-10 25 35 1.6 90.5 -2.1 0.4 10.2 0.2 6 -7 8 14 -2 3 35 1.2E1 -4
15 -20 40 1.7 90 -2.2 0.3 9.9 0.1 7 -8 9 16 -1 2 40 14 -3
"""


def _messy(text: str) -> str:
    """The same file with CRLF/CR/LF mixed, spaces for tabs, blank lines and trailing spaces."""
    lines = text.split("\n")
    out = []
    for i, line in enumerate(lines):
        line = line.replace("\t", "  " if i % 2 else "\t ")
        out.append(line + ("   " if i % 3 == 0 else "") + ("\r\n" if i % 2 else "\r" if i % 5 == 0 else "\n"))
        if i % 4 == 1:
            out.append("\n")
    return "".join(out)


@pytest.mark.parametrize("messy", [False, True])
def test_layout_variants_match_bvhio(messy: bool, tmp_path: Path) -> None:
    """Rotations before positions, 6 channels on a non-root joint, per-joint orders, colons in names,
    scientific notation, .0083333, mixed line ends, blank lines, tabs/spaces."""
    text = _messy(VARIANT) if messy else VARIANT
    motion = parse_bvh(text, units="cm")
    assert motion.skeleton.names[0] == "mixamorig:Hips"
    assert motion.skeleton.canonical["pelvis"] == 0 and motion.skeleton.canonical["left_knee"] == 3
    assert motion.fps == pytest.approx(1 / 0.0083333)
    assert motion.local_translations is not None
    np.testing.assert_allclose(motion.local_translations[1, 1], [0.004, 0.102, 0.002])
    np.testing.assert_allclose(motion.root_positions[0], [0.015, 0.91, -0.02])
    assert motion.meta["rotation_orders"] == ["ZXY", "YXZ", "XZY", "YZX"]
    np.testing.assert_allclose(motion.skeleton.end_sites[3], [0, -0.40, 0.05])
    assert np.abs(motion.world_positions() - _fk_reference(VARIANT, tmp_path, 0.01)).max() < 1e-6
    expected = Rotation.from_euler("ZXY", [10, 20, 30], degrees=True).as_matrix()
    np.testing.assert_allclose(motion.global_rotation_matrices()[0, 0], expected, atol=1e-12)


def test_names_with_spaces_and_partial_channels() -> None:
    text = """HIERARCHY
ROOT Root Bone
{
  OFFSET 0 0 0
  CHANNELS 4 Yposition Zrotation Xrotation Yrotation
  JOINT Left Knee
  {
    OFFSET 0 -0.5 0
    CHANNELS 1 Xrotation
    End Site
    {
      OFFSET 0 -0.4 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1.0 0 0 0 90
0.9 0 0 0 -90
"""
    motion = parse_bvh(text, units="m")
    assert motion.skeleton.names == ["Root Bone", "Left Knee"]
    np.testing.assert_allclose(motion.root_positions, [[0, 1.0, 0], [0, 0.9, 0]])
    np.testing.assert_allclose(motion.end_site_positions()[1], [[0, 0.5, -0.4], [0, 0.4, 0.4]], atol=1e-12)


def test_writer_uses_zyx_without_source_orders_and_nests_breadth_first_skeletons() -> None:
    from motion import Motion, Skeleton

    sk = Skeleton(["root", "a", "b", "a1", "b1"], [-1, 0, 0, 1, 2],
                  [[0, 1, 0], [0.2, 0, 0], [-0.2, 0, 0], [0, -0.5, 0], [0, -0.5, 0]])
    rot = Rotation.random(6 * 5, random_state=1).as_quat().reshape(6, 5, 4)
    motion = Motion(sk, 30.0, rotations=rot, root_positions=np.arange(18.0).reshape(6, 3) / 10)
    text = format_bvh(motion)
    assert "CHANNELS 3 Zrotation Yrotation Xrotation" in text
    again = parse_bvh(text, units="m")
    assert again.skeleton.names == ["root", "a", "a1", "b", "b1"]
    order = [again.skeleton.names.index(n) for n in sk.names]
    assert np.abs(again.world_positions()[:, order] - motion.world_positions()).max() < 1e-7


def test_writer_prints_repeated_poses_as_each_frame_alone() -> None:
    """Tiled poses (one with a −0.0 where its twin has 0.0, a joint with moving offsets) are printed once and
    reused: every row is the row the frame gets written on its own."""
    from motion import Motion, Skeleton

    sk = Skeleton(["root", "a", "b"], [-1, 0, 1], [[0, 1, 0], [0.2, 0, 0], [0, -0.5, 0]])
    rot = np.tile(Rotation.random(4 * 3, random_state=2).as_quat().reshape(4, 3, 4), (3, 1, 1))
    root = np.arange(36.0).reshape(12, 3) / 10
    offsets = np.tile(sk.offsets, (12, 1, 1))
    offsets[:, 2, 1] = np.tile([-0.4, -0.45, -0.3, -0.35], 3)
    offsets[5, 2, 0] = -0.0  # frame 1's twin, printed "-0"
    motion = Motion(sk, 30.0, rotations=rot, root_positions=root, local_translations=offsets)
    rows = format_bvh(motion).splitlines()[-12:]
    assert rows == [format_bvh(motion[k:k + 1]).splitlines()[-1] for k in range(12)]
    assert rows[1].split()[3:] != rows[5].split()[3:] and rows[2].split()[3:] == rows[6].split()[3:]


# ---------------------------------------------------------------------- malformed
GOOD = VARIANT


@pytest.mark.parametrize(("mutate", "message", "line"), [
    (lambda t: "", "empty file", None),
    (lambda t: "   \n\n", "empty file", None),
    (lambda t: t[: t.index("MOTION")], "no MOTION", None),
    (lambda t: t.replace("HIERARCHY", "HIERARCHX"), "HIERARCHY", 1),
    (lambda t: t.replace("Frames: 3", "Frames: three"), "Frames must be a positive integer", 27),
    (lambda t: t.replace("Frames: 3", "Frames: 0"), "Frames must be a positive integer", 27),
    (lambda t: t.replace("Frames: 3", "Frames: 5"), "5 declared but 3 frame rows", None),
    (lambda t: t.replace("Frame Time: .0083333", "Frame Time: -1"), "Frame Time must be a positive", 28),
    (lambda t: t.replace("Frame Time: .0083333", "Frame Tim: 0.1"), "Frame Time", 28),
    (lambda t: t.replace("-10 25 35", "-10 25"), "has 17 numbers", 30),
    (lambda t: t.replace("-10 25 35", "-10 25 35 4"), "has 19 numbers", 30),
    (lambda t: t.replace("15 -20 40", "15 abc 40"), "not a number: 'abc'", 31),
    (lambda t: t.replace("15 -20 40", "15 nan 40"), "NaN or infinite", 31),
    (lambda t: t.replace("-10 25 35", "-10 inf 35"), "NaN or infinite", 30),
    (lambda t: t[:-30], "has 8 numbers", 31),
    (lambda t: t.replace("CHANNELS 3 Xrotation Zrotation Yrotation", "CHANNELS 4 Xrotation Zrotation Yrotation"),
     "expected 4 channel names", 13),
    (lambda t: t.replace("CHANNELS 3 Xrotation Zrotation Yrotation", "CHANNELS 2 Xrotation Zrotation Yrotation"),
     "lists more than 2", 13),
    (lambda t: t.replace("CHANNELS 3 Xrotation Zrotation Yrotation", "CHANNELS 3 Xrotation Zrotation Wrotation"),
     "got 'Wrotation'", 13),
    (lambda t: t.replace("CHANNELS 3 Yrotation Zrotation Xrotation", "CHANNELS 3 Yrotation Yrotation Xrotation"),
     "repeats a channel", 17),
    (lambda t: t.replace("OFFSET 0 -45 0", "OFFSET 0 -45"), "OFFSET needs 3 numbers", 16),
    (lambda t: t.replace("OFFSET 10 -40 0", "OFFSET 10 x 0"), "got 'x'", 12),
    (lambda t: t.replace("OFFSET 10 -40 0", "OFFSET 10 nan 0"), "not finite", 12),
    (lambda t: t.replace("\t\t}\n\t}\n}\nMOTION", "\t\t}\n\t}\nMOTION"), "unbalanced braces", 25),
    (lambda t: t.replace("\t}\n}\nMOTION", "\t}\n}\n}\nMOTION"), "unexpected '}'", 26),
    (lambda t: t.replace("JOINT mixamorig:LeftLeg\n\t\t\t{", "JOINT mixamorig:LeftLeg"), "expected '{'", 14),
    (lambda t: t.replace("mixamorig:LeftLeg", "mixamorig:Spine"), "duplicate joint names", None),
    (lambda t: t.replace("ROOT mixamorig:Hips", "JOINT mixamorig:Hips"), "JOINT outside", 2),
    (lambda t: t.replace("\t\t\t\tEnd Site", "\t\t\t\tEnd Sight"), "expected 'End Site'", 18),
    (lambda t: t + "\x07\x08 garbage", "3 declared but 4 frame rows", 32),
])
def test_malformed_input_raises_format_error_naming_file_and_line(mutate, message, line) -> None:
    assert parse_bvh(GOOD, path="good.bvh").n_frames == 3
    text = mutate(GOOD)
    with pytest.raises(MotionFormatError) as info:
        parse_bvh(text, path="bad.bvh")
    err = info.value
    assert message in str(err)
    assert err.path == "bad.bvh" and str(err).startswith("bad.bvh:")
    if line is not None:
        assert err.line == line, str(err)
    assert "\n" not in str(err)


def test_binary_and_missing_files(tmp_path: Path) -> None:
    junk = tmp_path / "junk.bvh"
    junk.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(MotionFormatError, match="junk.bvh: binary content"):
        read_bvh(junk)
    latin = tmp_path / "latin.bvh"
    latin.write_bytes(b"\xff\xfe\xfa junk \xe9")
    with pytest.raises(MotionFormatError, match="latin.bvh"):
        read_bvh(latin)
    with pytest.raises(MotionFormatError, match="cannot read"):
        read_bvh(tmp_path / "absent.bvh")


def test_z_up_files_are_turned_to_y_up(shared_data: Path) -> None:
    """pybvh's example stands along +Z: it is turned to Y up on reading (a change of basis: world positions
    are the file's turned by one rotation, the rest pose stands up too), with a warning; ``up="y"`` keeps the
    file's axes; CMU files stand along +Y and are left alone."""
    path = shared_data / "edge/pybvh/bvh_example.bvh"
    raw, turned = read_bvh(path, up="y"), read_bvh(path)
    assert raw.meta["up_axis"] == "+y" and turned.meta["source_up_axis"] == "+z"
    assert any("stands along +z" in w and "turned to Y up" in w for w in turned.warnings)
    sk = turned.skeleton
    rest = sk.rest_positions()
    assert rest[sk.canonical["head"], 1] - rest[sk.canonical["pelvis"], 1] > 0.3  # the rest pose stands up
    x, y, z = raw.world_positions().transpose(2, 0, 1)
    assert np.allclose(turned.world_positions(), np.stack([x, z, -y], axis=-1), atol=1e-9)  # -90° about X
    assert read_bvh(path, up="z").meta["source_up_axis"] == "+z"
    cmu = read_bvh(shared_data / CMU_MB / "02_01.bvh")
    assert cmu.meta["up_axis"] == "+y" and "source_up_axis" not in cmu.meta


def test_z_up_walk_yields_cycles_once_turned(tmp_path: Path) -> None:
    """A Z-up export of a walk (the walker written with Y and Z swapped) is turned and its cycles found."""
    walker = generate_walker(4, duration_s=4.0)
    z_up = change_up_axis(walker, "-z")  # turns -Z to +Y: +Y (the walker's up) goes to +Z
    path = tmp_path / "z_up.bvh"
    write_bvh(z_up, path)
    back = read_bvh(path)
    assert back.meta["source_up_axis"] == "+z"
    assert np.allclose(back.world_positions(), walker.world_positions(), atol=1e-6)
    assert len(find_cycles(back).cycles) >= 3
    with pytest.raises(GaitwebError, match="up axis must be one of"):
        read_bvh(path, up="w")


def test_more_frame_rows_than_declared_are_kept_with_a_warning(tmp_path: Path) -> None:
    text = VARIANT.replace("Frames: 3", "Frames: 2")
    motion = parse_bvh(text, units="cm")
    assert motion.n_frames == 3
    assert any("Frames: 2 declared but 3 complete frame rows found; all kept" in w for w in motion.warnings)


def test_a_joint_named_end_is_a_joint(tmp_path: Path) -> None:
    """Only ``End Site`` opens an end site: ``JOINT End`` is an ordinary joint (seen in real exports)."""
    text = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT End
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0 0 0 0
0 91 0 0 0 0 10 0 0
"""
    motion = parse_bvh(text, units="cm")
    assert motion.skeleton.names == ["Hips", "End"] and 1 in motion.skeleton.end_sites
    assert motion.n_frames == 2


def test_a_short_synthetic_file_keeps_its_rest_pose_frame() -> None:
    """A 3-frame file whose first frame is the rest pose (rotations zero) keeps it: too short a take to call
    that frame a glitch (the old rule trimmed it)."""
    rest_row = "0 0 0 1.5 91 -2 0.5 10.5 0.25 0 0 0 0 0 0 0 0 0"
    text = VARIANT.replace("10 20 30 1.5 91 -2 0.5 10.5 0.25 5 -6 7 12 -3 4 30 1e1 -5", rest_row)
    motion = parse_bvh(text, units="cm")
    assert motion.n_frames == 3 and motion.meta["trimmed_frames"] == []


@pytest.mark.parametrize("fps,plausible", [(1.0, False), (24.0, True), (120.0, True), (1000.0, False)])
def test_implausible_frame_rates_are_reported(fps: float, plausible: bool) -> None:
    text = VARIANT.replace("Frame Time: .0083333", f"Frame Time: {1 / fps:.10f}")
    warned = any("implausible for motion capture" in w for w in parse_bvh(text, units="cm").warnings)
    assert warned is not plausible


@pytest.mark.parametrize("exporter,names", [
    ("MotionBuilder", ["Character1_Hips", "Character1_LeftUpLeg", "Character1_LeftLeg", "Character1_LeftFoot"]),
    ("Mixamo", ["mixamorig:Hips", "mixamorig:LeftUpLeg", "mixamorig:LeftLeg", "mixamorig:LeftFoot"]),
    ("Mixamo underscore", ["mixamorig_Hips", "mixamorig_LeftUpLeg", "mixamorig_LeftLeg", "mixamorig_LeftFoot"]),
    ("3ds Max biped", ["Bip01 Pelvis", "Bip01 L Thigh", "Bip01 L Calf", "Bip01 L Foot"]),
    ("Blender", ["Armature|Hips", "Armature|LeftUpLeg", "Armature|LeftLeg", "Armature|LeftFoot"]),
])
def test_exporter_namespace_prefixes_are_mapped(exporter: str, names: list[str]) -> None:
    assert [canonical_name(n) for n in names] == ["pelvis", "left_hip", "left_knee", "left_ankle"], exporter


CMU_CONVERSIONS = sorted((SHARED_DATA / CMU_MB).glob("*.bvh")) + [
    SHARED_DATA / "mocap/cmu_bvh_misc/cmu_12_01_walk.bvh", SHARED_DATA / "edge/fairmotion/01_01.bvh"]


@pytest.mark.parametrize("path", CMU_CONVERSIONS, ids=_rel)
def test_cgspeed_files_lose_only_their_reference_frame(path: Path, shared_data: Path) -> None:
    """Every cgspeed conversion starts with the T-pose frame and has no other glitch."""
    motion = read_bvh(path)
    assert motion.meta["trimmed_frames"] == [0] and motion.meta["glitch_frames"] == [0]
    assert motion.warnings == ["trimmed glitch frames (frames count from 1): #1 (T-pose reference)"]


def test_byte_order_mark_and_latin1_names(tmp_path: Path) -> None:
    bom = tmp_path / "bom.bvh"
    bom.write_bytes(b"\xef\xbb\xbf" + VARIANT.encode())
    assert read_bvh(bom, units="cm").skeleton.names[0] == "mixamorig:Hips"
    latin = tmp_path / "latin.bvh"
    latin.write_bytes(VARIANT.replace("mixamorig:Spine", "H\xfcfte").encode("latin-1"))
    assert read_bvh(latin, units="cm").skeleton.names[1] == "H\u00fcfte"
