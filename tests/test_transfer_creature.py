"""The two-legged creature path (issue (W)): ``transfer(..., skeleton="creature" | "auto")`` and
``zpt transfer --skeleton creature``, on the committed creature modules: the creature frame from a
file's frame, the clips, an animal rig's clip as the source, and the rig."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from zptlib import REPO_ROOT
from zptlib.core.creature import clip_poses
from zptlib.core.quadruped import body_length
from zptlib.core.skeleton import CREATURE
from zptlib.pipeline import transfer as T

BIRD_CLIPS = REPO_ROOT / "data_gen" / "real_assets" / "files" / "m2m_bird_animations.glb"
#: canonical -> a Z-up, -Y-forward file (Blender's convention), in centimetres, moved off the origin.
R_FILE = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


def _to_file(v):
    return (np.asarray(v, np.float64) @ R_FILE.T) * 100.0 + [300.0, -20.0, 5.0]


@functools.lru_cache(maxsize=1)
def _creature():
    from data_gen.creatures import make_creature

    return make_creature("raptor", 777, "test")  # a test-range raptor, never trained on


@pytest.fixture()
def cache(monkeypatch, tmp_path):
    monkeypatch.setenv("ZPT_CACHE", str(tmp_path / "cache"))


def test_creature_frame_from_any_file_frame_and_detection():
    c = _creature()
    vf = _to_file(c.vertices)
    canon = T.quadruped_canonical(vf, c.faces, skeleton="creature")
    n = canon.normalisation
    assert (n.up, n.forward) == ("+z", "-y")
    # A 1 m body length, the tail told from the body by the average creature's, lent by nearest point: a
    # long-tailed test raptor's body comes out about a fifth too long (docs/creatures.md, "Open").
    assert 0.7 < n.scale / (0.01 / body_length(c)) <= 1.0
    np.testing.assert_allclose(n.invert(canon.vertices), vf, atol=1e-6)
    assert T.detect_skeleton((vf, c.faces)) == "creature"


def test_creature_methods_and_sources():
    with pytest.raises(ValueError, match="has no creature module"):
        T.TransferConfig(skeleton="creature", method="paper-recipe")
    m = T.load_models(method="ours", skeleton="creature")
    assert m.skeleton == "creature" and m.avatar.skeleton is CREATURE and m.pose_model.config.kinematic
    from zptlib.core.creature import CLIPS

    assert [n for n, _ in T.list_motions("creature")] == list(CLIPS)
    src = T.resolve_pose("roar", prior=m.prior, frames=slice(0, 3))
    np.testing.assert_array_equal(src.poses, clip_poses("roar")[:3])
    with pytest.raises(ValueError, match="two-legged creature is posed by a creature clip"):
        T.resolve_pose("walk_short.bvh", prior=m.prior)


def test_transfer_a_creature_by_its_clip_and_by_a_bird_rig(cache):
    c = _creature()
    vf = _to_file(c.vertices)
    res = T.transfer((vf, c.faces), "crouch", skeleton="creature", frames=slice(20, 40, 10), progress=False)
    assert res.vertices.shape == (2, len(vf), 3) and np.isfinite(res.vertices).all()
    assert res.character.skeleton == "creature"
    # In the file's frame and units: the crouch lowers the top of the body, the feet stay on the floor.
    height = np.ptp(vf[:, 2])
    assert (res.vertices[..., 2].max(1) < vf[:, 2].max() - 0.03 * height).all()
    assert np.abs(res.vertices[..., 2].min(1) - vf[:, 2].min()).max() < 0.02 * height
    # Ours beats leaving it at rest, against the creature's own rig in the same poses (in the canonical
    # frame, where the creature is 1 m long as it was built; no root motion on either side).
    from zptlib.core.pose import pose_character

    gt = pose_character(c, clip_poses("crouch")[20:40:10]).vertices.numpy()
    rest = res.character.canonical
    ours = res.canonical - rest[None] + c.vertices[None]  # each vertex's motion, on the built creature
    gt_motion = gt - gt.min(1, keepdims=True)[..., 1:2] * [0, 1, 0]  # grounded, as the transfer grounds
    err_ours = np.linalg.norm(ours - gt_motion, axis=-1).mean()
    err_rest = np.linalg.norm(c.vertices[None] - gt_motion, axis=-1).mean()
    assert err_ours < err_rest
    # A bird rig's clip (Mesh2Motion's): its wings drive the arms, its legs the legs.
    from zptlib.io.rig_motion import rig_joints

    j = rig_joints(BIRD_CLIPS, "Walk", skeleton="creature")
    assert {"front_upper.L", "back_foot.R", "tail_1", "jaw"} <= set(j.names)
    walk = T.transfer((vf, c.faces), j, skeleton="creature", frames=slice(0, 2), progress=False)
    assert walk.vertices.shape == (2, len(vf), 3) and walk.pose.rest_relative


def test_zpt_transfer_auto_and_rig(tmp_path, cache):
    import trimesh

    from zptlib.io.gltf_rig import read_rig
    from zptlib.pipeline.cli import main

    c = _creature()
    path = tmp_path / "raptor.obj"
    trimesh.Trimesh(_to_file(c.vertices), c.faces, process=False).export(path)
    out = tmp_path / "out"
    assert main(["transfer", str(path), "--skeleton", "auto", "--motion", "tail_swing", "--frames", "0:2",
                 "--out", str(out), "--quiet"]) == 0  # fmt: skip
    assert len(list(out.glob("*.obj"))) == 2
    glb = tmp_path / "raptor_rigged.glb"
    assert (
        main(["rig", str(path), "--skeleton", "creature", "--out", str(glb), "--motion", "walk", "--quiet"])
        == 0
    )
    r = read_rig(glb)
    assert set(CREATURE.joint_names) <= set(r.joint_names) and [cl.name for cl in r.clips] == ["walk"]
