"""zptlib.pipeline.transfer's quadruped path (``skeleton="quadruped"`` / ``"auto"``, ``zpt transfer --skeleton``):
the quadruped frame from any file frame, the checkpoint errors, the pose sources, and a whole transfer
on a tiny quadruped module (plumbing, not accuracy)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from zptlib.pipeline import transfer as T
from zptlib.core.pose import pose_character
from zptlib.core.quadruped import CHECKPOINT_ENV, average_quadruped, body_length, clip_poses
from zptlib.core.skeleton import QUADRUPED

#: canonical -> a Z-up, -Y-forward file (Blender's convention), in centimetres, moved off the origin.
R_FILE = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


def _to_file(v):
    return (np.asarray(v, np.float64) @ R_FILE.T) * 100.0 + [300.0, -20.0, 5.0]


@pytest.fixture()
def tiny_modules(monkeypatch, tmp_path):
    from tests.tiny_quadruped_modules import tiny_pose_checkpoint

    monkeypatch.setenv(CHECKPOINT_ENV, str(tiny_pose_checkpoint()))
    monkeypatch.setenv("ZPT_CACHE", str(tmp_path / "cache"))
    return tiny_pose_checkpoint()


def test_quadruped_canonical_undoes_any_file_frame():
    a = average_quadruped()
    vf = _to_file(a.vertices)
    c = T.quadruped_canonical(vf, a.faces)
    n = c.normalisation
    assert (n.up, n.forward, n.unit) == ("+z", "-y", "rescaled")
    L = body_length(a)
    assert n.scale == pytest.approx(0.01 / L, rel=1e-4)  # a 1 m body length: its centimetres, measured
    # Back in the quadruped frame: head at +z, feet on y = 0, the middle of the body at z = 0.
    np.testing.assert_allclose(c.vertices, a.vertices / L, atol=1e-3)
    np.testing.assert_allclose(n.invert(c.vertices), vf, atol=1e-6)
    # Axes given instead of detected: the same frame.
    g = T.quadruped_canonical(vf, a.faces, up="+z", forward="-y")
    np.testing.assert_allclose(g.vertices, c.vertices, atol=1e-9)
    with pytest.raises(ValueError, match="same axis"):
        T.quadruped_canonical(vf, a.faces, up="+z", forward="-z")


def test_a_box_is_no_quadruped_and_detection_routes_bipeds_to_humans():
    import trimesh

    from tests.pose_helpers import box_character

    box = trimesh.creation.box(extents=(0.6, 0.4, 1.0))
    with pytest.raises(ValueError, match="does not look like a standing quadruped.*--up and --forward"):
        T.quadruped_canonical(np.asarray(box.vertices), np.asarray(box.faces))
    a = average_quadruped()
    assert T.detect_skeleton((_to_file(a.vertices), a.faces)) == "quadruped"
    b = box_character()
    assert T.detect_skeleton((b.vertices, b.faces)) == "human"


def test_config_and_checkpoint_errors(monkeypatch, tmp_path):
    assert T.TransferConfig().skeleton == "human"  # the human path is the default
    with pytest.raises(ValueError, match="skeleton must be one of"):
        T.TransferConfig(skeleton="spider")
    with pytest.raises(ValueError, match="no quadruped module"):
        T.TransferConfig(skeleton="quadruped", method="paper-recipe")
    monkeypatch.setenv(CHECKPOINT_ENV, str(tmp_path / "none.pt"))
    with pytest.raises(FileNotFoundError, match="zptlib.train.train_pose --preset full --skeleton quadruped"):
        T.load_models(method="ours", skeleton="quadruped")


def test_quadruped_pose_sources(tiny_modules):
    m = T.load_models(method="ours", skeleton="quadruped")
    assert (
        m.skeleton == "quadruped"
        and m.prior.cfg.skeleton == "quadruped"
        and m.avatar.name == "average-quadruped"
    )
    src = T.resolve_pose("sit", frames=[0, 30], prior=m.prior, iterations=20)
    np.testing.assert_array_equal(src.poses, clip_poses("sit")[[0, 30]])
    assert src.kind == "motion" and src.codes.shape == (2, 32) and src.avatar_posed.shape == (2, 5999, 3)
    codes = np.zeros((3, 32), np.float32)
    c = T.resolve_pose(codes, prior=m.prior)
    assert c.kind == "code" and c.poses.shape == (3, 24, 3)
    with pytest.raises(ValueError, match="unknown quadruped clip"):
        T.resolve_pose("moonwalk", prior=m.prior)
    with pytest.raises(ValueError, match="BVH files are read as human skeletons"):
        T.resolve_pose("walk.bvh", prior=m.prior)
    with pytest.raises(ValueError, match="with the rig's rest"):
        T.resolve_pose(T.Joints(np.zeros((1, 24, 3)), QUADRUPED.joint_names), prior=m.prior)
    with pytest.raises(ValueError, match="cannot read a quadruped pose"):
        T.resolve_pose(np.zeros((2, 7, 3)), prior=m.prior)


def test_transfer_of_an_animal_file_round_trip(tiny_modules):
    a = average_quadruped()
    vf = _to_file(a.vertices)
    frames = [0, 20]
    cfg = T.TransferConfig(skeleton="quadruped", ttt_config=T.TTTConfig(iterations=2), pose_iterations=20)
    res = T.transfer((vf, a.faces), "walk", frames=frames, config=cfg, progress=False)
    assert res.vertices.shape == (2, a.num_vertices, 3) and np.isfinite(res.vertices).all()
    assert res.character.part_names == QUADRUPED.part_names and res.character.parts.max() < 17
    assert len(res.ttt_history) == 1
    # The output is in the file's frame: mapped back, it is the canonical result, on the floor.
    np.testing.assert_allclose(res.character.normalisation.apply(res.vertices), res.canonical, atol=1e-4)
    np.testing.assert_allclose(res.canonical[..., 1].min(axis=1), 0.0, atol=1e-6)
    # Skinning transfer from the average quadruped onto itself is its own LBS, up to weight smoothing.
    sk = T.transfer((vf, a.faces), "walk", frames=frames, config=T.TransferConfig(skeleton="quadruped",
                    method="skinning", pose_iterations=20), progress=False)  # fmt: skip
    with torch.no_grad():
        gt = pose_character(a, clip_poses("walk")[frames]).vertices.numpy()
    gt[..., 1] -= gt[..., 1].min(axis=1, keepdims=True)
    err_cm = 100 * np.linalg.norm(sk.canonical - gt, axis=-1).mean()
    assert err_cm < 1.0
    # "auto" takes the quadruped path for this mesh.
    auto = T.transfer((vf, a.faces), "walk", frames=[0], skeleton="auto", progress=False,
                      config=T.TransferConfig(method="skinning", pose_iterations=20))  # fmt: skip
    np.testing.assert_allclose(auto.canonical[0], sk.canonical[0], atol=1e-5)


def test_cli_transfer_skeleton_quadruped(tiny_modules, tmp_path, capsys):
    import trimesh

    from zptlib.pipeline.cli import main

    a = average_quadruped()
    mesh = tmp_path / "animal.obj"
    trimesh.Trimesh(_to_file(a.vertices), a.faces, process=False).export(mesh)
    before = mesh.read_bytes()
    out = tmp_path / "out"
    rc = main(["transfer", str(mesh), "--skeleton", "quadruped", "--motion", "trot", "--frames", "0:2",
               "--method", "skinning", "--out", str(out), "--quiet"])  # fmt: skip
    assert rc == 0 and mesh.read_bytes() == before  # the input file is only read
    summary = json.loads((out / "transfer.json").read_text())
    assert (
        summary["skeleton"] == "quadruped"
        and summary["frames"] == 2
        and summary["normalisation"]["up"] == "+z"
    )
    assert (out / "trot.glb").exists() and (out / "frame_0001.obj").exists()
    assert main(["motions", "--skeleton", "quadruped"]) == 0
    assert "lie_down" in capsys.readouterr().out
    rc = main(["transfer", str(mesh), "--skeleton", "quadruped", "--motion", "walk", "--method", "paper-recipe",
               "--out", str(tmp_path / "o2"), "--quiet"])  # fmt: skip
    assert rc == 2 and "no quadruped module" in capsys.readouterr().err


def _avatar_clip(poses):
    """The average quadruped's joints posed by ``poses`` (T, 24, 3), their global turns, and its rest."""
    from zptlib.core import lbs

    a = average_quadruped()
    rest = np.asarray(a.joints, np.float64)
    with torch.no_grad():
        rot = lbs.axis_angle_to_matrix(torch.as_tensor(np.asarray(poses, np.float32)))
        pos, glob = lbs.joint_chain(rot, torch.as_tensor(rest, dtype=torch.float32), QUADRUPED.parents)
    return pos.numpy().astype(np.float64), glob.numpy().astype(np.float64), rest


