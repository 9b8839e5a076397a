"""Tests of zptlib/io/bvh.py: reading (any channel order, CMU- and Mixamo-style), writing our motions,
the canonical frame, the shipped example files and malformed input."""

from __future__ import annotations

import itertools
import tomllib

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from zptlib import REPO_ROOT
from zptlib.core import lbs, pose
from zptlib.io.bvh import (
    EXAMPLE_BVH,
    EXAMPLE_BVH_MIXAMO,
    UNITS,
    BVHMotion,
    canonical_positions,
    read_bvh,
    unit_scale,
    write_bvh,
)
from zptlib.core.skeleton import HUMAN, resolve_joint_names

J = HUMAN.num_joints


@pytest.fixture(scope="module")
def rest() -> np.ndarray:
    """(21, 3) the average human's rest joints (the prior stores them: no Anny build needed)."""
    from zptlib.models.pose_prior import load_pose_prior

    return load_pose_prior().rest_joints.numpy().astype(np.float64)


@pytest.fixture(scope="module")
def clip() -> pose.Motion:
    """Six random poses inside the joint limits (clavicles and shoulders move too) on a path."""
    p = pose.sample_poses(6, seed=11)
    transl = np.stack([np.linspace(0, 0.5, 6), np.linspace(0, 0.05, 6), np.linspace(0, -0.3, 6)], 1)
    return pose.Motion("random", p.astype(np.float32), transl.astype(np.float32), fps=24.0)


def _fk(motion: pose.Motion, rest: np.ndarray) -> np.ndarray:
    """(T, 21, 3) joint positions of our motion on the rest joints (zptlib.core.lbs, the kit's FK)."""
    R = lbs.axis_angle_to_matrix(torch.as_tensor(motion.poses, dtype=torch.float64))
    pos, _ = lbs.joint_chain(R, torch.as_tensor(rest), HUMAN.parents, torch.as_tensor(motion.transl).double())
    return pos.numpy()


def _naive_positions(names, parents, offsets, channels, values) -> np.ndarray:
    """Slow reference FK: one 4 x 4 matrix per joint and frame, Euler angles through scipy."""
    T = len(values)
    out = np.zeros((T, len(names), 3))
    for t in range(T):
        col, G = 0, []
        for j, chans in enumerate(channels):
            M = np.eye(4)
            M[:3, 3] = offsets[j]
            rot_axes, angles = "", []
            for c in chans:
                v = values[t][col]
                col += 1
                if c.endswith("position"):
                    M[:3, 3]["XYZ".index(c[0])] = v
                else:
                    rot_axes += c[0]
                    angles.append(v)
            if rot_axes:
                M[:3, :3] = Rotation.from_euler(rot_axes.upper(), angles, degrees=True).as_matrix()
            G.append(M if parents[j] < 0 else G[parents[j]] @ M)
            out[t, j] = G[j][:3, 3]
    return out


# A CMU-style file (cgspeed's conversion): ZYX order, zero-offset helper joints, End Sites,
# CMU units (1/0.45 inch), frame values split over two lines for the first frame.
CMU_TEXT = """HIERARCHY
ROOT Hips
{
\tOFFSET 0.00000 0.00000 0.00000
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
\tJOINT LHipJoint
\t{
\t\tOFFSET 0 0 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tJOINT LeftUpLeg
\t\t{
\t\t\tOFFSET 1.65674 -1.80282 0.62477
\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\tJOINT LeftLeg
\t\t\t{
\t\t\t\tOFFSET 2.59720 -7.13576 0.00000
\t\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 0.0 -7.2 0.0
\t\t\t\t}
\t\t\t}
\t\t}
\t}
\tJOINT LowerBack
\t{
\t\tOFFSET 0 0 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tJOINT Spine
\t\t{
\t\t\tOFFSET 0.02827 2.03559 -0.19338
\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\tJOINT Head
\t\t\t{
\t\t\t\tOFFSET 0.10407 8.76136 -0.12397
\t\t\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\t\t\tEnd Site
\t\t\t\t{
\t\t\t\t\tOFFSET 0.0 3.0 0.0
\t\t\t\t}
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: .008333
9.3722 17.8693 -17.3198 -0.9 4.5 -3.2 0 0 0 5 -10 20
-30 10 45 1 2 3 0 0 0 -5 5 5
9.4 17.9 -17.1 1.0 2.0 3.0 0 0 0 10 0 0 40 -20 10 0 0 0 0 0 0 -10 0 30
"""


