"""Reading user meshes (zptlib.io.meshio): formats, scenes, bad input, frame detection, fitting copy."""

import hashlib
import struct

import numpy as np
import pytest
import trimesh

from tests.mesh_helpers import axis_rotations
from zptlib.io import meshio
from zptlib.io.meshio import load_mesh, prepare_for_fit, to_canonical

FORMATS = ("obj", "ply", "stl", "off", "glb", "gltf")


ROTATIONS = axis_rotations()
#: Z up, facing -Y (Blender's front view): canonical (x, y, z) -> file (x, -z, y).
Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: X up, facing -Z: canonical up +Y -> file +X, forward +Z -> file -Z.
X_UP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: Y up but facing -Z (turned around).
BACKWARDS = np.diag([-1.0, 1.0, -1.0])


def _toy_character() -> tuple[np.ndarray, np.ndarray]:
    """A T-posed blocky biped in the canonical frame (metres): legs, feet pointing +Z, torso,
    arms along X, a round head; its arm span (1.7 m) equals its height."""
    parts = [
        trimesh.creation.box((0.12, 0.8, 0.14), trimesh.transformations.translation_matrix((x, 0.4, 0)))
        for x in (-0.12, 0.12)
    ]
    parts += [
        trimesh.creation.box((0.12, 0.06, 0.26), trimesh.transformations.translation_matrix((x, 0.03, 0.07)))
        for x in (-0.12, 0.12)
    ]
    parts.append(
        trimesh.creation.box((0.4, 0.6, 0.22), trimesh.transformations.translation_matrix((0, 1.1, 0)))
    )
    parts.append(
        trimesh.creation.box((1.7, 0.1, 0.1), trimesh.transformations.translation_matrix((0, 1.33, 0)))
    )
    head = trimesh.creation.icosphere(subdivisions=2, radius=0.13)
    head.apply_translation((0, 1.57, 0))
    parts.append(head)
    mesh = trimesh.util.concatenate(parts)
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write(mesh: trimesh.Trimesh, path) -> None:
    if path.suffix == ".gltf":
        # One self-contained file: buffers embedded, no side files to leave behind.
        files = trimesh.exchange.gltf.export_gltf(trimesh.Scene(mesh), embed_buffers=True)
        path.write_bytes(files["model.gltf"])
    else:
        mesh.export(path)


def _centred(v: np.ndarray) -> np.ndarray:
    """Canonical vertices with x and z centred on the bounding box (the frame's convention)."""
    out = v.astype(np.float64).copy()
    lo, hi = out.min(0), out.max(0)
    out[:, [0, 2]] -= (lo + hi)[[0, 2]] / 2
    return out


# --------------------------------------------------------------------------------------------------
# Formats
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip_per_format(tmp_path, fmt):
    v, f = _toy_character()
    path = tmp_path / f"toy.{fmt}"
    _write(trimesh.Trimesh(v, f, process=False), path)
    before = _digest(path)
    m = load_mesh(path)
    assert _digest(path) == before
    assert m.format == fmt and m.path == path
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    assert len(m.faces) == len(f)
    # STL and glTF store float32, trimesh writes OBJ and OFF with 8 decimals, PLY as float64.
    tol = {"ply": 1e-12, "obj": 1e-7, "off": 1e-7}.get(fmt, 1e-6)
    if fmt == "stl":
        assert len(m.vertices) == 3 * len(f)  # no shared vertices in STL
        np.testing.assert_allclose(m.vertices[m.faces], v[f], atol=tol)
    else:
        assert len(m.vertices) == len(v)
        np.testing.assert_allclose(m.vertices, v, atol=tol)
        np.testing.assert_array_equal(m.faces, f)


def test_obj_keeps_file_vertex_order_polygons_and_negative_indices(tmp_path):
    text = (
        "mtllib missing.mtl\no first\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvn 0 0 1\n"
        "usemtl a\nf 1/1/1 2/2/1 3/1/1 4/2/1\no second\nv 0 0 1\nv 1 0 1 0.5 0.5 0.5\nusemtl b\n"
        "f -2 -1 1\nf 6//1 5//1 2//1\n"
    )
    path = tmp_path / "order.obj"
    path.write_text(text)
    m = load_mesh(path)
    np.testing.assert_array_equal(
        m.vertices, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1]]
    )
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [0, 2, 3], [4, 5, 0], [5, 4, 1]])
    assert any("fan-triangulated" in n for n in m.notes)


def test_trimesh_objects_are_accepted():
    v, f = _toy_character()
    m = load_mesh(trimesh.Trimesh(v, f, process=False))
    assert m.path is None and m.format == "trimesh"
    np.testing.assert_array_equal(m.vertices, v)
    np.testing.assert_array_equal(m.faces, f)


