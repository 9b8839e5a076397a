"""zptlib.io.skinned_gltf and zptlib.io.bvh_write: a rigged character out as a skinned GLB and as BVH.

Checked against independent readers: the kit's rigged-glTF reader (zptlib.io.gltf_rig.read_rig, which
poses a file's clips from its nodes, skin and animations), the file parsed here by hand against the
glTF 2.0 rules, the Khronos glTF validator (npm gltf-validator under node, tools/gltf/) and the BVH
reader (zptlib.io.bvh.read_bvh). The numpy skinning (pose_skinned) is checked against a slow
per-vertex reference written with scipy's rotations.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from zptlib.core.skeleton import HUMAN
from zptlib.io.bvh import read_bvh
from zptlib.io.bvh_write import write_skeletal_bvh
from zptlib.io.export import write_animated_glb
from zptlib.io.gltf_rig import read_rig
from zptlib.io.skinned_gltf import (
    SkeletalClip,
    SkinnedMesh,
    clip_world_transforms,
    pose_skinned,
    write_skinned_glb,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
UBYTE, USHORT, UINT, FLOAT = 5121, 5123, 5125, 5126
DTYPE = {UBYTE: "<u1", USHORT: "<u2", UINT: "<u4", FLOAT: "<f4"}
WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}
#: Validator messages accepted on the kit's files: none (it reports no error, warning, info or hint).
ACCEPTED_VALIDATOR_CODES: set[str] = set()


# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------


def tube(n_rings: int, n_seg: int, n_joints: int, *, length: float = 1.0, radius: float = 0.1, branch=False):
    """A tube along +Y skinned to a chain of joints (Gaussian falloff, top 4, renormalised).

    ``branch``: the last two joints hang off joint 1 instead of continuing the chain (a tree, and a
    joint order that is not the BVH's depth-first one)."""
    y = np.linspace(0.0, length, n_rings)
    a = np.linspace(0.0, 2 * np.pi, n_seg, endpoint=False)
    verts = np.stack(
        [
            np.repeat(radius * np.cos(a)[None], n_rings, 0),
            np.repeat(y[:, None], n_seg, 1),
            np.repeat(radius * np.sin(a)[None], n_rings, 0),
        ],
        axis=-1,
    ).reshape(-1, 3)
    r = np.arange(n_rings - 1)[:, None] * n_seg
    s = np.arange(n_seg)[None]
    v00, v01 = r + s, r + (s + 1) % n_seg
    v10, v11 = v00 + n_seg, v01 + n_seg
    faces = np.concatenate(
        [np.stack([v00, v11, v01], -1).reshape(-1, 3), np.stack([v00, v10, v11], -1).reshape(-1, 3)]
    )
    jy = np.linspace(0.0, length, n_joints)
    joints = np.stack([np.zeros(n_joints), jy, np.zeros(n_joints)], axis=1)
    parents = np.arange(-1, n_joints - 1)
    if branch and n_joints >= 5:
        parents[-2] = 1
        joints[-2] = joints[1] + (0.3, 0.05, 0.0)
        joints[-1] = joints[-2] + (0.2, 0.0, 0.0)
    d = np.abs(verts[:, 1:2] - jy[None])
    w = np.exp(-((d / (length / max(n_joints - 1, 1))) ** 2))
    k = min(4, n_joints)
    top = np.argsort(-w, axis=1, kind="stable")[:, :k]
    tw = np.take_along_axis(w, top, 1)
    tw /= tw.sum(1, keepdims=True)
    top = np.pad(top, ((0, 0), (0, 4 - k)))
    tw = np.pad(tw, ((0, 0), (0, 4 - k)))
    names = tuple(f"bone_{j}" for j in range(n_joints))
    return SkinnedMesh(verts, faces, names, parents, joints, top, tw, name="tube")


def smooth_clip(
    name: str, n_frames: int, n_joints: int, *, fps: float = 30.0, seed: int = 0, amp: float = 0.6
):
    """Smooth random local rotations (sums of sines of the rotation vector) and root motion."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None, None] / fps
    rv = np.zeros((n_frames, n_joints, 3))
    for _ in range(3):
        f = rng.uniform(0.3, 1.5, size=(1, n_joints, 3))
        ph = rng.uniform(0, 2 * np.pi, size=(1, n_joints, 3))
        rv += amp / 3 * rng.normal(size=(1, n_joints, 3)) * np.sin(2 * np.pi * f * t + ph)
    q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(n_frames, n_joints, 4)
    root = 0.1 * np.sin(2 * np.pi * 0.5 * t[:, 0] + rng.uniform(0, 6, size=(1, 3)))
    return SkeletalClip(name, q, root, fps)


def human(avatar):
    """The average human as a SkinnedMesh: weights cut to the top 4 and renormalised."""
    w = avatar.weights.astype(np.float64)
    top = np.argsort(-w, axis=1, kind="stable")[:, :4]
    tw = np.take_along_axis(w, top, axis=1)
    tw /= tw.sum(axis=1, keepdims=True)
    return SkinnedMesh(
        avatar.vertices, avatar.faces, HUMAN.joint_names, HUMAN.parents, avatar.joints, top, tw
    )


def slow_pose(mesh: SkinnedMesh, clip: SkeletalClip, frame: int) -> np.ndarray:
    """Per-vertex LBS the obvious way: each influence's joint transform composed up its chain."""
    rot = Rotation.from_quat(clip.rotations[frame]).as_matrix()

    def world(j: int) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3] = rot[j]
        p = mesh.parents[j]
        if p < 0:
            m[:3, 3] = mesh.rest_joints[j] + clip.root_translation[frame]
            return m
        m[:3, 3] = mesh.rest_joints[j] - mesh.rest_joints[p]
        return world(p) @ m

    cache = {j: world(j) for j in range(mesh.num_joints)}
    out = np.zeros((mesh.num_vertices, 3))
    for i in range(mesh.num_vertices):
        v = np.append(mesh.vertices[i], 1.0)
        for k in range(4):
            j = int(mesh.skin_joints[i, k])
            ibm = np.eye(4)
            ibm[:3, 3] = -mesh.rest_joints[j]
            out[i] += mesh.skin_weights[i, k] * (cache[j] @ ibm @ v)[:3]
    return out