@pytest.mark.parametrize("with_rotations", [True, False])
def test_an_animal_rigs_joints_turn_each_bone_from_its_own_rest(tiny_modules, with_rotations):
    m = T.load_models(method="ours", skeleton="quadruped")
    poses = clip_poses("walk")[[0, 10, 20]]
    pos, glob, rest = _avatar_clip(poses)
    # A rig in another scale and place: only directions and turns carry over.
    src = T.Joints(pos * 3.0 + [1.0, 0.0, -2.0], QUADRUPED.joint_names, rest=rest * 3.0 + [1.0, 0.0, -2.0],
                   rotations=glob if with_rotations else None)  # fmt: skip
    out = T.resolve_pose(src, prior=m.prior, iterations=5)
    assert out.kind == "joints" and out.rest_relative and out.poses.shape == (3, 24, 3)
    assert out.fit_error["bone deg"] < (1e-3 if with_rotations else 0.5)
    got = _avatar_clip(out.poses)[0]
    cm = 100.0 / body_length(average_quadruped())
    assert np.linalg.norm(got - pos, axis=-1).mean() * cm < (1e-3 if with_rotations else 0.5)
    # The source's rest gives the avatar's rest exactly.
    still = T.resolve_pose(T.Joints(rest[None] * 3.0, QUADRUPED.joint_names, rest=rest * 3.0), prior=m.prior,
                           iterations=5)  # fmt: skip
    np.testing.assert_allclose(still.poses, 0.0, atol=1e-5)


def test_an_animal_turned_upside_down_keeps_its_root_turn(tiny_modules):
    m = T.load_models(method="ours", skeleton="quadruped")
    pos, glob, rest = _avatar_clip(np.zeros((1, 24, 3)))
    flip = np.diag([1.0, -1.0, -1.0])  # half a turn about x: lying on its back, head the other way
    src = T.Joints(pos @ flip.T, QUADRUPED.joint_names, rest=rest, rotations=flip[None, None] @ glob)
    out = T.resolve_pose(src, prior=m.prior, iterations=5)
    assert np.degrees(np.linalg.norm(out.poses[0, 0])) == pytest.approx(180.0, abs=1e-3)
    np.testing.assert_allclose(out.poses[0, 1:], 0.0, atol=1e-5)
