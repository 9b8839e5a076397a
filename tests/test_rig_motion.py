"""zptlib.io.rig_motion and ``zpt transfer --motion-from``: a rigged, animated file drives a character."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from zptlib.pipeline import cli
from zptlib.io.rig_motion import list_clips, rig_joints, split_source

ASSETS = Path(__file__).resolve().parents[1] / "data_gen" / "real_assets" / "files"
FIGURE = ASSETS / "khronos_rigged_figure.gltf"  # one clip, Khronos' RiggedFigure (CC-BY 4.0)
MANNEQUIN = ASSETS / "gdq_mannequiny.glb"  # 10 clips, its nodes stored posed (GDQuest, CC-BY 4.0)

pytestmark = pytest.mark.usefixtures("private_shape_cache")


@pytest.mark.parametrize(
    "text, path, clip",
    [
        ("run.glb", "run.glb", None),
        ("run.glb:Walk", "run.glb", "Walk"),
        ("C:/x/run.GLB:fight kick", "C:/x/run.GLB", "fight kick"),
        ("a.vrm:", "a.vrm", None),
        ("dir/b.gltf:idle", "dir/b.gltf", "idle"),
    ],
)
def test_split_source(text, path, clip):
    assert split_source(text) == (Path(path), clip)


def test_rig_joints_rest_is_the_bind_pose_and_clips_are_named():
    clips = list_clips(MANNEQUIN)
    assert len(clips) == 10 and {"run", "fight_kick"} <= {c.name for c in clips}
    j = rig_joints(MANNEQUIN, "run")
    assert j.positions.shape == (next(c.frames for c in clips if c.name == "run"), len(j.names), 3)
    assert "pelvis" in j.names and len(set(j.names)) == len(j.names)
    # The rest is the rig's bind pose (a T-pose, upright): head above the pelvis, arms level.
    head, pelvis = j.rest[j.names.index("head")], j.rest[j.names.index("pelvis")]
    assert head[1] - pelvis[1] > 0.4 and abs(head[2] - pelvis[2]) < 0.05
    wl = j.rest[j.names.index("wrist.L")]
    assert wl[0] > 0.5 and abs(wl[1] - j.rest[j.names.index("upperarm.L")][1]) < 0.1  # +X is the left
    with pytest.raises(ValueError, match="name one"):
        rig_joints(MANNEQUIN)
    with pytest.raises(ValueError, match="no clip 'swim'.*run"):
        rig_joints(MANNEQUIN, "swim")
    one = rig_joints(FIGURE)  # the only clip, without its name
    assert one.positions.ndim == 3 and one.rest.shape == (len(one.names), 3)


def test_cli_lists_the_clips_without_a_name(tmp_path, capsys):
    target = ASSETS / "m2m_human_zombie.glb"
    assert (
        cli.main(["transfer", str(target), "--motion-from", str(MANNEQUIN), "--out", str(tmp_path / "o")])
        == 0
    )
    out = capsys.readouterr().out
    assert "10 clips" in out and "fight_kick" in out
    assert not (tmp_path / "o").exists()  # listing writes nothing


def test_cli_motion_from_a_rigged_file(tmp_path):
    target = ASSETS / "m2m_human_zombie.glb"
    out = tmp_path / "kick"
    args = ["transfer", str(target), "--motion-from", f"{MANNEQUIN}:fight_kick", "--frames", "0:38:18",
            "--no-ttt", "--out", str(out), "--up", "+y", "--forward", "+z", "--units", "1", "--quiet"]  # fmt: skip
    assert cli.main(args) == 0
    summary = json.loads((out / "transfer.json").read_text())
    assert summary["pose_kind"] == "joints" and summary["frames"] == 3
    from zptlib.io.export import read_animated_glb

    glb = read_animated_glb(out / "gdq_mannequiny_fight_kick.glb")
    assert glb.frames.shape[0] == 3 and np.isfinite(glb.frames).all()
    assert np.abs(glb.frames[1] - glb.frames[0]).max() > 0.05  # the kick moves the character


def test_every_bone_turns_as_the_source_bone_turns_from_its_rest():
    """(U): each source bone's turn from its own rest reproduced on our avatar within 1 degree on
    average (95th percentile 3) on a real clip, with the rig's bind pose as the rest."""
    from zptlib.pipeline.transfer import resolve_pose

    for clip in ("run", "fight_kick"):
        src = resolve_pose(rig_joints(MANNEQUIN, clip))
        assert src.rest_relative
        assert src.fit_error["bone deg"] < 1.0 and src.fit_error["bone deg p95"] < 3.0


def test_rig_rotations_carry_the_bones_they_turn():
    """``Joints.rotations`` is each joint's world turn from its bind pose: a proper rotation, the
    identity at rest, and turning a bone from its rest gives the posed bone wherever the child joint
    hangs from the joint it is mapped below (the mannequin's arm and spine)."""
    j = rig_joints(MANNEQUIN, "run")
    r = j.rotations
    assert r.shape == (*j.positions.shape[:2], 3, 3)
    assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(3), atol=1e-4)
    assert np.allclose(np.linalg.det(r), 1.0, atol=1e-4)
    for a, b in (("upperarm.L", "lowerarm.L"), ("pelvis", "spine_lower"), ("lowerarm.L", "wrist.L")):
        ia, ib = j.names.index(a), j.names.index(b)
        rest_bone = j.rest[ib] - j.rest[ia]
        posed = j.positions[:, ib] - j.positions[:, ia]
        assert np.abs(np.einsum("tij,j->ti", r[:, ia], rest_bone) - posed).max() < 1e-3 * np.linalg.norm(
            rest_bone
        )