def test_round_trip_positions_within_1e4_m_for_every_channel_order(tmp_path, rest, clip):
    truth = _fk(clip, rest)
    for order in ("".join(p) for p in itertools.permutations("XYZ")):
        path = write_bvh(tmp_path / f"{order}.bvh", clip, rest_joints=rest, order=order)
        m = read_bvh(path)
        assert m.names == HUMAN.joint_names and np.array_equal(m.parents, HUMAN.parents)
        assert all(c[-3:] == tuple(f"{a}rotation" for a in order) for c in m.channels)
        assert m.fps == pytest.approx(24.0) and m.num_frames == len(clip.poses)
        assert unit_scale(m) == UNITS["cm"]  # written in centimetres, detected by height
        assert np.abs(canonical_positions(m) - truth).max() < 1e-4
        # The rotations read back are the motion's (our rest orientations are the identity).
        R = Rotation.from_rotvec(clip.poses.reshape(-1, 3)).as_matrix().reshape(m.rotations.shape)
        assert np.abs(m.rotations - R).max() < 1e-5


def test_reader_fk_matches_naive_reference_on_cmu_file(tmp_path):
    path = tmp_path / "cmu.bvh"
    path.write_text(CMU_TEXT)
    before = path.read_bytes()
    m = read_bvh(path)
    assert path.read_bytes() == before  # input files are never modified
    assert m.names == ("Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LowerBack", "Spine", "Head")
    assert m.parents.tolist() == [-1, 0, 1, 2, 0, 4, 5]
    assert set(m.end_sites) == {"LeftLeg", "Head"} and np.allclose(m.end_sites["LeftLeg"], [0, -7.2, 0])
    assert m.fps == pytest.approx(120.0, rel=1e-3)
    values = np.array(CMU_TEXT.split("Frame Time: .008333\n")[1].split(), dtype=float).reshape(2, -1)
    ref = _naive_positions(m.names, m.parents, m.offsets, m.channels, values)
    assert np.abs(m.positions - ref).max() < 1e-9
    # Joints ~20 units tall: CMU's unit by the names; then the CMU names through the map.
    assert unit_scale(m) == pytest.approx(0.0254 / 0.45)
    assert unit_scale(m, "cm") == 0.01 and unit_scale(m, 0.5) == 0.5
    match = resolve_joint_names(m.names, "auto")
    assert match.rig == "cmu" and set(match.ignored) == {"LHipJoint", "LowerBack"}
    assert match.joint_names() == ("pelvis", "spine_lower", "head", "upperleg.L", "lowerleg.L")


def test_rewriting_a_read_file_keeps_its_positions(tmp_path):
    src = tmp_path / "cmu.bvh"
    src.write_text(CMU_TEXT)
    m = read_bvh(src)
    again = read_bvh(write_bvh(tmp_path / "again.bvh", m, order="YXZ"))
    assert again.names == m.names and again.end_sites.keys() == m.end_sites.keys()
    assert np.abs(again.positions - m.positions).max() < 1e-4
    with pytest.raises(ValueError, match="own units"):
        write_bvh(tmp_path / "x.bvh", m, units="m")


def test_mixamo_names_fold_our_shoulders_and_keep_every_joint(tmp_path, rest, clip):
    assert np.abs(clip.poses[:, HUMAN.joint_index("shoulder.L")]).max() > 0.01  # the fold is not trivial
    m = read_bvh(write_bvh(tmp_path / "mixamo.bvh", clip, rest_joints=rest, names="mixamo"))
    match = resolve_joint_names(m.names, "auto")
    assert match.rig == "mixamo" and len(m.names) == J - 2 and not match.ignored
    assert all(n.startswith("mixamorig:") for n in m.names)
    assert "shoulder.L" not in match.joint_names() and "clavicle.L" in match.joint_names()
    # The arms below a folded shoulder carry position channels; every kept joint stays put.
    assert m.channels[m.names.index("mixamorig:LeftArm")][:3] == ("Xposition", "Yposition", "Zposition")
    kept = _fk(clip, rest)[:, match.joint_index]
    assert np.abs(canonical_positions(m)[:, match.source_index] - kept).max() < 1e-4


