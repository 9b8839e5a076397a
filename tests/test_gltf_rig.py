"""zptlib.io.gltf_rig: hierarchy transforms, a Mixamo-style armature, the bind pose, sampled clips."""

from __future__ import annotations

import numpy as np
import pytest

from tests.gltf_helpers import quat, two_bone_rig
from zptlib.io.gltf_rig import DEFAULT_FPS, GltfError, clip_fps, quat_to_matrix, read_rig, trs_matrix


def _rot(axis, deg):
    return quat_to_matrix(quat(axis, deg))


def _add_clip(b, node: int, path: str, times, values, interpolation="LINEAR", name="clip"):
    t = b.accessor(np.asarray(times, np.float32).reshape(-1), width=1)
    v = b.accessor(np.asarray(values, np.float32))
    anims = b.json.setdefault("animations", [])
    anims.append(
        {
            "name": name,
            "samplers": [{"input": t, "output": v, "interpolation": interpolation}],
            "channels": [{"sampler": 0, "target": {"node": node, "path": path}}],
        }
    )


def test_plain_rig_rest_is_the_bind_pose(tmp_path):
    b, v, _ = two_bone_rig()
    r = read_rig(b.write_glb(tmp_path / "a.glb"))
    np.testing.assert_allclose(r.vertices, v, atol=1e-6)
    assert r.joint_names == ("Hips", "Spine")
    assert r.parents.tolist() == [-1, 0]
    np.testing.assert_allclose(r.rest_joints[1, :3, 3], [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(r.pose(r.rest_joints), r.vertices, atol=1e-12)
    assert r.forward == "+z" and r.up == "+y"


def test_mixamo_style_armature_scales_and_turns(tmp_path):
    # Mixamo through Blender: vertices and joints in centimetres under an armature node that
    # scales by 0.01 and turns +90 degrees about X; the file's bind space is Z-up centimetres.
    arm = {"rotation": quat([1, 0, 0], 90).tolist(), "scale": [0.01, 0.01, 0.01]}
    # The inverse bind matrices are the joints' inside the armature: G_j IBM_j is the armature's
    # transform for every joint, which the rest therefore carries.
    b, v, _ = two_bone_rig(arm, unit=100.0)
    r = read_rig(b.write_glb(tmp_path / "mixamo.glb"))
    # World = armature(bind vertex): metres, the bar's long axis along the turned Y (=+Z).
    want = (v @ (_rot([1, 0, 0], 90) * 0.01).T).astype(np.float64)
    np.testing.assert_allclose(r.vertices, want, atol=1e-6)
    assert np.ptp(r.vertices[:, 2]) == pytest.approx(0.02 * 100, rel=1e-5)  # 2 m bar, now in metres
    assert np.ptp(r.vertices, axis=0).max() == pytest.approx(2.0, rel=1e-5)


def test_posed_nodes_rebuild_the_bind_pose(tmp_path):
    # A file saved with its child joint turned: the rest is still the bind pose, with a note.
    b, v, n = two_bone_rig()
    b.json["nodes"][n["child"]]["rotation"] = quat([0, 0, 1], 45).tolist()
    r = read_rig(b.write_glb(tmp_path / "posed.glb"))
    np.testing.assert_allclose(r.vertices, v, atol=1e-6)
    assert any("not in the bind pose" in s for s in r.notes)


def _lbs_two_bone(v, g_child):
    """Hand-computed skinning of the test bar: bottom half rigid on the root (identity), top half
    on the child (``g_child`` its world transform, rest at height 1)."""
    out = v.copy()
    rest_inv = np.linalg.inv(trs_matrix([0, 1, 0], [0, 0, 0, 1], np.ones(3)))
    s = g_child @ rest_inv
    out[4:] = v[4:] @ s[:3, :3].T + s[:3, 3]
    return out


@pytest.mark.parametrize("interp", ["LINEAR", "STEP"])
def test_rotation_clip_sampled(tmp_path, interp):
    b, v, n = two_bone_rig()
    q0, q1 = quat([0, 0, 1], 0), quat([0, 0, 1], 90)
    _add_clip(b, n["child"], "rotation", [0.0, 1.0], [q0, q1], interp)
    r = read_rig(b.write_glb(tmp_path / "clip.glb"))
    assert [c.name for c in r.clips] == ["clip"]
    assert r.clips[0].duration == pytest.approx(1.0)
    posed = r.posed("clip", [0.5, 2.0])  # mid-way; after the last key it holds
    deg = 45 if interp == "LINEAR" else 0
    g = trs_matrix([0, 1, 0], quat([0, 0, 1], deg), np.ones(3))
    np.testing.assert_allclose(posed[0], _lbs_two_bone(v, g), atol=1e-5)
    g_end = trs_matrix([0, 1, 0], q1, np.ones(3))
    np.testing.assert_allclose(posed[1], _lbs_two_bone(v, g_end), atol=1e-5)


def test_cubicspline_translation(tmp_path):
    b, v, n = two_bone_rig()
    # Hermite with zero tangents from 0 to 1 m along x over 1 s (y held at 1): at u = 0.25, 3u^2 - 2u^3 = 0.15625.
    vals = np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 0], [1, 1, 0], [0, 0, 0]], np.float32)
    _add_clip(b, n["root"], "translation", [0.0, 1.0], vals, "CUBICSPLINE")
    r = read_rig(b.write_glb(tmp_path / "cubic.glb"))
    p = r.joint_world("clip", [0.25])[0, 0, :3, 3]
    np.testing.assert_allclose(p, [0.15625, 1.0, 0.0], atol=1e-6)