def parse_glb(path: Path):
    """(json, bin) of a GLB, checking the header and chunk framing."""
    data = path.read_bytes()
    magic, version, total = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, total) == (b"glTF", 2, len(data))
    jlen, jtype = struct.unpack_from("<II", data, 12)
    assert jtype == 0x4E4F534A and jlen % 4 == 0
    doc = json.loads(data[20 : 20 + jlen])
    blen, btype = struct.unpack_from("<II", data, 20 + jlen)
    assert btype == 0x004E4942 and blen % 4 == 0 and 28 + jlen + blen == len(data)
    return doc, data[28 + jlen :]


def accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    width = WIDTH[acc["type"]]
    dt = np.dtype(DTYPE[acc["componentType"]])
    start = view["byteOffset"] + acc.get("byteOffset", 0)
    stride = view.get("byteStride", dt.itemsize * width)
    assert stride == dt.itemsize * width  # tightly packed
    n = acc["count"] * width
    assert start + n * dt.itemsize <= view["byteOffset"] + view["byteLength"]
    return np.frombuffer(binary, dtype=dt, count=n, offset=start).reshape(acc["count"], width)


def validator_module():
    """benchmarks/validate_gltf.py as a module (benchmarks/ is no package)."""
    spec = importlib.util.spec_from_file_location(
        "validate_gltf", REPO_ROOT / "benchmarks" / "validate_gltf.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def human_file(avatar, tmp_path_factory):
    """The average human with two clips (30 fps and 24 fps), written once."""
    mesh = human(avatar)
    clips = [
        smooth_clip("wave", 12, HUMAN.num_joints, fps=30.0, seed=1),
        smooth_clip("sway", 9, HUMAN.num_joints, fps=24.0, seed=2, amp=1.2),
    ]
    path = write_skinned_glb(tmp_path_factory.mktemp("skinned") / "human.glb", mesh, clips)
    return mesh, clips, path


# --------------------------------------------------------------------------------------------------
# Round trip through the kit's rig reader
# --------------------------------------------------------------------------------------------------


def test_human_round_trip_through_read_rig(human_file):
    mesh, clips, path = human_file
    rig = read_rig(path)
    assert rig.notes == ()  # nothing fixed, nothing ignored
    assert rig.joint_names == HUMAN.joint_names
    np.testing.assert_array_equal(rig.parents, HUMAN.parents)
    np.testing.assert_array_equal(rig.faces, mesh.faces)
    size = float(np.ptp(mesh.vertices, axis=0).max())
    # Rest vertices and joints: float32 in the file, so ~1e-7 relative.
    assert np.abs(rig.vertices - mesh.vertices).max() <= 1e-6 * size
    assert np.abs(rig.rest_joints[:, :3, 3] - mesh.rest_joints).max() <= 1e-6 * size
    np.testing.assert_allclose(rig.rest_joints[:, :3, :3], np.broadcast_to(np.eye(3), (21, 3, 3)), atol=0)
    dense = np.zeros((mesh.num_vertices, mesh.num_joints))
    np.add.at(dense, (np.arange(mesh.num_vertices)[:, None], mesh.skin_joints), mesh.skin_weights)
    np.testing.assert_allclose(rig.joint_weights(), dense, atol=1e-6)

    assert [c.name for c in rig.clips] == ["wave", "sway"]
    for clip in clips:
        rc = rig.clip(clip.name)
        assert {len(ch.times) for ch in rc.channels} == {clip.num_frames}
        assert len(rc.channels) == mesh.num_joints + 1  # a rotation per joint, the root's translation
        assert rc.duration == pytest.approx(clip.duration, rel=1e-6)
        assert len(rc.frame_times(clip.fps)) == clip.num_frames
        # The clip's own rate (its extras.fps, agreeing with its key times) is the default grid.
        assert rc.fps == clip.fps
        np.testing.assert_allclose(rc.frame_times(), clip.times, rtol=0, atol=1e-12)
        posed = rig.posed(clip.name, clip.times)
        ref = np.stack([pose_skinned(mesh, clip, k) for k in range(clip.num_frames)])
        err = np.abs(posed - ref).max()
        assert err < 1e-3  # the bound: 1 mm at 1 m
        assert err < 1e-5  # what float32 gives
        # The reader's joints follow the clip's forward kinematics too.
        world = rig.joint_world(clip.name, clip.times)
        fk = clip_world_transforms(mesh.parents, mesh.rest_joints, clip)
        assert np.abs(world - fk).max() < 1e-5


def _without_extras(path: Path, out: Path) -> Path:
    """A copy of a GLB whose animations carry no ``extras`` (the fps then only in the key times)."""
    data = path.read_bytes()
    n_json = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + n_json])
    for a in doc["animations"]:
        a.pop("extras")
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    rest = data[20 + n_json :]
    header = struct.pack("<III", 0x46546C67, 2, 20 + len(js) + len(rest))
    out.write_bytes(header + struct.pack("<II", len(js), 0x4E4F534A) + js + rest)
    return out