def test_glb_scene_nodes_are_merged_with_their_transforms(tmp_path):
    box = trimesh.creation.box((1.0, 2.0, 3.0))
    ball = trimesh.creation.icosphere(subdivisions=1, radius=0.5)
    t_box = trimesh.transformations.translation_matrix((5.0, 0.0, 0.0))
    t_ball = trimesh.transformations.rotation_matrix(np.pi / 2, (0, 0, 1)) @ np.diag([2.0, 2.0, 2.0, 1.0])
    t_ball[:3, 3] = (0.0, 3.0, -1.0)
    scene = trimesh.Scene()
    scene.add_geometry(box, node_name="box", geom_name="box", transform=t_box)
    scene.add_geometry(ball, node_name="ball", geom_name="ball", transform=t_ball)
    path = tmp_path / "scene.glb"
    scene.export(path)
    m = load_mesh(path)
    assert len(m.vertices) == len(box.vertices) + len(ball.vertices)
    assert len(m.faces) == len(box.faces) + len(ball.faces)
    assert any("merged 2 scene meshes" in n for n in m.notes)
    expected = {
        "box": trimesh.transform_points(box.vertices, t_box)[box.faces],
        "ball": trimesh.transform_points(ball.vertices, t_ball)[ball.faces],
    }
    got = m.vertices[m.faces]
    # The nodes come out in the scene graph's order, which the GLB writer may choose.
    first = "box" if np.allclose(got[: len(box.faces)].mean((0, 1)), expected["box"].mean((0, 1))) else "ball"
    order = [first, "ball" if first == "box" else "box"]
    np.testing.assert_allclose(got, np.concatenate([expected[k] for k in order]), atol=1e-5)
    # The in-memory scene gives the same merged mesh.
    s = load_mesh(scene)
    assert len(s.vertices) == len(m.vertices)


def test_extension_that_disagrees_with_content_is_read_by_content(tmp_path):
    v, f = _toy_character()
    path = tmp_path / "really_a_ply.stl"
    path.write_bytes(trimesh.Trimesh(v, f, process=False).export(file_type="ply"))
    before = _digest(path)
    m = load_mesh(path)
    assert m.format == "ply"
    assert any("content is PLY" in n for n in m.notes)
    np.testing.assert_allclose(m.vertices, v, atol=1e-9)
    assert _digest(path) == before


# --------------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------------