def test_rig_rotations_drive_our_joints_twists_and_unmapped_children_included():
    """With a rig's rotations every mapped joint of ours takes its source joint's turn exactly (a
    twist about the bone, which bone directions cannot show, included), and a joint the rig lacks
    turns with its nearest mapped ancestor; the identity gives the rest."""
    from scipy.spatial.transform import Rotation

    from zptlib.pipeline import transfer as T
    from zptlib.fitting.pose_fit import rest_relative_rotations
    from zptlib.core.skeleton import HUMAN

    j = rig_joints(MANNEQUIN, "run")
    keep = [k for k, n in enumerate(j.names) if n not in ("lowerleg.L", "foot.L")]  # no left knee or foot
    names = tuple(j.names[k] for k in keep)
    rest = j.rest[keep]
    rot = np.tile(np.eye(3), (1, len(names), 1, 1))
    thigh = names.index("upperleg.L")
    twist = Rotation.from_rotvec(np.array([0.0, -1.0, 0.0]) * 0.6).as_matrix()  # about the (down) leg
    rot[0, thigh] = twist
    g = rest_relative_rotations(rest[None], rest, names, rotations=rot)
    assert np.allclose(g[0, HUMAN.joint_index("upperleg.L")], twist)
    assert np.allclose(g[0, HUMAN.joint_index("lowerleg.L")], twist)  # not mapped: moves with the thigh
    assert np.allclose(g[0, HUMAN.joint_index("upperleg.R")], np.eye(3))
    # Bone directions alone see nothing (the leg points where it pointed): the twist is lost.
    g_pos = rest_relative_rotations(rest[None], rest, names)
    assert np.allclose(g_pos[0, HUMAN.joint_index("upperleg.L")], np.eye(3))
    # The identity turns leave the character at its rest.
    ident = T.Joints(rest[None], names, rest=rest, rotations=np.tile(np.eye(3), (1, len(names), 1, 1)))
    sp = T.resolve_pose(ident)
    assert np.abs(sp.poses).max() < 1e-5
    with pytest.raises(ValueError, match="rotations must be"):
        rest_relative_rotations(rest[None], rest, names, rotations=np.eye(3)[None, None])


def test_a_torso_sitting_on_the_hips_gives_its_turn_and_a_shoulder_helper_does_not():
    """GDQuest's robot: its ``torso`` (our spine) sits on its ``hips`` (our pelvis) and parents the
    spine, neck and arms, while its hips parent only the legs. The torso has no bone, so no position,
    but its turn is kept (``rotation_names``) and carries the upper body; its shoulder helpers, on the
    arms' places but not their parents, are left out. Every source bone's turn is then reproduced."""
    from zptlib.pipeline.transfer import resolve_pose

    j = rig_joints(ASSETS / "gdq_gdbot.glb", "jump")
    assert "spine_lower" in j.rotation_names and "spine_lower" not in j.names
    assert "clavicle.L" not in j.rotation_names
    sp = resolve_pose(j, frames=list(range(0, len(j.positions), 4)))
    assert sp.fit_error["bone deg"] < 0.1 and sp.fit_error["bone deg p95"] < 1.0


def test_an_animal_rigs_clip_reads_onto_the_quadruped_skeleton():
    from zptlib.core.skeleton import QUADRUPED

    fox = ASSETS / "m2m_fox_animations.glb"  # Mesh2Motion's fox rig and clips (CC0)
    j = rig_joints(fox, "Walk", skeleton="quadruped")
    assert set(j.names) == set(QUADRUPED.joint_names) and j.positions.shape[1:] == (24, 3)
    assert j.rotations.shape[:2] == (len(j.positions), len(j.rotation_names))
    # Its bind pose is its rest: the rest's turns are the identity and every bone is in place.
    k = rig_joints(fox, "Rest Pose", skeleton="quadruped")
    assert np.linalg.norm(k.positions - k.rest[None], axis=-1).max() < 0.05 * np.ptp(k.rest[:, 2])


def test_a_bone_map_given_by_hand_wins_over_the_names():
    fox = ASSETS / "m2m_fox_animations.glb"
    auto = rig_joints(fox, "Walk", skeleton="quadruped")
    # Read the fox's chin as its head and drop its tail's end: the map decides those bones.
    j = rig_joints(fox, "Walk", skeleton="quadruped", bone_map={"Chin": "head", "Tail_End": None})
    assert "tail_4" not in j.names and "jaw" not in j.names and "head" in j.names
    assert len(j.names) == len(auto.names) - 2
    head = list(j.names).index("head")
    assert not np.allclose(j.rest[head], auto.rest[list(auto.names).index("head")])  # the chin's place
    with pytest.raises(ValueError, match="does not have: \\['Wing'\\]"):
        rig_joints(fox, "Walk", skeleton="quadruped", bone_map={"Wing": "head"})
    with pytest.raises(ValueError, match="skeleton does not have"):
        rig_joints(fox, "Walk", skeleton="quadruped", bone_map={"Chin": "upperarm.L"})
    with pytest.raises(ValueError, match="several bones"):
        rig_joints(fox, "Walk", skeleton="quadruped", bone_map={"Chin": "jaw", "Nose": "jaw"})