def test_clips_at_24_and_30_fps_read_back_with_their_fps(human_file, tmp_path):
    """A GLB with a 30 fps and a 24 fps clip: each reads back at its rate, from ``extras.fps`` or,
    without it, from the float32 key times alone; a rig clip drives a transfer at that rate."""
    from zptlib.io.rig_motion import list_clips, rig_joints

    _, clips, path = human_file
    bare = _without_extras(path, tmp_path / "bare.glb")
    for p in (path, bare):
        rig = read_rig(p)
        assert rig.notes == ()
        for clip in clips:
            rc = rig.clip(clip.name)
            assert rc.fps == clip.fps and len(rc.frame_times()) == clip.num_frames
            assert rig.posed(clip.name).shape[0] == clip.num_frames  # the default grid: its frames
    info = {c.name: c for c in list_clips(path)}
    assert {n: (c.fps, c.frames) for n, c in info.items()} == {"wave": (30.0, 12), "sway": (24.0, 9)}
    for clip in clips:
        j = rig_joints(path, clip.name)
        assert j.fps == clip.fps and j.positions.shape[0] == clip.num_frames
    assert rig_joints(path, "sway", fps=48.0).positions.shape[0] == 17  # resampled on request


def test_tree_order_wide_joints_and_indices(tmp_path):
    """70k vertices (uint32 indices), 300 joints (JOINTS_0 as UNSIGNED_SHORT), a branching tree."""
    mesh = tube(700, 100, 4, length=3.0)
    clip = smooth_clip("bend", 2, 4, seed=3)
    path = write_skinned_glb(tmp_path / "big.glb", mesh, [clip])
    doc, binary = parse_glb(path)
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["accessors"][prim["indices"]]["componentType"] == UINT
    np.testing.assert_array_equal(accessor(doc, binary, prim["indices"]).reshape(-1, 3), mesh.faces)
    assert np.abs(read_rig(path).posed("bend", clip.times)[1] - pose_skinned(mesh, clip, 1)).max() < 1e-5

    mesh = tube(600, 4, 300, length=3.0)
    clip = smooth_clip("wiggle", 3, 300, seed=3, amp=0.05)
    path = write_skinned_glb(tmp_path / "wide.glb", mesh, [clip])
    doc, binary = parse_glb(path)
    prim = doc["meshes"][0]["primitives"][0]
    assert doc["accessors"][prim["attributes"]["JOINTS_0"]]["componentType"] == USHORT
    assert doc["accessors"][prim["indices"]]["componentType"] == USHORT
    used = np.where(mesh.skin_weights > 0, mesh.skin_joints, 0)
    np.testing.assert_array_equal(accessor(doc, binary, prim["attributes"]["JOINTS_0"]), used)
    rig = read_rig(path)
    posed = rig.posed("wiggle", clip.times)
    for k in range(clip.num_frames):
        assert np.abs(posed[k] - pose_skinned(mesh, clip, k)).max() < 1e-5

    small = tube(12, 8, 6, branch=True)
    clip = smooth_clip("branchy", 5, 6, seed=4)
    path = write_skinned_glb(tmp_path / "branch.glb", small, [clip])
    rig = read_rig(path)
    np.testing.assert_array_equal(rig.parents, small.parents)
    posed = rig.posed("branchy", clip.times)
    for k in range(clip.num_frames):
        assert np.abs(posed[k] - pose_skinned(small, clip, k)).max() < 1e-6