def test_uneven_keys_are_resampled_on_a_uniform_grid(tmp_path):
    b, v, n = two_bone_rig()
    # Keys every 0.04 s, and two more between (0.06, 0.26): the median step is 0.04 s, 25 fps; the
    # last key, between two frames, is reached by one more frame that holds it.
    times = np.array([0.0, 0.04, 0.06, 0.08, 0.12, 0.16, 0.2, 0.24, 0.26])
    x = np.array([0.0, 1.0, 3.0, 2.0, 2.0, 5.0, 4.0, 7.0, 6.0])
    vals = np.stack([x, np.ones(9), np.zeros(9)], axis=1)
    _add_clip(b, n["root"], "translation", times, vals)
    r = read_rig(b.write_glb(tmp_path / "uneven.glb"))
    c = r.clips[0]
    assert c.fps == 25.0 and c.duration == pytest.approx(0.26)
    t = c.frame_times()
    np.testing.assert_allclose(t, np.arange(8) / 25.0, rtol=0, atol=1e-12)
    got = r.joint_world(c)[:, 0, :3, 3]  # the default times: that grid
    keys = times.astype(np.float32).astype(np.float64)  # the file's float32 key times
    np.testing.assert_allclose(got[:, 0], np.interp(t, keys, x), atol=1e-6)
    np.testing.assert_allclose(got[:, 1:], np.broadcast_to([1.0, 0.0], (8, 2)), atol=1e-7)
    assert got[-1, 0] == pytest.approx(6.0)  # the last key is reached
    np.testing.assert_allclose(c.frame_times(10.0), [0.0, 0.1, 0.2, 0.3])  # any other rate too


