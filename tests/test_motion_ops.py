"""The motion core's one implementation of each operation: quaternion helpers (against scipy), two-bone leg
IK, foot contacts, ``motion.io.save`` by extension, read-only cached forward kinematics, file hashes."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion import MotionFormatError
from motion import quaternions as quat
from motion.atomic import file_sha256
from motion.contacts import contacts, flat_mask, rest_foot, stance_foot
from motion.ik import two_bone_ik
from motion.io import load, save
from motion.walker import GENDERS, WalkerParams, femininity, generate_walker


@pytest.fixture(scope="module")
def rotations() -> Rotation:
    return Rotation.random(200, random_state=3)


def test_quaternion_helpers_agree_with_scipy(rotations):
    a, b = rotations[:100], rotations[100:]
    q = quat.quat_multiply(a.as_quat(), b.as_quat())
    assert np.allclose(Rotation.from_quat(q).as_matrix(), (a * b).as_matrix(), atol=1e-12)
    assert np.allclose(quat.quat_to_matrix(a.as_quat()), a.as_matrix(), atol=1e-12)
    u, v = np.random.default_rng(1).normal(size=(2, 100, 3))
    assert np.allclose(quat.cross(u, v), np.cross(u, v), atol=1e-12)
    assert np.allclose(quat.quat_apply(a.as_quat(), v), a.apply(v), atol=1e-12)
    assert np.allclose(Rotation.from_quat(quat.quat_conjugate(a.as_quat())).as_matrix(), a.inv().as_matrix(), atol=1e-12)
    halfway = Rotation.from_quat(quat.nlerp(a.as_quat(), -b.as_quat(), 0.5))  # a sign flip is the same rotation
    assert np.allclose((halfway.inv() * a).magnitude(), (halfway.inv() * b).magnitude(), atol=1e-9)


def test_hemisphere_alignment_and_weighted_mean(rotations):
    q = rotations[:10].as_quat()
    flipped = q * np.where(np.arange(10) % 2, -1.0, 1.0)[:, None]
    aligned = quat.align_hemispheres(flipped)
    assert np.all(np.sum(aligned[1:] * aligned[:-1], axis=1) >= 0)
    near = (Rotation.from_rotvec([0.0, 0.2, 0.0]) * Rotation.from_rotvec(np.random.default_rng(0).normal(0, 0.1, (5, 3))))
    weights = np.array([0.4, 0.3, 0.1, 0.1, 0.1])
    signs = np.array([1.0, -1.0, 1.0, -1.0, 1.0])[:, None]
    mean = Rotation.from_quat(quat.average_quaternions(near.as_quat() * signs, weights))
    assert (mean.inv() * near.mean(weights=weights)).magnitude() < np.radians(0.5)


def test_two_bone_ik_reaches_reachable_targets_and_keeps_the_foot(rotations):
    walk = generate_walker(4, duration_s=1.0)
    leg = walk.skeleton.require("left_hip", "left_knee", "left_ankle")
    ankle = walk.world_positions()[:, leg[2]]
    targets = ankle + np.array([0.03, 0.05, -0.04])
    solved = walk.copy(rotations=two_bone_ik(walk, *leg, targets))
    assert np.abs(solved.world_positions()[:, leg[2]] - targets).max() < 1e-6
    foot = walk.global_rotation_matrices()[:, leg[2]]
    assert np.abs(solved.global_rotation_matrices()[:, leg[2]] - foot).max() < 1e-9
    far = walk.world_positions()[:, leg[0]] + np.array([0.0, -5.0, 0.0])  # out of reach: as near as the leg allows
    stretched = walk.copy(rotations=two_bone_ik(walk, *leg, far)).world_positions()
    reach = np.linalg.norm(stretched[:, leg[2]] - stretched[:, leg[0]], axis=1)
    assert np.allclose(reach, walk.skeleton.chain_length(leg[0], leg[2]), atol=1e-3)


def scipy_two_bone_ik(motion, hip: int, knee: int, ankle: int, targets: np.ndarray) -> np.ndarray:
    """The oracle: the straightforward form of the IK (scipy ``Rotation`` objects from the cached world
    matrices), which ``two_bone_ik`` replaced with quaternion arrays for speed."""
    sk = motion.skeleton
    pos, glob = motion.world_positions(), motion.global_rotation_matrices()
    a, b, c = pos[:, hip], pos[:, knee], pos[:, ankle]

    def unit(v):
        n = np.linalg.norm(v, axis=-1, keepdims=True)
        return v / np.maximum(n, 1e-12), n[..., 0]

    def angle(u, v):
        return np.arccos(np.clip(np.sum(u * v, axis=-1), -1.0, 1.0))

    (u_ab, l_ab), (u_cb, l_cb), (u_ac, _), (u_at, l_at) = unit(b - a), unit(b - c), unit(c - a), unit(targets - a)
    l_at = np.clip(l_at, 0.02, l_ab + l_cb - 1e-4)
    ac_ab_0, ba_bc_0, ac_at_0 = angle(u_ac, u_ab), angle(-u_ab, -u_cb), angle(u_ac, u_at)
    ac_ab_1 = np.arccos(np.clip((l_cb ** 2 - l_ab ** 2 - l_at ** 2) / (-2 * l_ab * l_at), -1, 1))
    ba_bc_1 = np.arccos(np.clip((l_at ** 2 - l_ab ** 2 - l_cb ** 2) / (-2 * l_ab * l_cb), -1, 1))
    axis0, n0 = unit(np.cross(u_ac, u_ab))
    axis0[n0 < 1e-6] = [-1.0, 0.0, 0.0]
    axis1, n1 = unit(np.cross(u_ac, u_at))
    axis1[n1 < 1e-12] = axis0[n1 < 1e-12]
    r0 = Rotation.from_rotvec(axis0 * (ac_ab_1 - ac_ab_0)[:, None])
    r1 = Rotation.from_rotvec(axis0 * (ba_bc_1 - ba_bc_0)[:, None])
    r2 = Rotation.from_rotvec(axis1 * ac_at_0[:, None])
    g_hip = r2 * r0 * Rotation.from_matrix(glob[:, hip])
    g_knee = r2 * r0 * r1 * Rotation.from_matrix(glob[:, knee])
    out = motion.rotations.copy()
    out[:, hip] = (Rotation.from_matrix(glob[:, sk.parents[hip]]).inv() * g_hip).as_quat()
    out[:, knee] = (g_hip.inv() * g_knee).as_quat()
    out[:, ankle] = (g_knee.inv() * Rotation.from_matrix(glob[:, ankle])).as_quat()
    return quat.normalize_quaternions(out)


def test_two_bone_ik_gives_what_the_scipy_form_gives():
    walk = generate_walker(11, duration_s=1.5)
    for side in ("left", "right"):
        leg = walk.skeleton.require(f"{side}_hip", f"{side}_knee", f"{side}_ankle")
        offsets = np.random.default_rng(2).normal(0.0, 0.05, (walk.n_frames, 3))
        targets = walk.world_positions()[:, leg[2]] + offsets
        ours, oracle = two_bone_ik(walk, *leg, targets), scipy_two_bone_ik(walk, *leg, targets)
        assert np.abs(np.abs(np.sum(ours * oracle, axis=-1)) - 1.0).max() < 1e-12  # same rotations (q ≡ −q)
        assert np.all(np.sum(ours * walk.rotations, axis=-1) >= 0)  # in the input's hemisphere
        moved = [walk.copy(rotations=r).world_positions() for r in (ours, oracle)]
        assert np.abs(moved[0] - moved[1]).max() < 1e-12
        assert np.abs(moved[0][:, leg[2]] - walk.world_positions()[:, leg[2]]).max() > 0.01  # it did move
    legs = np.array([walk.skeleton.require(f"{side}_hip", f"{side}_knee", f"{side}_ankle") for side in ("left", "right")])
    targets = walk.world_positions()[:, legs[:, 2]] + np.random.default_rng(3).normal(0.0, 0.05, (walk.n_frames, 2, 3))
    both = two_bone_ik(walk, *legs.T, targets)  # both legs in one call: each as the oracle solves it alone
    for k, leg in enumerate(legs):
        oracle = scipy_two_bone_ik(walk, *leg, targets[:, k])
        assert np.abs(np.abs(np.sum(both[:, leg] * oracle[:, leg], axis=-1)) - 1.0).max() < 1e-12


def test_contacts_and_the_flat_foot_of_a_walk():
    params = WalkerParams()
    walk = generate_walker(params, duration_s=4.0)
    found = contacts(walk)
    steps = 4.0 * params.cadence_steps_s
    toes = [c for c in found if c.point == "toe"]
    assert 0.6 * steps <= len(toes) <= 1.4 * steps + 2
    for side in ("left", "right"):
        standing = flat_mask(walk, side)
        assert 0.2 < standing.mean() < 0.7  # the walker stands on each foot for part of every cycle
        stance, rest = stance_foot(walk, side), rest_foot(walk.skeleton, side)
        assert abs(stance.pitch - rest.pitch) < np.radians(3) and abs(stance.ankle_height - rest.ankle_height) < 0.02


def test_save_dispatches_by_extension(tmp_path, shared_data):
    walk = generate_walker(1, duration_s=1.0)
    save(tmp_path / "walk.bvh", walk)
    assert np.abs(load(tmp_path / "walk.bvh").world_positions() - walk.world_positions()).max() < 1e-4
    kinect = load(shared_data / "kinect/andersson_kinectgait/Person001/1.txt")
    save(tmp_path / "capture.json", kinect)
    back = load(tmp_path / "capture.json")
    error = np.abs(back.positions - kinect.positions)  # the reader cleans again (a few frames move by mm)
    assert back.n_frames == kinect.n_frames and np.nanmedian(error) < 1e-4 and np.nanmax(error) < 0.01
    save(tmp_path / "capture.csv", walk)  # a rotational walk is written as its joint positions
    assert load(tmp_path / "capture.csv").n_frames == walk.n_frames
    with pytest.raises(MotionFormatError, match="only positions"):
        save(tmp_path / "capture.bvh", kinect)
    with pytest.raises(MotionFormatError, match="writable: .bvh"):
        save(tmp_path / "walk.amc", walk)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["capture.csv", "capture.json", "walk.bvh"]


def test_cached_world_positions_are_read_only():
    walk = generate_walker(2, duration_s=0.5)
    positions, rotations = walk.world_positions(), walk.global_rotation_matrices()
    with pytest.raises(ValueError, match="read-only"):
        positions[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        rotations[0, 0] = np.eye(3)
    moved = walk.copy(root_positions=walk.root_positions + [1.0, 0.0, 0.0])  # a copy recomputes its own
    assert np.allclose(moved.world_positions() - walk.world_positions(), [1.0, 0.0, 0.0])
    editable = walk.world_positions().copy()
    editable[0, 0, 0] = 5.0
    assert walk.world_positions()[0, 0, 0] != 5.0


def test_file_sha256_hashes_the_bytes(tmp_path):
    data = np.random.default_rng(1).bytes(3 << 20)  # more than one read block
    (tmp_path / "blob").write_bytes(data)
    assert file_sha256(tmp_path / "blob") == hashlib.sha256(data).hexdigest()


def test_one_gender_vocabulary():
    from renderer.avatar import AvatarAttributes, AvatarError

    assert GENDERS == ("female", "male", "neutral")
    assert [AvatarAttributes(gender=g).femininity for g in GENDERS] == [femininity(g) for g in GENDERS]
    with pytest.raises(AvatarError, match="female, male, neutral"):
        AvatarAttributes(gender="other")
    with pytest.raises(Exception, match="female, male, neutral"):
        WalkerParams(gender="other")


def test_contact_primitives_give_what_scipy_and_numpy_give():
    from scipy.ndimage import binary_closing

    from motion.contacts import close_short_gaps, horizontal_speed, low_height

    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 10, 200):
        mask = rng.random(n) < 0.6
        for reach in (1, 2, 6):
            expected = binary_closing(mask, structure=np.ones(2 * reach + 1), border_value=0) | mask
            assert np.array_equal(close_short_gaps(mask, reach), expected)
        columns = rng.random((n, 4)) < 0.6
        expected = np.column_stack([binary_closing(c, structure=np.ones(3), border_value=0) | c for c in columns.T])
        assert np.array_equal(close_short_gaps(columns), expected)
        heights = rng.normal(0.1, 0.05, (n, 3))
        heights[rng.random((n, 3)) < 0.1] = np.nan
        heights[:, 2] = np.nan
        for column in heights.T:
            expected = np.nanpercentile(column, 5) if not np.isnan(column).all() else np.nan
            assert np.isclose(low_height(column), expected, rtol=0, atol=1e-15, equal_nan=True)
        assert np.array_equal(low_height(heights), [low_height(column) for column in heights.T], equal_nan=True)
    points = rng.normal(size=(50, 4, 3))
    expected = np.linalg.norm(np.gradient(points[..., [0, 2]], axis=0), axis=-1) * 60.0
    assert np.abs(horizontal_speed(points, 60.0) - expected).max() < 1e-12
    assert horizontal_speed(points[:2], 60.0).shape == (2, 4)


def test_forward_kinematics_gives_what_the_joint_by_joint_matrix_chain_gives():
    from motion.motion import forward_kinematics

    walk = generate_walker(6, duration_s=1.0)
    rng = np.random.default_rng(4)
    shifted = walk.copy(local_translations=walk.skeleton.offsets + rng.normal(0, 0.01, (walk.n_frames,) + walk.skeleton.offsets.shape))
    for motion in (walk, shifted):
        local = Rotation.from_quat(motion.rotations.reshape(-1, 4)).as_matrix().reshape(motion.n_frames, -1, 3, 3)
        t = motion._translations()
        glob, pos = np.empty_like(local), np.empty_like(t)
        glob[:, 0], pos[:, 0] = local[:, 0], t[:, 0]
        for j in range(1, motion.skeleton.n_joints):  # the oracle: one joint at a time
            p = motion.skeleton.parents[j]
            glob[:, j] = glob[:, p] @ local[:, j]
            pos[:, j] = pos[:, p] + np.einsum("fab,fb->fa", glob[:, p], t[:, j])
        assert np.abs(motion.copy().world_positions() - pos).max() < 1e-12
        assert np.abs(motion.copy().global_rotation_matrices() - glob).max() < 1e-12
        quats, _ = forward_kinematics(motion.skeleton, motion.rotations, motion.root_positions, motion.local_translations)
        assert np.abs(Rotation.from_quat(quats.reshape(-1, 4)).as_matrix().reshape(glob.shape) - glob).max() < 1e-12


def test_a_reposed_motion_carries_its_kinematics_and_they_match_a_fresh_computation():
    walk = generate_walker(9, duration_s=1.0)
    walk.world_positions()
    frames = np.array([5, 6, 7, 5, 6, 7, 0])
    root = np.random.default_rng(0).normal(size=(len(frames), 3))
    reposed = walk.reposed(frames, root)
    fresh = reposed.copy()
    assert "_fk" in reposed.__dict__ and "_fk" not in fresh.__dict__
    assert np.array_equal(reposed.rotations, walk.rotations[frames])
    assert np.array_equal(reposed.root_positions, root)
    assert np.abs(reposed.world_positions() - fresh.world_positions()).max() < 1e-12
    assert np.abs(reposed.global_quaternions() - fresh.global_quaternions()).max() < 1e-15
    assert "_fk" not in walk.copy().reposed(frames, root).__dict__  # nothing computed, nothing carried


def test_a_moved_motion_carries_its_kinematics_and_they_match_a_fresh_computation():
    walk = generate_walker(8, duration_s=1.0)
    walk.world_positions()
    moved = walk.moved(np.array([0.1, -0.02, 0.3]))
    fresh = moved.copy()
    assert "_fk" in moved.__dict__ and "_fk" not in fresh.__dict__
    assert np.abs(moved.world_positions() - fresh.world_positions()).max() < 1e-12
    assert np.abs(moved.root_positions - walk.root_positions - [0.1, -0.02, 0.3]).max() < 1e-15
    quats = Rotation.from_quat(walk.global_quaternions().reshape(-1, 4)).as_matrix()
    assert np.abs(quats.reshape(walk.global_rotation_matrices().shape) - walk.global_rotation_matrices()).max() < 1e-12