def test_quaternion_sign_flips_play_the_short_way(tmp_path):
    """q and -q are one rotation: the file keeps consecutive keys on one hemisphere, so sampling
    between keys (the reader's slerp, or a componentwise lerp) turns by the small angle."""
    mesh = tube(10, 8, 3)
    clip = smooth_clip("flip", 4, 3, seed=5, amp=0.2)
    q = np.array(clip.rotations)
    q[1::2] *= -1
    flipped = SkeletalClip("flip", q, clip.root_translation, clip.fps)
    path = write_skinned_glb(tmp_path / "flip.glb", mesh, [flipped])
    doc, binary = parse_glb(path)
    for ch in doc["animations"][0]["channels"]:
        if ch["target"]["path"] == "rotation":
            keys = accessor(doc, binary, doc["animations"][0]["samplers"][ch["sampler"]]["output"])
            assert (np.sum(keys[1:] * keys[:-1], axis=1) > 0).all()
    rig = read_rig(path)
    mid = (np.arange(3) + 0.5) / clip.fps
    plain = read_rig(write_skinned_glb(tmp_path / "plain.glb", mesh, [clip]))
    np.testing.assert_allclose(rig.posed("flip", mid), plain.posed("flip", mid), atol=1e-6)


def test_rest_clip_and_no_clips(tmp_path):
    mesh = tube(10, 8, 4)
    rest = SkeletalClip("rest", np.tile([0.0, 0.0, 0.0, 1.0], (1, 4, 1)), np.zeros((1, 3)))
    np.testing.assert_allclose(pose_skinned(mesh, rest, 0), mesh.vertices, atol=1e-12)
    path = write_skinned_glb(tmp_path / "still.glb", mesh)
    doc, _ = parse_glb(path)
    assert "animations" not in doc
    rig = read_rig(path)
    assert rig.clips == ()
    np.testing.assert_allclose(rig.vertices, mesh.vertices, atol=1e-7)
    path = write_skinned_glb(tmp_path / "rest.glb", mesh, [rest])  # one key: a valid clip of length 0
    assert read_rig(path).clip("rest").duration == 0.0


def test_pose_skinned_matches_slow_reference():
    mesh = tube(9, 6, 6, branch=True)
    clip = smooth_clip("ref", 4, 6, seed=6, amp=1.5)
    for k in range(clip.num_frames):
        np.testing.assert_allclose(pose_skinned(mesh, clip, k), slow_pose(mesh, clip, k), atol=1e-12)
    with pytest.raises(ValueError, match="outside"):
        pose_skinned(mesh, clip, 4)
    with pytest.raises(ValueError, match="3 joints|joints"):
        pose_skinned(mesh, smooth_clip("short", 2, 3), 0)


# --------------------------------------------------------------------------------------------------
# The file's layout, by hand
# --------------------------------------------------------------------------------------------------