def test_clip_fps_from_the_key_times_and_extras(tmp_path):
    grid24 = (np.arange(10) / 24.0).astype(np.float32)
    two = np.array([0.0, 1.25], np.float32)  # start and end only: counts once
    assert clip_fps([grid24, two, grid24]) == (24.0, True)  # float32 rounding snapped
    assert clip_fps([(np.arange(10) * 1001 / 30000).astype(np.float32)])[0] == pytest.approx(30000 / 1001)
    assert clip_fps([grid24], 24) == (24.0, True)
    assert clip_fps([grid24[::2]], 24) == (24.0, True)  # every other frame keyed: on its grid
    assert clip_fps([grid24], 30.0) == (24.0, False)  # extras contradicted by the keys
    assert clip_fps([grid24], True) == (24.0, True)  # not a number: no declared rate
    assert clip_fps([np.zeros(1)], 25.0) == (25.0, True)  # one key: nothing to contradict it
    assert clip_fps([np.zeros(1)]) == (DEFAULT_FPS, True)
    assert clip_fps([two]) == (DEFAULT_FPS, True)  # interpolation keys, not frames
    uneven = np.array([0.0, 0.04, 0.06, 0.08, 0.12, 0.16, 0.2, 0.24, 0.26], np.float32)
    assert clip_fps([uneven]) == (25.0, True)
    assert clip_fps([uneven * 2.5]) == (DEFAULT_FPS, True)  # 10 keys a second: sparser than frames
    # Read from a file: a contradicted extras.fps is noted.
    b, v, n = two_bone_rig()
    _add_clip(b, n["child"], "rotation", grid24, np.tile(quat([0, 0, 1], 10), (10, 1)))
    b.json["animations"][0]["extras"] = {"fps": 30}
    r = read_rig(b.write_glb(tmp_path / "fps.glb"))
    assert r.clips[0].fps == 24.0 and any("extras.fps 30 disagrees" in note for note in r.notes)


def test_joint_world_from_rotations_matches_a_clip(tmp_path):
    b, v, n = two_bone_rig()
    q = quat([1, 0, 0], 30)
    _add_clip(b, n["root"], "rotation", [0.0], [q])
    r = read_rig(b.write_glb(tmp_path / "rot.glb"))
    d = np.broadcast_to(quat_to_matrix(q), (1, 2, 3, 3))
    np.testing.assert_allclose(r.joint_world_from_rotations(d), r.joint_world("clip", [0.0]), atol=1e-9)


def test_separate_bin_and_unskinned_prop_on_a_joint(tmp_path):
    b, v, n = two_bone_rig()
    # A helmet: an unskinned mesh under the child joint follows it rigidly.
    pos = b.accessor(np.array([[0, 0.1, 0], [0.1, 0.1, 0], [0, 0.2, 0.1]], np.float32))
    b.json["meshes"].append({"primitives": [{"attributes": {"POSITION": pos}}]})
    b.json["nodes"].append({"name": "helmet", "mesh": 1})
    b.json["nodes"][n["child"]]["children"] = [len(b.json["nodes"]) - 1]
    _add_clip(b, n["child"], "rotation", [0.0], [quat([0, 0, 1], 90)])
    r = read_rig(b.write_gltf(tmp_path / "a.gltf"))
    assert len(r.vertices) == 11 and len(r.faces) == 9
    np.testing.assert_allclose(r.vertices[8], [0, 1.1, 0], atol=1e-6)
    posed = r.posed("clip", [0.0])[0]
    np.testing.assert_allclose(posed[8], [-0.1, 1.0, 0], atol=1e-6)  # turned with the joint


def test_errors(tmp_path):
    empty = tmp_path / "e.glb"
    empty.write_bytes(b"")
    with pytest.raises(GltfError, match="empty"):
        read_rig(empty)
    junk = tmp_path / "j.glb"
    junk.write_bytes(b"not a gltf at all")
    with pytest.raises(GltfError, match="not a glTF"):
        read_rig(junk)
    b, _, _ = two_bone_rig()
    del b.json["skins"]
    del b.json["nodes"][2]["skin"]
    with pytest.raises(GltfError, match="no skin"):
        read_rig(b.write_glb(tmp_path / "noskin.glb"))
    with pytest.raises(FileNotFoundError):
        read_rig(tmp_path / "missing.glb")
    b, _, _ = two_bone_rig()
    b.json["extensionsRequired"] = ["EXT_unknown"]
    with pytest.raises(GltfError, match="EXT_unknown"):
        read_rig(b.write_glb(tmp_path / "ext.glb"))


