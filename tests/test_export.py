"""zptlib.io.export: the animated GLB and the per-frame OBJ/PLY files.

The GLB is checked three independent ways: read back by pygltflib (read_animated_glb), parsed here
by hand against the glTF 2.0 rules (header, chunks, alignment, accessors, the animation), and
loaded by trimesh. Playback between key times is checked against a slow reference sampler.
"""

from __future__ import annotations

import json
import struct

import numpy as np
import pygltflib
import pytest
import trimesh

from zptlib.core import mesh as meshlib
from zptlib.io.export import (
    MAX_GLB_BYTES,
    GLBAnimation,
    glb_size,
    read_animated_glb,
    write_animated_glb,
    write_frames,
)
from zptlib.io.meshio import load_mesh

FLOAT, UINT16, UINT32 = 5126, 5123, 5125
ITEM = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
DTYPE = {5121: "<u1", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------


def strip(n: int, isolated: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A 1 x (n-1) strip of 2 (n-1) triangles on 2 n vertices (+ `isolated` vertices no face uses)."""
    x = np.arange(n, dtype=np.float64) / n
    v = np.zeros((2 * n + isolated, 3))
    v[:n, 0] = x
    v[n : 2 * n, 0] = x
    v[n : 2 * n, 1] = 0.1
    v[2 * n :] = (0.5, 0.5, 0.5)
    a = np.arange(n - 1)
    f = np.concatenate([np.stack([a, a + 1, a + n], 1), np.stack([a + 1, a + n + 1, a + n], 1)])
    return v, f


def clip(v: np.ndarray, t: int, seed: int = 0) -> np.ndarray:
    """(T, V, 3) frames: the strip bent by a different smooth wave per frame, plus a drift."""
    rng = np.random.default_rng(seed)
    out = np.empty((t,) + v.shape)
    for k in range(t):
        amp, freq, shift = rng.uniform(0.05, 0.3), rng.uniform(1, 6), rng.normal(size=3) * 0.2
        out[k] = v + shift
        out[k, :, 2] += amp * np.sin(freq * v[:, 0] * 2 * np.pi)
    return out


def parse_glb(path) -> tuple[dict, bytes, list[tuple[int, int, int]]]:
    """(json, bin chunk, [(chunk offset, chunk length, chunk type)]), checking the header on the way."""
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2
    assert length == len(data) == path.stat().st_size
    chunks, off = [], 12
    while off < length:
        clen, ctype = struct.unpack_from("<II", data, off)
        chunks.append((off, clen, ctype))
        off += 8 + clen
    assert off == length
    assert chunks[0][2] == 0x4E4F534A  # JSON first, as the spec requires
    doc = json.loads(data[20 : 20 + chunks[0][1]])
    blob = b""
    if len(chunks) > 1:
        assert chunks[1][2] == 0x004E4942
        blob = data[chunks[1][0] + 8 : chunks[1][0] + 8 + chunks[1][1]]
    return doc, blob, chunks


def accessor(doc: dict, blob: bytes, i: int) -> np.ndarray:
    """(count, width) values of a tightly packed accessor (what the writer emits)."""
    a = doc["accessors"][i]
    view = doc["bufferViews"][a["bufferView"]]
    start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
    w = WIDTH[a["type"]]
    arr = np.frombuffer(blob, dtype=DTYPE[a["componentType"]], count=a["count"] * w, offset=start)
    return arr.reshape(a["count"], w)


def sample_weights(times: np.ndarray, keys: np.ndarray, t: float, interpolation: str) -> np.ndarray:
    """Slow reference of the glTF sampler (spec, Appendix C) for one time t: (T,) weights."""
    if t <= times[0]:
        return keys[0]
    if t >= times[-1]:
        return keys[-1]
    for k in range(len(times) - 1):
        if times[k] <= t < times[k + 1]:
            if interpolation == "STEP":
                return keys[k]
            a = (t - times[k]) / (times[k + 1] - times[k])
            return (1 - a) * keys[k] + a * keys[k + 1]
    raise AssertionError("unreachable")


def morph(doc: dict, blob: bytes, weights: np.ndarray, attr: str = "POSITION") -> np.ndarray:
    """base + sum_j w_j delta_j, one target at a time (the obvious loop)."""
    prim = doc["meshes"][0]["primitives"][0]
    out = accessor(doc, blob, prim["attributes"][attr]).astype(np.float64)
    for w, target in zip(weights, prim.get("targets", [])):
        out = out + w * accessor(doc, blob, target[attr])
    return out


@pytest.fixture
def small():
    v, f = strip(40)
    return v, f, clip(v, 6)


# --------------------------------------------------------------------------------------------------
# GLB: round trip
# --------------------------------------------------------------------------------------------------


def test_round_trip_frames_faces_times(tmp_path, small):
    v, f, frames = small
    before = frames.copy()
    path = write_animated_glb(tmp_path / "clip.glb", frames, f, fps=24.0)
    assert path == tmp_path / "clip.glb" and path.is_file()
    np.testing.assert_array_equal(frames, before)  # the input is not modified
    got = read_animated_glb(path)
    assert isinstance(got, GLBAnimation)
    assert got.frames.shape == frames.shape and got.frames.dtype == np.float32
    assert (got.num_frames, got.num_vertices) == frames.shape[:2]
    np.testing.assert_allclose(got.frames, frames, rtol=0, atol=2e-7)
    np.testing.assert_array_equal(got.faces, f)
    np.testing.assert_allclose(got.times, np.arange(6) / 24.0, rtol=1e-7)
    assert got.fps == 24.0 and got.interpolation == "LINEAR"
    np.testing.assert_allclose(got.rest, frames[0], atol=1e-7)  # default rest = frame 0


def test_round_trip_with_rest_step_and_no_normals(tmp_path, small):
    v, f, frames = small
    rest = v - 0.5
    path = write_animated_glb(
        tmp_path / "clip.glb", frames, f, fps=30, rest=rest, interpolation="step", normals=False
    )
    got = read_animated_glb(path)
    np.testing.assert_allclose(got.rest, rest, atol=1e-7)
    np.testing.assert_allclose(got.frames, frames, atol=2e-7)
    assert got.interpolation == "STEP"
    doc, _, _ = parse_glb(path)
    prim = doc["meshes"][0]["primitives"][0]
    assert "NORMAL" not in prim["attributes"] and all(set(t) == {"POSITION"} for t in prim["targets"])


def test_static_single_frame(tmp_path, small):
    v, f, frames = small
    path = write_animated_glb(tmp_path / "still.glb", frames[2:3], f, rest=v + 9.0)  # rest ignored
    doc, _, _ = parse_glb(path)
    assert "animations" not in doc
    assert "targets" not in doc["meshes"][0]["primitives"][0]
    got = read_animated_glb(path)
    assert got.frames.shape == (1,) + v.shape
    np.testing.assert_allclose(got.frames[0], frames[2], atol=1e-7)
    np.testing.assert_array_equal(got.times, [0.0])
    assert got.interpolation is None and got.fps == 30.0


def test_uint32_indices_above_65535_vertices(tmp_path):
    v, f = strip(32_800)  # V = 65,600: a thin strip keeps this fast
    frames = np.stack([v, v + (0.0, 0.0, 0.25)])
    path = write_animated_glb(tmp_path / "wide.glb", frames, f, normals=False)
    doc, _, _ = parse_glb(path)
    assert doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]["componentType"] == UINT32
    got = read_animated_glb(path)
    assert got.frames.shape == frames.shape
    np.testing.assert_allclose(got.frames, frames, atol=1e-7)
    np.testing.assert_array_equal(got.faces, f)


def test_uint16_indices_up_to_65535_vertices(tmp_path):
    # V = 65535: the largest index is 65534, below uint16's reserved primitive-restart value 65535.
    v, f = strip(32_767, isolated=1)
    assert len(v) == 65_535
    path = write_animated_glb(tmp_path / "edge.glb", v[None], f)
    doc, blob, _ = parse_glb(path)
    idx_acc = doc["meshes"][0]["primitives"][0]["indices"]
    assert doc["accessors"][idx_acc]["componentType"] == UINT16
    assert accessor(doc, blob, idx_acc).max() == 65_533  # the isolated vertex is in no face
    np.testing.assert_array_equal(read_animated_glb(path).faces, f)


# --------------------------------------------------------------------------------------------------
# GLB: the file against the spec
# --------------------------------------------------------------------------------------------------


def test_header_length_and_chunk_alignment(tmp_path, small):
    v, f, frames = small
    for n_frames in (1, 5):
        # 3 x 78 uint16 indices = 468 bytes is 4-aligned; drop a face so padding is needed.
        path = write_animated_glb(tmp_path / f"c{n_frames}.glb", frames[:n_frames], f[:-1])
        doc, blob, chunks = parse_glb(path)  # header length == file size checked inside
        for off, clen, _ in chunks:
            assert off % 4 == 0 and clen % 4 == 0
        assert doc["buffers"][0]["byteLength"] == len(blob) == glb_size(n_frames, len(v), len(f) - 1)
        for view in doc["bufferViews"]:
            assert view.get("byteOffset", 0) % 4 == 0
            assert view.get("byteOffset", 0) + view["byteLength"] <= len(blob)


def test_gltf_json_key_rules(tmp_path, small):
    v, f, frames = small
    n_frames, n_verts = frames.shape[:2]
    path = write_animated_glb(tmp_path / "clip.glb", frames, f, fps=12.0, name="hero")
    doc, blob, _ = parse_glb(path)
    assert doc["asset"]["version"] == "2.0"
    assert doc["scenes"][doc["scene"]]["nodes"] == [0] and doc["nodes"][0]["mesh"] == 0
    for a in doc["accessors"]:
        view = doc["bufferViews"][a["bufferView"]]
        assert a["count"] * WIDTH[a["type"]] * ITEM[a["componentType"]] <= view["byteLength"]
        assert a.get("byteOffset", 0) % ITEM[a["componentType"]] == 0
    mesh = doc["meshes"][0]
    prim = mesh["primitives"][0]
    assert prim["mode"] == 4
    vertex_accessors = list(prim["attributes"].values()) + [i for t in prim["targets"] for i in t.values()]
    for i in vertex_accessors:
        acc = doc["accessors"][i]
        assert (acc["count"], acc["type"], acc["componentType"]) == (n_verts, "VEC3", FLOAT)
        assert doc["bufferViews"][acc["bufferView"]]["target"] == 34962
    idx = doc["accessors"][prim["indices"]]
    assert idx["count"] == f.size and doc["bufferViews"][idx["bufferView"]]["target"] == 34963
    assert len(prim["targets"]) == n_frames == len(mesh["weights"]) == len(mesh["extras"]["targetNames"])
    assert mesh["weights"] == [0.0] * n_frames
    # unit normals (the spec requires them), base and base + delta
    np.testing.assert_allclose(
        np.linalg.norm(accessor(doc, blob, prim["attributes"]["NORMAL"]), axis=1), 1, 1e-6
    )
    (anim,) = doc["animations"]
    (channel,) = anim["channels"]
    assert channel["target"] == {"node": 0, "path": "weights"}
    sampler = anim["samplers"][channel["sampler"]]
    assert sampler["interpolation"] == "LINEAR"
    t_acc, w_acc = doc["accessors"][sampler["input"]], doc["accessors"][sampler["output"]]
    times = accessor(doc, blob, sampler["input"])[:, 0]
    assert t_acc["count"] == n_frames and np.all(np.diff(times) > 0)
    assert t_acc["min"] == [float(times[0])] and t_acc["max"] == [float(times[-1])]
    np.testing.assert_array_equal(times, (np.arange(n_frames) / 12.0).astype(np.float32))
    assert w_acc["count"] == n_frames * n_frames and w_acc["componentType"] == FLOAT
    keys = accessor(doc, blob, sampler["output"]).reshape(n_frames, n_frames)
    np.testing.assert_array_equal(keys, np.eye(n_frames))


def test_position_min_max_present_and_exact(tmp_path, small):
    v, f, frames = small
    path = write_animated_glb(tmp_path / "clip.glb", frames, f, rest=v)
    doc, blob, _ = parse_glb(path)
    prim = doc["meshes"][0]["primitives"][0]
    positions = [prim["attributes"]["POSITION"]] + [t["POSITION"] for t in prim["targets"]]
    assert len(positions) == 1 + len(frames)
    for i in positions:
        acc, data = doc["accessors"][i], accessor(doc, blob, i)
        assert acc["min"] == data.min(axis=0).tolist() and acc["max"] == data.max(axis=0).tolist()
    base = doc["accessors"][positions[0]]
    np.testing.assert_allclose(base["min"], v.min(axis=0), atol=1e-7)
    np.testing.assert_allclose(base["max"], v.max(axis=0), atol=1e-7)


def test_playback_between_keys_matches_reference_sampler(tmp_path, small):
    v, f, frames = small
    fps = 25.0
    for interp in ("LINEAR", "STEP"):
        path = write_animated_glb(tmp_path / f"{interp}.glb", frames, f, fps=fps, interpolation=interp)
        doc, blob, _ = parse_glb(path)
        sampler = doc["animations"][0]["samplers"][0]
        times = accessor(doc, blob, sampler["input"])[:, 0].astype(np.float64)
        keys = accessor(doc, blob, sampler["output"]).reshape(len(times), -1)
        for k in range(len(frames) - 1):
            for a in (0.0, 0.25, 0.5):
                t = (k + a) / fps
                got = morph(doc, blob, sample_weights(times, keys, t, interp))
                want = frames[k] if interp == "STEP" or a == 0 else (1 - a) * frames[k] + a * frames[k + 1]
                np.testing.assert_allclose(got, want, atol=1e-5)  # t in float32 moves a by ~1e-6
        np.testing.assert_allclose(morph(doc, blob, keys[-1]), frames[-1], atol=2e-7)


def test_normals_match_slow_reference_per_frame(tmp_path, small):
    v, f, frames = small
    path = write_animated_glb(tmp_path / "clip.glb", frames, f, rest=v)
    doc, blob, _ = parse_glb(path)
    np.testing.assert_allclose(
        morph(doc, blob, np.zeros(len(frames)), "NORMAL"), meshlib.vertex_normals(v, f), atol=1e-6
    )
    for k in range(len(frames)):
        w = np.eye(len(frames))[k]
        want = meshlib.vertex_normals(frames[k], f)
        np.testing.assert_allclose(morph(doc, blob, w, "NORMAL"), want, atol=1e-6)


def test_isolated_vertex_gets_a_unit_normal(tmp_path):
    v, f = strip(5, isolated=1)
    path = write_animated_glb(tmp_path / "iso.glb", np.stack([v, v * 2]), f)
    doc, blob, _ = parse_glb(path)
    n = accessor(doc, blob, doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"])
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    np.testing.assert_array_equal(n[-1], [0, 1, 0])


def test_trimesh_reads_the_base_mesh(tmp_path, small):
    v, f, frames = small
    rest = frames[1]  # bent: the kit's loader refuses flat meshes
    path = write_animated_glb(tmp_path / "clip.glb", frames, f, rest=rest)
    scene = trimesh.load(path)
    (geom,) = scene.geometry.values()
    assert len(geom.vertices) == len(v) and len(geom.faces) == len(f)
    np.testing.assert_allclose(geom.vertices, rest, atol=1e-7)
    # and the kit's own loader sees the same mesh, in the same vertex order
    loaded = load_mesh(path)
    np.testing.assert_allclose(loaded.vertices, rest, atol=1e-7)
    np.testing.assert_array_equal(loaded.faces, f)


def test_reader_handles_sparse_targets_and_normalized_weights(tmp_path, small):
    """A file laid out as other exporters do (Blender writes sparse shape-key accessors; quantized
    files store weights as normalized bytes) reads back to the same frames."""
    v, f, frames = small
    frames = frames.copy()
    frames[3] = v  # target 3 (against rest v) moves nothing: store it sparse with one entry
    frames[3, 7] += (0.0, 0.5, 0.0)
    path = write_animated_glb(tmp_path / "clip.glb", frames, f, rest=v, normals=False)
    gltf = pygltflib.GLTF2.load(path)
    blob = bytearray(gltf.binary_blob())

    def append(data: bytes) -> int:
        gltf.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data)))
        blob.extend(data + b"\0" * (-len(data) % 4))
        return len(gltf.bufferViews) - 1

    target = gltf.accessors[gltf.meshes[0].primitives[0].targets[3]["POSITION"]]
    target.bufferView = None
    target.sparse = pygltflib.Sparse(
        count=1,
        indices=pygltflib.AccessorSparseIndices(
            bufferView=append(np.array([7], "<u2").tobytes()), componentType=UINT16
        ),
        values=pygltflib.AccessorSparseValues(bufferView=append(np.array([0, 0.5, 0], "<f4").tobytes())),
    )
    out = gltf.accessors[gltf.animations[0].samplers[0].output]
    out.bufferView = append((np.eye(len(frames)) * 255).astype("<u1").tobytes())
    out.componentType, out.normalized = 5121, True
    gltf.buffers[0].byteLength = len(blob)
    gltf.set_binary_blob(bytes(blob))
    gltf.asset.extras = {}  # no fps written: the reader takes it from the key times
    foreign = tmp_path / "foreign.glb"
    gltf.save_binary(str(foreign))
    got = read_animated_glb(foreign)
    np.testing.assert_allclose(got.frames, frames, atol=2e-7)
    assert got.fps == pytest.approx(30.0, rel=1e-6)


# --------------------------------------------------------------------------------------------------
# GLB: refusals
# --------------------------------------------------------------------------------------------------


def test_refuses_to_overwrite(tmp_path, small):
    v, f, frames = small
    path = tmp_path / "clip.glb"
    path.write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_animated_glb(path, frames, f)
    assert path.read_bytes() == b"keep me"
    write_animated_glb(path, frames, f, overwrite=True)
    assert read_animated_glb(path).num_frames == len(frames)


def test_size_limit_refused_before_any_work(tmp_path):
    v, f = strip(50_000)  # 100,000 vertices
    # A broadcast view: 1,000 frames of 100,000 vertices without allocating 1.2 GB.
    frames = np.broadcast_to(v.astype(np.float32), (1000,) + v.shape)
    assert glb_size(1000, len(v), len(f)) > MAX_GLB_BYTES
    with pytest.raises(ValueError, match="GiB limit"):
        write_animated_glb(tmp_path / "huge.glb", frames, f)
    assert not (tmp_path / "huge.glb").exists()


def _bad_glb_cases():
    v, f = strip(6)
    fr = clip(v, 3)
    nan = fr.copy()
    nan[1, 2, 0] = np.nan
    inf = fr.copy()
    inf[2, 0, 1] = np.inf
    return [
        (dict(frames=fr[0], faces=f), "shape \\(T, V, 3\\)"),
        (dict(frames=fr[..., :2], faces=f), "shape \\(T, V, 3\\)"),
        (dict(frames=fr[:0], faces=f), "no frames"),
        (dict(frames=fr[:, :0], faces=f), "no vertices"),
        (dict(frames=nan, faces=f), "NaN or infinite.*frame 1"),
        (dict(frames=inf, faces=f), "NaN or infinite.*frame 2"),
        (dict(frames=fr.astype(str), faces=f), "numeric"),
        (dict(frames=fr, faces=f + len(v)), "out of range"),
        (dict(frames=fr, faces=f - 1), "out of range"),
        (dict(frames=fr, faces=f.astype(float)), "integer"),
        (dict(frames=fr, faces=f[:, :2]), "faces must have shape"),
        (dict(frames=fr, faces=f[:0]), "no faces"),
        (dict(frames=fr, faces=f, rest=v[:-1]), "rest must have shape"),
        (dict(frames=fr, faces=f, rest=np.full_like(v, np.nan)), "rest must be finite"),
        (dict(frames=fr, faces=f, fps=0), "fps must be finite and positive"),
        (dict(frames=fr, faces=f, fps=-24), "fps must be finite and positive"),
        (dict(frames=fr, faces=f, fps=float("nan")), "fps must be finite and positive"),
        (dict(frames=fr, faces=f, fps="30"), "fps must be a number"),
        (dict(frames=fr, faces=f, interpolation="CUBICSPLINE"), "interpolation"),
        (dict(frames=fr, faces=f, name=""), "name"),
    ]


@pytest.mark.parametrize("kwargs,match", _bad_glb_cases())
def test_bad_glb_inputs_raise_value_error(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        write_animated_glb(tmp_path / "bad.glb", **kwargs)
    assert not (tmp_path / "bad.glb").exists()


def test_bad_glb_paths(tmp_path, small):
    v, f, frames = small
    with pytest.raises(ValueError, match="must end in .glb"):
        write_animated_glb(tmp_path / "clip.gltf", frames, f)
    (tmp_path / "dir.glb").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        write_animated_glb(tmp_path / "dir.glb", frames, f, overwrite=True)


def test_reader_rejects_what_is_not_a_clip(tmp_path):
    junk = tmp_path / "junk.glb"
    junk.write_bytes(b"not a glb file at all")
    with pytest.raises(ValueError, match="not a readable glTF"):
        read_animated_glb(junk)
    with pytest.raises(ValueError, match="not a file"):
        read_animated_glb(tmp_path / "missing.glb")
    empty = tmp_path / "empty.glb"
    pygltflib.GLTF2().save_binary(str(empty))
    with pytest.raises(ValueError, match="one mesh"):
        read_animated_glb(empty)


# --------------------------------------------------------------------------------------------------
# Per-frame files
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["obj", "ply"])
def test_frames_round_trip_keep_vertex_order(tmp_path, fmt):
    # Duplicate positions (a UV seam), an isolated vertex and a shuffled order: nothing may be
    # merged, dropped or reordered.
    v, f = strip(8, isolated=1)
    v[8] = v[0]
    perm = np.random.default_rng(3).permutation(len(v))
    inv = np.argsort(perm)
    v, f = v[perm], inv[f]
    frames = clip(v, 3)
    paths = write_frames(tmp_path / "out", frames, f, fmt=fmt)
    assert [p.name for p in paths] == [f"frame_{k:04d}.{fmt}" for k in range(3)]
    for k, p in enumerate(paths):
        # maintain_order: trimesh's OBJ loader otherwise drops unused vertices
        m = trimesh.load(p, process=False, maintain_order=True)
        # exact at float32 (OBJ text is parsed to float64, so compare as float32)
        np.testing.assert_array_equal(np.asarray(m.vertices, np.float32), frames[k].astype(np.float32))
        np.testing.assert_array_equal(m.faces, f)
        loaded = load_mesh(p)  # the kit's own reader agrees
        np.testing.assert_array_equal(loaded.faces, f)
        np.testing.assert_allclose(loaded.vertices, frames[k], atol=1e-6)


def test_frames_refuse_overwrite_before_writing_any(tmp_path, small):
    v, f, frames = small
    out = tmp_path / "out"
    out.mkdir()
    (out / "pose_0002.ply").write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="pose_0002.ply"):
        write_frames(out, frames, f, fmt="ply", stem="pose")
    assert sorted(p.name for p in out.iterdir()) == ["pose_0002.ply"]
    assert (out / "pose_0002.ply").read_bytes() == b"keep me"
    paths = write_frames(out, frames, f, fmt=".PLY", stem="pose", overwrite=True)
    assert len(paths) == len(frames) and (out / "pose_0002.ply").read_bytes() != b"keep me"


def test_frames_bad_inputs(tmp_path, small):
    v, f, frames = small
    with pytest.raises(ValueError, match="fmt must be one of"):
        write_frames(tmp_path, frames, f, fmt="stl")
    with pytest.raises(ValueError, match="stem"):
        write_frames(tmp_path, frames, f, stem="a/b")
    with pytest.raises(ValueError, match="out of range"):
        write_frames(tmp_path, frames, f + 1000)
    with pytest.raises(ValueError, match="NaN"):
        write_frames(tmp_path, np.where(frames > 0.5, np.nan, frames), f)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="not a directory"):
        write_frames(tmp_path / "file", frames, f)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