def test_layout_follows_the_spec(human_file):
    mesh, clips, path = human_file
    doc, binary = parse_glb(path)
    assert doc["asset"]["version"] == "2.0" and doc["asset"]["generator"].startswith("zpt-kit")
    for view in doc["bufferViews"]:
        assert view["byteOffset"] % 4 == 0
        assert view["byteOffset"] + view["byteLength"] <= doc["buffers"][0]["byteLength"]
    n_j = mesh.num_joints
    nodes = doc["nodes"]
    assert [n["name"] for n in nodes[:n_j]] == list(HUMAN.joint_names)
    assert nodes[n_j] == {"name": "character", "mesh": 0, "skin": 0}  # no transform of its own
    assert doc["scenes"][doc["scene"]]["nodes"] == [0, n_j]
    for j in range(n_j):
        assert set(nodes[j]) <= {"name", "translation", "children"}  # rest orientation: identity
        p = HUMAN.parents[j]
        want = mesh.rest_joints[j] - (mesh.rest_joints[p] if p >= 0 else 0.0)
        np.testing.assert_allclose(nodes[j]["translation"], want, atol=1e-6)
        assert nodes[j].get("children", []) == [int(c) for c in np.flatnonzero(HUMAN.parents == j)]
    skin = doc["skins"][0]
    assert skin["joints"] == list(range(n_j)) and skin["skeleton"] == 0
    ibm = accessor(doc, binary, skin["inverseBindMatrices"]).reshape(n_j, 4, 4).transpose(0, 2, 1)
    want = np.tile(np.eye(4), (n_j, 1, 1))
    want[:, :3, 3] = -mesh.rest_joints
    np.testing.assert_allclose(ibm, want, atol=1e-6)

    prim = doc["meshes"][0]["primitives"][0]
    assert prim["mode"] == 4 and set(prim["attributes"]) == {"POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0"}
    acc = {k: doc["accessors"][i] for k, i in prim["attributes"].items()}
    assert (acc["JOINTS_0"]["componentType"], acc["JOINTS_0"]["type"]) == (UBYTE, "VEC4")
    assert (acc["WEIGHTS_0"]["componentType"], acc["WEIGHTS_0"]["type"]) == (FLOAT, "VEC4")
    assert doc["accessors"][prim["indices"]]["componentType"] == USHORT  # 13,718 vertices
    for k, i in prim["attributes"].items():
        view = doc["bufferViews"][doc["accessors"][i]["bufferView"]]
        assert view["target"] == 34962 and view["byteStride"] % 4 == 0
    assert doc["bufferViews"][doc["accessors"][prim["indices"]]["bufferView"]]["target"] == 34963
    pos = accessor(doc, binary, prim["attributes"]["POSITION"])
    assert acc["POSITION"]["min"] == pos.min(0).tolist() and acc["POSITION"]["max"] == pos.max(0).tolist()
    nrm = accessor(doc, binary, prim["attributes"]["NORMAL"]).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-6)
    w = accessor(doc, binary, prim["attributes"]["WEIGHTS_0"]).astype(np.float64)
    np.testing.assert_allclose(w.sum(1), 1.0, atol=2e-7)
    jo = accessor(doc, binary, prim["attributes"]["JOINTS_0"])
    assert (jo[w == 0] == 0).all()  # unused influences point at joint 0

    assert [a["name"] for a in doc["animations"]] == ["wave", "sway"]
    for anim, clip in zip(doc["animations"], clips):
        assert anim["extras"] == {"fps": clip.fps, "frame_count": clip.num_frames}
        assert len(anim["channels"]) == n_j + 1
        paths = sorted((c["target"]["node"], c["target"]["path"]) for c in anim["channels"])
        assert paths == sorted([(j, "rotation") for j in range(n_j)] + [(0, "translation")])
        for ch in anim["channels"]:
            s = anim["samplers"][ch["sampler"]]
            assert s["interpolation"] == "LINEAR"
            times = doc["accessors"][s["input"]]
            assert times["min"] == [0.0] and times["max"] == [pytest.approx((clip.num_frames - 1) / clip.fps)]
            out = accessor(doc, binary, s["output"])
            if ch["target"]["path"] == "translation":
                np.testing.assert_allclose(out, mesh.rest_joints[0] + clip.root_translation, atol=1e-6)
            else:
                q = clip.rotations[:, ch["target"]["node"]]
                np.testing.assert_allclose(np.abs(np.sum(out * q, axis=1)), 1.0, atol=1e-6)  # same rotation
                assert doc["bufferViews"][doc["accessors"][s["output"]]["bufferView"]].get("target") is None


def test_much_smaller_than_morph_targets(tmp_path):
    """30 frames of a 16,000-vertex character: the skin + clip against the same frames baked as
    morph targets (zptlib.io.export.write_animated_glb, normals on in both)."""
    mesh = tube(160, 100, 12)
    assert mesh.num_vertices == 16_000
    clip = smooth_clip("walk", 30, 12, seed=7)
    skinned = write_skinned_glb(tmp_path / "skinned.glb", mesh, [clip])
    frames = np.stack([pose_skinned(mesh, clip, k) for k in range(30)])
    morph = write_animated_glb(tmp_path / "morph.glb", frames, mesh.faces, rest=mesh.vertices)
    a, b = skinned.stat().st_size, morph.stat().st_size
    print(
        f"30 frames x {mesh.num_vertices} vertices: skinned {a / 1024:.0f} KiB, morph targets {b / 1024:.0f} KiB"
    )
    assert b >= 10 * a
    # Both play the same frames.
    np.testing.assert_allclose(read_rig(skinned).posed("walk", clip.times), frames, atol=1e-5)