def test_draco_primitive(tmp_path):
    dracopy = pytest.importorskip("DracoPy")
    b, v, _ = two_bone_rig()
    prim = b.json["meshes"][0]["primitives"][0]
    tri = np.array([[0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]])
    data = dracopy.encode(v.astype(np.float32), tri, quantization_bits=16)
    while len(b.bin) % 4:
        b.bin.append(0)
    off = len(b.bin)
    b.bin += data
    b.json["bufferViews"].append({"buffer": 0, "byteOffset": off, "byteLength": len(data)})
    prim["extensions"] = {
        "KHR_draco_mesh_compression": {
            "bufferView": len(b.json["bufferViews"]) - 1,
            "attributes": {"POSITION": 0},
        }
    }
    # Joints and weights stay plain accessors here; Draco holds the positions and the triangles.
    b.json["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    try:
        r = read_rig(b.write_glb(tmp_path / "draco.glb"))
    except GltfError as exc:  # a decoder that needs every attribute inside Draco says so
        pytest.skip(str(exc))
    assert len(r.faces) == 8
    np.testing.assert_allclose(np.sort(r.vertices, axis=0), np.sort(v, axis=0), atol=1e-3)


def test_meshio_reads_a_mixamo_style_glb_upright_in_metres(tmp_path):
    from zptlib.io import meshio

    arm = {"rotation": quat([1, 0, 0], -90).tolist(), "scale": [0.01, 0.01, 0.01]}
    b, v, _ = two_bone_rig(arm, unit=100.0)
    # The bar is modelled along +Z in centimetres (Blender's Z-up, facing -Y, through an FBX): the
    # armature's -90 degrees about X (y' = z, z' = -y) stands it up along +Y.
    v_zup = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
    b.bin[: v.size * 4] = v_zup.astype(np.float32).tobytes()
    path = b.write_glb(tmp_path / "mixamo.glb")
    loaded = meshio.load_mesh(path)
    assert np.ptp(loaded.vertices[:, 1]) == pytest.approx(2.0, rel=1e-5)  # 2 m tall, +Y up
    assert loaded.vertices[:, 1].min() == pytest.approx(0.0, abs=1e-6)
    assert any("rigged glTF" in n for n in loaded.notes)


def test_meshio_reads_draco_static(tmp_path):
    dracopy = pytest.importorskip("DracoPy")
    from tests.gltf_helpers import GltfBuilder
    from zptlib.io import meshio

    rng = np.random.default_rng(0)
    v = rng.normal(size=(40, 3)).astype(np.float32)
    import trimesh

    hull = trimesh.convex.convex_hull(v)
    data = dracopy.encode(np.asarray(hull.vertices, np.float32), np.asarray(hull.faces), quantization_bits=16)
    b = GltfBuilder()
    b.bin += data
    b.json["bufferViews"].append({"buffer": 0, "byteOffset": 0, "byteLength": len(data)})
    n = len(hull.vertices)
    b.json["accessors"] = [
        {"componentType": 5126, "count": n, "type": "VEC3"},
        {"componentType": 5125, "count": 3 * len(hull.faces), "type": "SCALAR"},
    ]
    prim = {"attributes": {"POSITION": 0}, "indices": 1,
            "extensions": {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}}  # fmt: skip
    b.json.update(meshes=[{"primitives": [prim]}], nodes=[{"mesh": 0}], scenes=[{"nodes": [0]}], scene=0,
                  extensionsUsed=["KHR_draco_mesh_compression"], extensionsRequired=["KHR_draco_mesh_compression"])  # fmt: skip
    loaded = meshio.load_mesh(b.write_glb(tmp_path / "draco.glb"))
    assert len(loaded.faces) == len(hull.faces)
    assert np.abs(np.sort(loaded.vertices, 0) - np.sort(hull.vertices, 0)).max() < 1e-3


def test_vrm0_avatar_faces_minus_z_and_loads_as_a_mesh(tmp_path):
    from zptlib.io import meshio

    b, v, n = two_bone_rig()
    b.json["extensions"] = {"VRM": {"humanoid": {"humanBones": [{"bone": "hips", "node": n["root"]}]}}}
    b.json["extensionsUsed"] = ["VRM"]
    path = b.write_glb(tmp_path / "avatar.vrm")
    r = read_rig(path)
    assert r.forward == "-z" and any("VRM 0.x" in s for s in r.notes)
    loaded = meshio.load_mesh(path)
    np.testing.assert_allclose(loaded.vertices, v, atol=1e-6)
    assert not any("extension" in s for s in loaded.notes)  # a .vrm holding a GLB is no mismatch


def test_meshopt_compressed_positions_through_the_reader(tmp_path):
    import base64

    from tests.test_gltf_compression import encode_attributes

    b, v, _ = two_bone_rig()
    raw = v.astype(np.float32)
    stream = encode_attributes(np.frombuffer(raw.tobytes(), np.uint8).reshape(len(raw), 12))
    # The compressed stream in buffer 1; the position view keeps its place in buffer 0 as the
    # uncompressed fallback (EXT_meshopt_compression), which the reader never reads.
    b.extra_buffers.append(
        {
            "byteLength": len(stream),
            "uri": "data:application/octet-stream;base64," + base64.b64encode(stream).decode(),
        }
    )
    acc = b.json["accessors"][b.json["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    view = b.json["bufferViews"][acc["bufferView"]]
    view["byteStride"] = 12
    view["extensions"] = {"EXT_meshopt_compression": {
        "buffer": 1, "byteOffset": 0, "byteLength": len(stream), "byteStride": 12, "count": len(raw),
        "mode": "ATTRIBUTES", "filter": "NONE"}}  # fmt: skip
    b.bin[view["byteOffset"] : view["byteOffset"] + view["byteLength"]] = bytes(
        view["byteLength"]
    )  # zeroed fallback
    b.json["extensionsUsed"] = ["EXT_meshopt_compression"]
    r = read_rig(b.write_glb(tmp_path / "meshopt.glb"))
    np.testing.assert_allclose(r.vertices, v, atol=1e-6)


def test_two_skins_share_a_joint(tmp_path):
    # A body skinned to both joints and a hat in a second skin on the child joint alone (its own
    # inverse bind matrix): one joint list, each primitive posed by its own skin.
    b, v, n = two_bone_rig()
    hat = np.array([[0, 2.1, 0], [0.1, 2.1, 0], [0, 2.2, 0.1]], np.float32)
    pos = b.accessor(hat)
    ja = b.accessor(np.zeros((3, 4), np.uint8))
    wa = b.accessor(np.tile(np.array([1, 0, 0, 0], np.float32), (3, 1)))
    ibm = np.eye(4, dtype=np.float32)[None].copy()
    ibm[0, 1, 3] = -1.0
    ia = b.accessor(ibm.transpose(0, 2, 1).reshape(-1, 16), width=16)
    b.json["meshes"].append(
        {"primitives": [{"attributes": {"POSITION": pos, "JOINTS_0": ja, "WEIGHTS_0": wa}}]}
    )
    b.json["skins"].append({"joints": [n["child"]], "inverseBindMatrices": ia})
    b.json["nodes"].append({"name": "hat", "mesh": 1, "skin": 1})
    b.json["scenes"][0]["nodes"].append(len(b.json["nodes"]) - 1)
    _add_clip(b, n["child"], "rotation", [0.0], [quat([0, 0, 1], 90)])
    r = read_rig(b.write_glb(tmp_path / "two_skins.glb"))
    assert r.num_joints == 2 and len(r.vertices) == 11
    np.testing.assert_allclose(r.vertices[8:], hat, atol=1e-6)
    posed = r.posed("clip", [0.0])[0]
    g = trs_matrix([0, 1, 0], quat([0, 0, 1], 90), np.ones(3))
    np.testing.assert_allclose(posed[:8], _lbs_two_bone(v, g), atol=1e-5)
    want_hat = (hat - [0, 1, 0]) @ _rot([0, 0, 1], 90).T + [0, 1, 0]
    np.testing.assert_allclose(posed[8:], want_hat, atol=1e-5)