def test_write_joint_positions_and_units(tmp_path, rest, clip):
    truth = _fk(clip, rest)
    m = read_bvh(write_bvh(tmp_path / "p.bvh", truth, rest_joints=rest, units="m"))
    assert unit_scale(m) == 1.0 and np.abs(m.positions - truth).max() < 1e-4
    mm = read_bvh(write_bvh(tmp_path / "mm.bvh", clip, rest_joints=rest, units="mm"))
    assert unit_scale(mm) == 0.001 and np.abs(canonical_positions(mm) - truth).max() < 1e-4
    # A Z-up file (facing -Y) comes back to the canonical frame with up="z".
    zup = BVHMotion(
        **{**m.__dict__, "positions": m.positions @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]).T}
    )
    assert np.abs(canonical_positions(zup, up="z") - truth).max() < 1e-5
    with pytest.raises(ValueError, match="up"):
        canonical_positions(m, up="x")
    with pytest.raises(ValueError, match="units"):
        write_bvh(tmp_path / "q.bvh", clip, rest_joints=rest, units="furlong")
    with pytest.raises(ValueError, match="order"):
        write_bvh(tmp_path / "q.bvh", clip, rest_joints=rest, order="XXY")
    with pytest.raises(ValueError, match="positions"):
        write_bvh(tmp_path / "q.bvh", truth[:, :5], rest_joints=rest)


def test_shipped_examples_are_the_walk_motion(rest):
    from data_gen.motions import test_motion

    walk = test_motion("walk")
    short = pose.Motion("walk", walk.poses[:30], walk.transl[:30])
    truth = _fk(short, rest)
    for path in (EXAMPLE_BVH, EXAMPLE_BVH_MIXAMO):
        assert path.stat().st_size < 100_000
        m = read_bvh(path)
        match = resolve_joint_names(m.names, "auto")
        assert m.num_frames == 30 and m.fps == pytest.approx(30.0)
        assert (
            np.abs(canonical_positions(m)[:, match.source_index] - truth[:, match.joint_index]).max() < 1e-4
        )
    assert read_bvh(EXAMPLE_BVH_MIXAMO).names[0] == "mixamorig:Hips"
    # The package data entry ships them with the wheel.
    cfg = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    assert "data/*.bvh" in cfg["tool"]["setuptools"]["package-data"]["zptlib"]


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace("MOTION", "MOTON"), "no MOTION"),
        (lambda t: t.replace("HIERARCHY", "HIERARCH"), "HIERARCHY"),
        (lambda t: t.replace("Frames: 2", "Frames: 3"), "values"),
        (lambda t: t.rsplit("\n", 2)[0] + "\n", "values"),
        (lambda t: t.replace("-30 10 45", "-30 ten 45"), "numbers"),
        (lambda t: t.replace("Frame Time: .008333", "Frame Time: 0"), "frame time"),
        (
            lambda t: t.replace(
                "CHANNELS 3 Zrotation Yrotation Xrotation\n\t\tJOINT Spine", "CHANNELS 3 Zrot"
            ),
            "bad channels",
        ),
        (
            lambda t: t.replace("Zrotation Yrotation Xrotation\n\t\t\tJOINT Head", "Zrotation Wrotation X\n"),
            "bad channels",
        ),
        (lambda t: t.replace("OFFSET 0.02827", "OFFSET"), "expected a number"),
        (lambda t: t.replace("JOINT Head", "JOINT Spine"), "duplicate"),
        (lambda t: t.replace("}\nMOTION", "MOTION"), "ends"),
        (lambda t: t.replace("End Site", "Stop Site"), "JOINT, End Site"),
        (lambda t: t.replace("CHANNELS 6", "CHANNELS 7"), "channels"),
    ],
)
def test_malformed_file_raises_value_error(tmp_path, edit, message):
    bad = edit(CMU_TEXT)
    assert bad != CMU_TEXT
    path = tmp_path / "bad.bvh"
    path.write_text(bad)
    with pytest.raises(ValueError, match=message):
        read_bvh(path)
    assert path.read_text() == bad


@pytest.mark.parametrize("up", ["y", "z"])
def test_canonical_rotations_turn_every_rest_bone_onto_the_posed_bone(up):
    """``G_parent r_b = p_b`` for every bone of the example file: the global rotations are the turns
    from the OFFSET rest, in the same axes as the positions (what ``Joints.rotations`` takes)."""
    from zptlib.io.bvh import canonical_positions, canonical_rotations, rest_positions

    m = read_bvh(EXAMPLE_BVH)
    g = canonical_rotations(m, up=up)
    pos, rest = canonical_positions(m, up=up), rest_positions(m, up=up)
    assert g.shape == (m.num_frames, m.num_joints, 3, 3)
    assert np.allclose(np.linalg.det(g), 1.0)
    for j, p in enumerate(m.parents):
        if p >= 0:
            turned = np.einsum("tij,j->ti", g[:, p], rest[j] - rest[p])
            assert np.abs(turned - (pos[:, j] - pos[:, p])).max() < 1e-5