# --------------------------------------------------------------------------------------------------
# The Khronos validator
# --------------------------------------------------------------------------------------------------


def test_khronos_validator_reports_nothing(human_file, tmp_path):
    """0 errors and 0 warnings (nor infos or hints) on a file with two clips; the same file with one
    weight broken shows that the validator reads the data."""
    if shutil.which("node") is None:
        pytest.fail(
            "node is not on PATH: this test runs the Khronos glTF validator (tools/gltf/validate.mjs) "
            "under Node.js >= 18; install Node.js and npm, then `npm ci --prefix tools/gltf`"
        )
    vg = validator_module()
    _, _, path = human_file
    doc, _ = parse_glb(path)
    data = bytearray(path.read_bytes())
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"]]
    jlen = struct.unpack_from("<I", data, 12)[0]
    struct.pack_into("<f", data, 28 + jlen + doc["bufferViews"][acc["bufferView"]]["byteOffset"], 0.25)
    broken = tmp_path / "broken.glb"
    broken.write_bytes(bytes(data))

    # Also 300 joints (UNSIGNED_SHORT joints) with a one-key clip, and a rest-only file.
    wide = write_skinned_glb(tmp_path / "wide.glb", tube(40, 4, 300), [smooth_clip("one", 1, 300)])
    still = write_skinned_glb(tmp_path / "still.glb", tube(10, 8, 6, branch=True))

    report = vg.validate(path, broken, wide, still)
    good, bad, *others = report["files"]
    for f in others:
        assert (f["numErrors"], f["numWarnings"], f["numInfos"], f["numHints"]) == (0, 0, 0, 0), f["messages"]
    assert report["validatorVersion"] == "2.0.0-dev.3.10"
    assert good["info"]["animationCount"] == 2 and good["info"]["hasSkins"]
    assert good["info"]["maxInfluences"] == 4
    unexpected = [m for m in good["messages"] if m["code"] not in ACCEPTED_VALIDATOR_CODES]
    assert good["numErrors"] == 0 and good["numWarnings"] == 0, unexpected
    assert unexpected == []
    assert "ACCESSOR_WEIGHTS_NON_NORMALIZED" in {m["code"] for m in bad["messages"]}
    assert bad["numErrors"] >= 1


# --------------------------------------------------------------------------------------------------
# Bad inputs, overwriting
# --------------------------------------------------------------------------------------------------


def _mesh_kwargs():
    m = tube(5, 6, 3)
    return dict(
        vertices=np.array(m.vertices),
        faces=np.array(m.faces),
        joint_names=m.joint_names,
        parents=np.array(m.parents),
        rest_joints=np.array(m.rest_joints),
        skin_joints=np.array(m.skin_joints),
        skin_weights=np.array(m.skin_weights),
    )


def _bad_mesh(case: str) -> dict:
    kw = _mesh_kwargs()
    if case == "vertices shape":
        kw["vertices"] = kw["vertices"][:, :2]
    elif case == "vertices nan":
        kw["vertices"][3, 1] = np.nan
    elif case == "faces range":
        kw["faces"][0, 0] = 999
    elif case == "faces float":
        kw["faces"] = kw["faces"].astype(float)
    elif case == "duplicate names":
        kw["joint_names"] = ("a", "b", "a")
    elif case == "empty name":
        kw["joint_names"] = ("a", "", "c")
    elif case == "parents order":
        kw["parents"] = np.array([-1, 2, 0])
    elif case == "two roots":
        kw["parents"] = np.array([-1, -1, 0])
    elif case == "root not first":
        kw["parents"] = np.array([1, -1, 1])
    elif case == "parents length":
        kw["parents"] = np.array([-1, 0])
    elif case == "rest shape":
        kw["rest_joints"] = kw["rest_joints"][:2]
    elif case == "rest inf":
        kw["rest_joints"][1, 0] = np.inf
    elif case == "joint index":
        kw["skin_joints"][2, 0] = 3
    elif case == "negative joint":
        kw["skin_joints"][2, 0] = -1
    elif case == "weights sum":
        kw["skin_weights"][4] *= 1.01
    elif case == "weights negative":
        kw["skin_weights"][4] = (1.2, -0.2, 0.0, 0.0)
    elif case == "weights nan":
        kw["skin_weights"][4, 0] = np.nan
    elif case == "weights shape":
        kw["skin_weights"] = kw["skin_weights"][:, :3]
    elif case == "duplicate influence":
        kw["skin_joints"][4] = (1, 1, 0, 0)
        kw["skin_weights"][4] = (0.5, 0.5, 0.0, 0.0)
    elif case == "name clash":
        kw["name"] = "bone_1"
    return kw