def _bad_files(tmp_path):
    rng = np.random.default_rng(0)
    cases = {}

    def put(name, data, match):
        p = tmp_path / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        cases[name] = (p, match)

    put("empty.obj", b"", "empty")
    put("notes.obj", "shopping list\neggs\nmilk\n", "no vertices found")
    put("noise.obj", rng.bytes(4000), "no vertices found|not a vertex|not a face")
    put("noise.stl", rng.bytes(4000), "could not be read|no mesh geometry")
    put("noise.ply", rng.bytes(4000), "could not be read|no mesh geometry")
    put("noise.glb", rng.bytes(4000), "could not be read|no mesh geometry")
    put("model.fbx", "Kaydara FBX Binary", r"unsupported mesh format '\.fbx'.*\.obj, \.ply")
    put("cloud.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\n", "point cloud")
    put("cloud.ply", trimesh.PointCloud(rng.random((20, 3))).export(file_type="ply"), "point cloud")
    put("nan.obj", "v 0 0 0\nv 1 0 nan\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n", "NaN or infinite")
    put("inf.obj", "v 0 0 0\nv 1 0 inf\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\n", "NaN or infinite")
    put("triangle.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "only 3 vertices")
    put("line.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3\nf 2 3 4\n", "zero extent along two axes")
    put("slivers.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 1 2\nf 3 3 4\n", "every face has zero area")
    put("bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\n", "out of range")
    return cases


BAD_NAMES = (
    "empty.obj notes.obj noise.obj noise.stl noise.ply noise.glb model.fbx cloud.obj cloud.ply "
    "nan.obj inf.obj triangle.obj line.obj slivers.obj bad_index.obj"
).split()


@pytest.mark.parametrize("name", BAD_NAMES)
def test_bad_input_raises_clear_error_and_leaves_file_alone(tmp_path, name):
    path, match = _bad_files(tmp_path)[name]
    before = _digest(path)
    with pytest.raises(ValueError, match=match) as err:
        load_mesh(path)
    assert name in str(err.value)  # the message names the file
    assert _digest(path) == before


def test_missing_file_and_wrong_source_type(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        load_mesh(tmp_path / "nope.obj")
    with pytest.raises(ValueError, match="expected a path"):
        load_mesh(42)
    with pytest.raises(ValueError, match="directory"):
        load_mesh(tmp_path)


def test_binary_stl_is_sniffed_even_with_a_solid_header(tmp_path):
    v, f = _toy_character()
    data = bytearray(trimesh.Trimesh(v, f, process=False).export(file_type="stl"))
    data[:5] = b"solid"  # some exporters write this into binary headers
    path = tmp_path / "tricky.obj"
    path.write_bytes(bytes(data))
    assert struct.unpack("<I", data[80:84])[0] == len(f)
    m = load_mesh(path)
    assert m.format == "stl" and len(m.faces) == len(f)


# --------------------------------------------------------------------------------------------------
# Canonical frame
# --------------------------------------------------------------------------------------------------


def _check_recovers(v, f, rotation, *, scale=100.0, offset=(12.0, -30.0, 7.0), **kw):
    """Put canonical ``v`` into a file frame, then check that to_canonical undoes it."""
    file_v = scale * (v @ rotation.T) + np.asarray(offset)
    c = to_canonical(file_v, f, **kw)
    n = c.normalisation
    ok = np.abs(c.vertices - _centred(v)).max() <= 1e-6 * np.ptp(v[:, 1])
    np.testing.assert_allclose(n.invert(n.apply(file_v)), file_v, rtol=0, atol=1e-12 * np.abs(file_v).max())
    np.testing.assert_allclose(n.invert(c.vertices), file_v, rtol=0, atol=1e-9 * np.abs(file_v).max())
    assert np.isclose(np.linalg.det(n.rotation), 1.0)
    return ok, c


def test_toy_character_frame_recovered_under_all_24_rotations():
    v, f = _toy_character()
    wrong = [i for i, r in enumerate(ROTATIONS) if not _check_recovers(v, f, r)[0]]
    assert wrong == []


def test_named_frames_report_the_file_axes():
    v, f = _toy_character()
    for rot, up, fwd in ((Z_UP, "+z", "-y"), (X_UP, "+x", "-z"), (BACKWARDS, "+y", "-z")):
        ok, c = _check_recovers(v, f, rot)
        assert ok and (c.normalisation.up, c.normalisation.forward) == (up, fwd)
        assert c.normalisation.unit == "cm" and c.normalisation.scale == 0.01


def test_average_human_frame_recovered_under_all_24_rotations(avatar):
    v, f = avatar.vertices.astype(np.float64), avatar.faces
    wrong = [i for i, r in enumerate(ROTATIONS) if not _check_recovers(v, f, r)[0]]
    assert wrong == []


def test_average_human_in_a_pose_frame_recovered(avatar):
    import torch

    from zptlib.core.pose import pose_character

    torch.set_num_threads(1)
    names = avatar.skeleton.joint_names
    pose = np.zeros((len(names), 3))
    # Upper arms turned 46 degrees down about the forward axis: the A-pose of many rigs.
    pose[names.index("upperarm.L"), 2] = -0.8
    pose[names.index("upperarm.R"), 2] = 0.8
    v = np.asarray(pose_character(avatar, pose).vertices[0].detach(), dtype=np.float64)
    assert np.ptp(v[:, 0]) < 0.8 * np.ptp(avatar.vertices[:, 0])  # the arms did come down
    v[:, 1] -= v[:, 1].min()
    wrong = [i for i, r in enumerate(ROTATIONS[::3]) if not _check_recovers(v, avatar.faces, r)[0]]
    assert wrong == []


@pytest.fixture(scope="module")
def val_characters():
    from data_gen.build import build
    from zptlib.io.datasets import load_character_set

    build("stylized-val", "fast", quiet=True)
    chars, _, _ = load_character_set("stylized-val", "fast", samples=False)
    return chars


def test_stylized_val_frames_recovered(val_characters):
    # Every style (classic, chibi, cartoon, low-poly, robot, costume) under the common file frames
    # and one rotation that no tool writes but the detection must handle.
    wrong = []
    for ch in val_characters:
        for name, rot in (("z-up", Z_UP), ("x-up", X_UP), ("backwards", BACKWARDS), ("odd", ROTATIONS[17])):
            if not _check_recovers(ch.vertices.astype(np.float64), ch.faces, rot)[0]:
                wrong.append((ch.name, name))
    assert wrong == []


def test_overrides_and_their_validation():
    v, f = _toy_character()
    ok, c = _check_recovers(v, f, Z_UP, up="+z", forward="-y", units=0.01)
    assert ok and c.normalisation.unit == "given"
    # Only one override: the other axis is still detected.
    assert _check_recovers(v, f, Z_UP, up="+z")[0]
    assert _check_recovers(v, f, Z_UP, forward="-y")[0]
    # A wrong override is obeyed (the user knows their file): the result faces backwards.
    _, c = _check_recovers(v, f, Z_UP, forward="+y")
    assert c.normalisation.forward == "+y"
    with pytest.raises(ValueError, match="same axis"):
        to_canonical(v, f, up="+z", forward="-z")
    with pytest.raises(ValueError, match="up must be"):
        to_canonical(v, f, up="z")
    with pytest.raises(ValueError, match="positive"):
        to_canonical(v, f, units=-1.0)
    with pytest.raises(ValueError, match="units must be"):
        to_canonical(v, f, units="inches")


@pytest.mark.parametrize(
    "file_scale, unit, metres",
    [(1.0, "m", 1.7), (100.0, "cm", 1.7), (1000.0, "mm", 1.7), (176.0, "cm", 2.99), (5.0, "rescaled", 1.7)],
)
def test_unit_detection(file_scale, unit, metres):
    v, f = _toy_character()  # 1.7 m tall
    c = to_canonical(v * file_scale, f)
    assert c.normalisation.unit == unit
    assert np.isclose(np.ptp(c.vertices[:, 1]), metres, rtol=1e-3)
    assert np.isclose(c.vertices[:, 1].min(), 0.0, atol=1e-12)
    lo, hi = c.vertices.min(0), c.vertices.max(0)
    np.testing.assert_allclose((lo + hi)[[0, 2]], 0.0, atol=1e-12)
    if unit == "rescaled":
        assert any("rescaled to 1.7 m" in n for n in c.notes)
    if file_scale == 176.0:  # 299 units: 2.99 m in cm or 0.30 m in mm
        assert any("ambiguous" in n for n in c.notes)


def test_ambiguous_detection_is_noted():
    # A plain box has no feet, no head and no top unlike its bottom: the notes must say so, and
    # the longer axis is the best guess for up.
    box = trimesh.creation.box((0.5, 1.8, 0.3))
    c = to_canonical(box.vertices, box.faces)
    assert c.normalisation.up[1] == "y" and c.normalisation.forward[1] == "z"
    assert any("no top-bottom structure" in n for n in c.notes)
    assert any("up sign uncertain" in n for n in c.notes)
    assert any("forward sign uncertain" in n for n in c.notes)
    # A real character gives no such note.
    v, f = _toy_character()
    assert not any("uncertain" in n or "may be wrong" in n for n in to_canonical(v, f).notes)


# --------------------------------------------------------------------------------------------------
# Fitting copy
# --------------------------------------------------------------------------------------------------


def test_prepare_for_fit_welds_and_scatters_back_exactly():
    v, f = _toy_character()
    split_v = v[f].reshape(-1, 3)  # STL-style: three own vertices per face
    split_f = np.arange(len(split_v)).reshape(-1, 3)
    fit = prepare_for_fit(split_v, split_f)
    assert not fit.decimated
    assert len(fit.vertices) == len(np.unique(v, axis=0))
    assert fit.vertex_map.shape == (len(split_v),) and fit.vertex_map.dtype == np.int64
    np.testing.assert_array_equal(fit.scatter(fit.vertices), split_v)
    np.testing.assert_array_equal(fit.vertices[fit.faces], split_v[split_f])
    assert fit.original_vertices is not None and len(fit.original_faces) == len(split_f)
    # legs, feet, torso, arms and head are separate pieces, kept
    assert fit.n_components == 7
    assert any("7 disconnected pieces" in n for n in fit.notes)
    with pytest.raises(ValueError, match="fit-mesh values"):
        fit.scatter(np.zeros(3))


def test_prepare_for_fit_decimates_large_meshes():
    sphere = trimesh.creation.icosphere(subdivisions=5)  # 20480 faces
    fit = prepare_for_fit(sphere.vertices, sphere.faces, max_faces=3000)
    assert fit.decimated and len(fit.faces) <= 3000 and len(fit.faces) > 1000
    assert any("decimated" in n for n in fit.notes)
    assert len(fit.original_faces) == len(sphere.faces)
    assert fit.vertex_map.min() >= 0 and fit.vertex_map.max() < len(fit.vertices)
    # every original vertex maps to a nearby fit vertex (a unit sphere, decimated 7x)
    moved = np.linalg.norm(fit.scatter(fit.vertices) - sphere.vertices, axis=1)
    assert moved.max() < 0.25
    assert np.allclose(np.linalg.norm(fit.vertices, axis=1), 1.0, atol=0.05)


def test_public_names():
    assert set(meshio.SUPPORTED_FORMATS) == set(FORMATS) | {
        "vrm"
    }  # a VRM avatar is a GLB (tests/test_gltf_rig.py)
    assert set(meshio.__all__) >= {"load_mesh", "to_canonical", "prepare_for_fit", "Normalisation"}
