"""zptlib.pipeline.rig on the quadruped skeleton: an animal rigged by the committed (kinematic) quadruped
pose module, in the file's frame and units, driven by an animal rig's clip, written as a skinned GLB
that reads back (issue (V), quadrupeds)."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from zptlib.core.quadruped import average_quadruped, clip_poses
from zptlib.core.skeleton import QUADRUPED
from zptlib.pipeline import transfer as T
from zptlib.pipeline.rig import pose_rig, rig, rig_clip, top_influences, write_rigged

pytestmark = pytest.mark.usefixtures("private_shape_cache")

ASSETS = Path(__file__).resolve().parents[1] / "data_gen" / "real_assets" / "files"
#: canonical -> a Z-up, -Y-forward file (Blender's convention), in centimetres, moved off the origin.
R_FILE = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


def _to_file(v):
    return (np.asarray(v, np.float64) @ R_FILE.T) * 100.0 + [300.0, -20.0, 5.0]


@pytest.fixture(scope="module")
def models():
    m = T.load_models(skeleton="quadruped")
    if not m.pose_model.config.kinematic:
        pytest.skip("the committed quadruped pose module is not kinematic: it has no skeleton to rig")
    return m


@pytest.fixture(scope="module")
def animal():
    a = average_quadruped()
    return _to_file(a.vertices), a.faces


@pytest.fixture(scope="module")
def rigged(models, animal):
    cfg = T.TransferConfig(skeleton="quadruped", rest_pose="as-is", ttt=False)
    return rig(animal, config=cfg, models=models)


def test_an_animal_is_rigged_on_the_quadruped_skeleton_in_its_files_frame(rigged, animal):
    assert rigged.skeleton is QUADRUPED and rigged.num_joints == 24
    assert rigged.skin_joints.shape == (len(animal[0]), 4)
    np.testing.assert_allclose(rigged.skin_weights.sum(1), 1.0, atol=1e-5)
    # The joints are in the file's centimetres and frame: inside the animal's box there.
    lo, hi = animal[0].min(0), animal[0].max(0)
    pad = 0.1 * (hi - lo)
    assert ((rigged.joints > lo - pad) & (rigged.joints < hi + pad)).all()
    # Its legs hang below its spine in the file's up (+Z here).
    j = dict(zip(QUADRUPED.joint_names, rigged.joints))
    assert j["front_foot.L"][2] < j["front_upper.L"][2] < j["spine_3"][2] + pad[2]


def test_with_every_influence_the_animals_rig_is_the_implicit_deformation(rigged, models):
    cfg = T.TransferConfig(skeleton="quadruped", rest_pose="as-is", ttt=False, root_motion=False)
    src = T.resolve_pose("trot", frames=[0, 10], prior=models.prior, iterations=5)
    np.testing.assert_array_equal(src.poses, clip_poses("trot")[[0, 10]])
    ours = T.transfer(None, src, config=cfg, models=models, character=rigged.character, progress=False)
    full = replace(rigged)
    full.skin_joints, full.skin_weights = top_influences(rigged.weights, rigged.num_joints)
    np.testing.assert_allclose(pose_rig(full, src.poses), ours.canonical, atol=2e-4)
    rest = pose_rig(rigged, np.zeros((1, 24, 3)))
    np.testing.assert_allclose(rest[0], rigged.character.canonical, atol=1e-5)


def test_an_animal_rigs_clip_plays_on_the_rig_and_the_glb_reads_back(rigged, models, tmp_path):
    from zptlib.io.gltf_rig import read_rig
    from zptlib.io.rig_motion import rig_joints
    from zptlib.io.skinned_gltf import pose_skinned

    src = T.resolve_pose(rig_joints(ASSETS / "m2m_fox_animations.glb", "Walk", skeleton="quadruped"),
                         frames=slice(0, 12, 4), prior=models.prior, iterations=5)  # fmt: skip
    clip = rig_clip(rigged, src, name="walk", config=T.TransferConfig(skeleton="quadruped"))
    assert clip.rotations.shape == (3, 24, 4)
    path = write_rigged(tmp_path / "fox_walk.glb", rigged, [clip])
    back = read_rig(path)
    np.testing.assert_allclose(back.vertices, rigged.character.vertices, atol=1e-3)  # 10 um in cm
    assert [c.name for c in back.clips] == ["walk"] and len(back.joint_names) == 24
    got = back.posed("walk", np.arange(3) / clip.fps)
    want = np.stack([pose_skinned(rigged.skinned_mesh(), clip, i) for i in range(3)])
    assert np.abs(got - want).max() < 0.1  # 1 mm in the file's centimetres
    # The clip walks: the root travels with the fox, and every frame stands on the floor.
    n = rigged.character.normalisation
    low = [n.apply(pose_skinned(rigged.skinned_mesh(), clip, i))[:, 1].min() for i in range(3)]
    np.testing.assert_allclose(low, 0.0, atol=2e-3)
    # The Khronos validator finds nothing in the animal's file either.
    if shutil.which("node") is None:
        pytest.fail(
            "node is not on PATH: this test runs the Khronos glTF validator (tools/gltf/validate.mjs)"
        )
    from tests.test_skinned_gltf import validator_module

    (report,) = validator_module().validate(path)["files"]
    assert (report["numErrors"], report["numWarnings"]) == (0, 0), report["messages"]
    assert report["info"]["animationCount"] == 1 and report["info"]["hasSkins"]


def test_zpt_rig_skeleton_quadruped(models, animal, tmp_path, capsys):
    import trimesh

    from zptlib.pipeline.cli import main

    mesh = tmp_path / "animal.obj"
    trimesh.Trimesh(animal[0], animal[1], process=False).export(mesh)
    out = tmp_path / "animal_rigged.glb"
    fox = ASSETS / "m2m_fox_animations.glb"
    rc = main(["rig", str(mesh), "--skeleton", "quadruped", "--motion-from", f"{fox}:Walk", "--frames", "0:6:3",
               "--no-ttt", "--out", str(out), "--quiet"])  # fmt: skip
    assert rc == 0 and out.exists()
    assert "24 joints, 1 clips, 2 frames" in capsys.readouterr().out