@pytest.mark.parametrize(
    "case, match",
    [
        ("vertices shape", r"vertices must have shape \(N, 3\)"),
        ("vertices nan", "vertices contains NaN"),
        ("faces range", "face indices out of range"),
        ("faces float", "faces must be integers"),
        ("duplicate names", "duplicate joint names"),
        ("empty name", "non-empty strings"),
        ("parents order", "every parent before its child"),
        ("two roots", "every parent before its child"),
        ("root not first", r"parents\[0\] must be -1"),
        ("parents length", r"parents \(one per joint name\) must have shape \(3,\)"),
        ("rest shape", r"rest_joints must have shape \(3, 3\)"),
        ("rest inf", "rest_joints contains NaN or infinite"),
        ("joint index", r"skin_joints out of range \[0, 3\)"),
        ("negative joint", "skin_joints out of range"),
        ("weights sum", "rows must sum to 1 within 0.0001"),
        ("weights negative", "must be >= 0"),
        ("weights nan", "skin_weights contains NaN"),
        ("weights shape", r"skin_weights \(4 influences per vertex\) must have shape"),
        ("duplicate influence", "lists a joint twice"),
        ("name clash", "also a joint name"),
    ],
)
def test_bad_meshes_are_refused(case, match):
    with pytest.raises(ValueError, match=match):
        SkinnedMesh(**_bad_mesh(case))


def test_small_weight_error_is_renormalised():
    kw = _mesh_kwargs()
    kw["skin_weights"] = kw["skin_weights"] * (1 + 5e-5)
    m = SkinnedMesh(**kw)
    np.testing.assert_allclose(m.skin_weights.sum(1), 1.0, atol=1e-15)
    with pytest.raises(ValueError, match="read-only"):
        m.vertices[0, 0] = 1.0


def test_bad_clips_are_refused(tmp_path):
    q = np.tile([0.0, 0.0, 0.0, 1.0], (2, 3, 1))
    z = np.zeros((2, 3))
    with pytest.raises(ValueError, match="name must be a non-empty string"):
        SkeletalClip("", q, z)
    with pytest.raises(ValueError, match=r"no frames \(T = 0\)"):
        SkeletalClip("a", q[:0], z[:0])
    with pytest.raises(ValueError, match="unit quaternions"):
        SkeletalClip("a", q * 1.01, z)
    with pytest.raises(ValueError, match=r"rotations \(T, J, 4\)"):
        SkeletalClip("a", q[..., :3], z)
    bad = q.copy()
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="rotations contains NaN"):
        SkeletalClip("a", bad, z)
    with pytest.raises(ValueError, match=r"root_translation \(one \(3,\) per frame\)"):
        SkeletalClip("a", q, z[:1])
    with pytest.raises(ValueError, match="fps must be finite and positive"):
        SkeletalClip("a", q, z, fps=0)
    mesh = tube(5, 6, 3)
    ok = SkeletalClip("a", q, z)
    with pytest.raises(ValueError, match="duplicate clip names"):
        write_skinned_glb(tmp_path / "d.glb", mesh, [ok, SkeletalClip("a", q, z)])
    with pytest.raises(ValueError, match="has rotations for 4 joints, the skeleton 3"):
        write_skinned_glb(tmp_path / "j.glb", mesh, [SkeletalClip("b", np.tile(q[:, :1], (1, 4, 1)), z)])
    with pytest.raises(ValueError, match="must end in .glb"):
        write_skinned_glb(tmp_path / "x.gltf", mesh, [ok])
    with pytest.raises(ValueError, match="is a directory"):
        (tmp_path / "dir.glb").mkdir()
        write_skinned_glb(tmp_path / "dir.glb", mesh, [ok], overwrite=True)
    with pytest.raises(ValueError, match="mesh must be a SkinnedMesh"):
        write_skinned_glb(tmp_path / "m.glb", "not a mesh")
    assert not any(p.suffix == ".glb" and p.is_file() for p in tmp_path.iterdir())


