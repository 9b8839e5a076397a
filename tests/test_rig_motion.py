"""zptlib.rig_motion and ``zpt transfer --motion-from``: a rigged, animated file drives a character."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from zptlib import cli
from zptlib.rig_motion import list_clips, rig_joints, split_source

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
    from zptlib.export import read_animated_glb

    glb = read_animated_glb(out / "gdq_mannequiny_fight_kick.glb")
    assert glb.frames.shape[0] == 3 and np.isfinite(glb.frames).all()
    assert np.abs(glb.frames[1] - glb.frames[0]).max() > 0.05  # the kick moves the character


def test_every_bone_turns_as_the_source_bone_turns_from_its_rest():
    """(U): each source bone's turn from its own rest reproduced on our avatar within 1 degree on
    average (95th percentile 3) on a real clip, with the rig's bind pose as the rest."""
    from zptlib.transfer import resolve_pose

    for clip in ("run", "fight_kick"):
        src = resolve_pose(rig_joints(MANNEQUIN, clip))
        assert src.rest_relative
        assert src.fit_error["bone deg"] < 1.0 and src.fit_error["bone deg p95"] < 3.0