def test_never_overwrites_without_asking(tmp_path):
    mesh = tube(5, 6, 3)
    clip = smooth_clip("a", 2, 3)
    path = tmp_path / "out.glb"
    path.write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_skinned_glb(path, mesh, [clip])
    assert path.read_bytes() == b"keep me"
    write_skinned_glb(path, mesh, [clip], overwrite=True)
    assert read_rig(path).clip("a")
    bvh = tmp_path / "out.bvh"
    bvh.write_text("keep me")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_skeletal_bvh(bvh, mesh.joint_names, mesh.parents, mesh.rest_joints, clip)
    assert bvh.read_text() == "keep me"
    write_skeletal_bvh(bvh, mesh.joint_names, mesh.parents, mesh.rest_joints, clip, overwrite=True)
    assert read_bvh(bvh).num_frames == 2


# --------------------------------------------------------------------------------------------------
# BVH out
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("order", ["ZXY", "XYZ"])
def test_bvh_round_trip_human(avatar, tmp_path, order):
    rest = avatar.joints.astype(np.float64) * 100.0  # centimetres, as Mixamo's files
    clip = smooth_clip("dance", 20, HUMAN.num_joints, fps=24.0, seed=8, amp=1.5)
    clip = SkeletalClip(clip.name, clip.rotations, clip.root_translation * 100.0, clip.fps)
    path = write_skeletal_bvh(
        tmp_path / f"dance_{order}.bvh", HUMAN.joint_names, HUMAN.parents, rest, clip, order=order
    )
    bvh = read_bvh(path)
    assert bvh.names == HUMAN.joint_names  # the human's joint order is already depth first
    assert bvh.num_frames == 20 and bvh.fps == pytest.approx(24.0, rel=1e-12)
    assert bvh.channels[0][:3] == ("Xposition", "Yposition", "Zposition") and len(bvh.channels[0]) == 6
    assert all(c == tuple(f"{a}rotation" for a in order) for c in bvh.channels[1:])
    fk = clip_world_transforms(HUMAN.parents, rest, clip)[..., :3, 3]
    assert np.abs(bvh.positions - fk).max() < 1e-4
    local = Rotation.from_quat(clip.rotations.reshape(-1, 4)).as_matrix().reshape(20, 21, 3, 3)
    np.testing.assert_allclose(bvh.rotations, local, atol=1e-6)


def test_bvh_round_trip_tree_in_any_order(tmp_path):
    """A tree whose joint order is not the file's depth-first one (0 1 3 5 2 4)."""
    names = ("root", "left", "right", "left_2", "right_2", "left_3")
    parents = np.array([-1, 0, 0, 1, 2, 3])
    rest = np.random.default_rng(10).normal(size=(6, 3))
    clip = smooth_clip("swing", 6, 6, seed=9, amp=2.0)
    path = write_skeletal_bvh(tmp_path / "tree.bvh", names, parents, rest, clip)
    bvh = read_bvh(path)
    assert bvh.names == ("root", "left", "left_2", "left_3", "right", "right_2")
    idx = [bvh.names.index(n) for n in names]
    np.testing.assert_array_equal(bvh.parents, [-1, 0, 1, 2, 0, 4])
    fk = clip_world_transforms(parents, rest, clip)[..., :3, 3]
    assert np.abs(bvh.positions[:, idx] - fk).max() < 1e-4
    assert set(bvh.end_sites) == {"left_3", "right_2"}  # the leaves, along their bones
    np.testing.assert_allclose(bvh.end_sites["left_3"], 0.25 * (rest[5] - rest[3]), atol=1e-6)


def test_bvh_bad_inputs(tmp_path):
    mesh = tube(5, 6, 3)
    clip = smooth_clip("a", 2, 3)
    args = (mesh.joint_names, mesh.parents, mesh.rest_joints, clip)
    with pytest.raises(ValueError, match="whitespace or braces"):
        write_skeletal_bvh(tmp_path / "a.bvh", ("a b", "c", "d"), *args[1:])
    with pytest.raises(ValueError, match="every parent before its child"):
        write_skeletal_bvh(tmp_path / "a.bvh", args[0], np.array([-1, 2, 0]), *args[2:])
    with pytest.raises(ValueError, match="order must be a permutation"):
        write_skeletal_bvh(tmp_path / "a.bvh", *args, order="XXY")
    with pytest.raises(ValueError, match="must end in .bvh"):
        write_skeletal_bvh(tmp_path / "a.txt", *args)
    with pytest.raises(ValueError, match="has 4 joints, the skeleton 3"):
        write_skeletal_bvh(tmp_path / "a.bvh", *args[:3], smooth_clip("b", 2, 4))
    with pytest.raises(ValueError, match="not leaves"):
        write_skeletal_bvh(tmp_path / "a.bvh", *args, end_sites={"bone_0": (0, 1, 0)})
    assert not (tmp_path / "a.bvh").exists()
