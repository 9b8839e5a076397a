"""Rigged glTF 2.0 / GLB / VRM in: the scene's node hierarchy, its skins and its animations.

:func:`read_rig` reads a skinned character the way the glTF specification poses it:

- **Nodes.** Every node's local transform (``matrix``, or ``translation`` / ``rotation`` /
  ``scale``) and its world transform through the scene's hierarchy (an exporter's armature node
  that scales by 0.01 and turns 90 degrees about X, as Mixamo's FBX through Blender writes, is
  applied like any other node).
- **Skins.** A skinned primitive's vertex ``v`` with joints ``j_k`` and weights ``w_k`` sits at
  ``sum_k w_k (G_{j_k} IBM_{j_k}) v``, ``G`` the joint node's world transform and ``IBM`` the skin's
  inverse bind matrix; the skinned mesh node's own transform is ignored (the specification's rule).
  Several skins and primitives are merged into one mesh over the union of their joints.
  A mesh without a skin under a joint node follows that joint rigidly; one outside the skeleton
  stays where the scene puts it (a note says so).
- **Rest = bind pose.** The rest vertices are the bind pose. When the file's own node transforms
  are the bind pose up to one transform of the whole skeleton (``G_j IBM_j`` the same for every
  joint, the usual export), the rest is that pose exactly; when a file stores its nodes posed, the
  bind pose is rebuilt from the inverse bind matrices, in the frame of the skeleton's parent node
  (an armature) or of the scene, whichever puts it closer to the file's joints (a note says so).
- **Animations.** Channels on ``translation``, ``rotation`` and ``scale`` sampled at any times with
  ``LINEAR`` (spherical for rotations), ``STEP`` or ``CUBICSPLINE`` interpolation; before the first
  key and after the last one a channel holds its end value. ``weights`` channels and morph targets
  are ignored with a note (a character's pose is its skeleton's).
- **Frame rate.** A clip's :attr:`Clip.fps` is read from its key times (:func:`clip_fps`: one over
  the median step, float32 rounding snapped to a whole or NTSC rate); ``animation.extras.fps``
  (what :func:`zptlib.io.skinned_gltf.write_skinned_glb` writes) is taken when it agrees with the
  keys. :meth:`Clip.frame_times` is the uniform grid a clip is resampled on, uneven keys included.
- **Compression.** ``KHR_draco_mesh_compression`` primitives and ``EXT_meshopt_compression`` /
  ``KHR_meshopt_compression`` buffer views are decoded (:mod:`zptlib.io.gltf_compression`);
  ``KHR_mesh_quantization``'s normalised integer attributes are read as the accessors declare.

Coordinates stay in the file's frame: glTF is metres, +Y up, and a character faces +Z (VRM 0.x
avatars face -Z: :attr:`RiggedMesh.forward` says which). Nothing is written: the file is only read.
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "GltfError",
    "DEFAULT_FPS",
    "MIN_KEY_FPS",
    "Clip",
    "clip_fps",
    "RiggedMesh",
    "read_gltf_json",
    "read_rig",
    "GltfMesh",
    "read_mesh",
    "has_skin",
    "quat_to_matrix",
    "trs_matrix",
]

#: glTF accessor component types (``componentType`` -> numpy dtype).
COMPONENT_TYPES = {
    5120: np.int8,
    5121: np.uint8,
    5122: np.int16,
    5123: np.uint16,
    5125: np.uint32,
    5126: np.float32,
}
_COMPONENT = COMPONENT_TYPES
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_SUPPORTED_REQUIRED = {
    "KHR_draco_mesh_compression",
    "EXT_meshopt_compression",
    "KHR_meshopt_compression",
    "KHR_mesh_quantization",
    "KHR_texture_transform",
    "KHR_materials_unlit",
    "KHR_texture_basisu",
    "EXT_texture_webp",
}
_MESHOPT = ("EXT_meshopt_compression", "KHR_meshopt_compression")
_DRACO = "KHR_draco_mesh_compression"
#: Frames per second of a clip whose keys give no frame rate (one key each, or keys sparser than
#: :data:`MIN_KEY_FPS`); sampling such a clip more densely than its keys loses nothing.
DEFAULT_FPS = 30.0
#: Keys sparser than this per second are a hand-keyed clip's interpolation keys, not its frames
#: (animation "on twos" at 24 fps is 12): such a clip is sampled at :data:`DEFAULT_FPS`.
MIN_KEY_FPS = 12.0


class GltfError(ValueError):
    """A glTF file that cannot be read as a rigged character; the message says why."""


# --------------------------------------------------------------------------------------------------
# Transforms
# --------------------------------------------------------------------------------------------------


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of glTF quaternions.

    Parameters
    ----------
    q : (..., 4) float, ``(x, y, z, w)`` (glTF's order); normalised here.

    Returns
    -------
    (..., 3, 3) float64.
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-12)
    x, y, z, w = np.moveaxis(q, -1, 0)
    r = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )  # fmt: skip
    return r.reshape(q.shape[:-1] + (3, 3))


def trs_matrix(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``T R S`` as 4x4 matrices.

    Parameters
    ----------
    t : (..., 3) translation; r : (..., 4) quaternion ``(x, y, z, w)``; s : (..., 3) scale.

    Returns
    -------
    (..., 4, 4) float64.
    """
    t, r, s = (np.asarray(a, np.float64) for a in (t, r, s))
    shape = np.broadcast_shapes(t.shape[:-1], r.shape[:-1], s.shape[:-1])
    m = np.zeros(shape + (4, 4))
    scale = np.broadcast_to(s, shape + (3,))
    m[..., :3, :3] = quat_to_matrix(np.broadcast_to(r, shape + (4,))) * scale[..., None, :]
    m[..., :3, 3] = np.broadcast_to(t, shape + (3,))
    m[..., 3, 3] = 1.0
    return m


def _slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical interpolation of (N, 4) unit quaternions by (N,) fractions, the shorter way."""
    q0 = q0 / np.linalg.norm(q0, axis=-1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=-1, keepdims=True)
    d = np.sum(q0 * q1, axis=-1)
    q1 = np.where(d[:, None] < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-6  # nearly equal: linear interpolation is exact to rounding
    safe = np.where(near, 1.0, sin)
    a = np.where(near, 1 - u, np.sin((1 - u) * theta) / safe)
    b = np.where(near, u, np.sin(u * theta) / safe)
    out = a[:, None] * q0 + b[:, None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


# --------------------------------------------------------------------------------------------------
# File reading
# --------------------------------------------------------------------------------------------------


@dataclass
class _File:
    """A parsed glTF: its JSON, its buffers and a decoded-view cache."""

    gltf: dict
    buffers: list[bytes]
    path: Path | None
    views: dict[int, bytes] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def view_bytes(self, index: int) -> bytes:
        if index in self.views:
            return self.views[index]
        views = self.gltf.get("bufferViews", [])
        if not 0 <= index < len(views):
            raise GltfError(f"buffer view {index} does not exist ({len(views)} views)")
        view = views[index]
        ext = view.get("extensions", {})
        mo = next((ext[k] for k in _MESHOPT if k in ext), None)
        if mo is not None:
            from zptlib.io.gltf_compression import decode_meshopt_view

            data = decode_meshopt_view(self.gltf, view, self.buffer)
        else:
            buf = self.buffer(view.get("buffer", 0))
            start = view.get("byteOffset", 0)
            end = start + view["byteLength"]
            if end > len(buf):
                raise GltfError(f"buffer view {index} runs past the end of its buffer (truncated file?)")
            data = buf[start:end]
        self.views[index] = data
        return data

    def buffer(self, index: int) -> bytes:
        if not 0 <= index < len(self.buffers):
            raise GltfError(f"buffer {index} does not exist ({len(self.buffers)} buffers)")
        b = self.buffers[index]
        if b is None:
            raise GltfError(
                f"buffer {index} holds no data: only a compressed fallback buffer without its data "
                "(the file needs its compression extension)"
            )
        return b


def _load_json_and_bin(path: Path) -> tuple[dict, bytes | None]:
    data = path.read_bytes()
    if not data:
        raise GltfError(f"{path}: the file is empty (0 bytes)")
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise GltfError(f"{path}: truncated GLB header")
        version, length = struct.unpack_from("<II", data, 4)
        if version != 2:
            raise GltfError(f"{path}: GLB version {version}; only glTF 2.0 is read")
        pos, js, binary = 12, None, None
        while pos + 8 <= min(length, len(data)):
            clen, ctype = struct.unpack_from("<II", data, pos)
            chunk = data[pos + 8 : pos + 8 + clen]
            if len(chunk) < clen:
                raise GltfError(f"{path}: truncated GLB chunk")
            if ctype == 0x4E4F534A:  # 'JSON'
                js = chunk
            elif ctype == 0x004E4942 and binary is None:  # 'BIN\0'
                binary = chunk
            pos += 8 + clen + (-clen % 4)
        if js is None:
            raise GltfError(f"{path}: a GLB without its JSON chunk")
    else:
        js, binary = data, None
    try:
        gltf = json.loads(js.decode("utf-8").rstrip("\x00 "))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GltfError(f"{path}: not a glTF file (its JSON does not parse: {exc})") from exc
    if not isinstance(gltf, dict) or "asset" not in gltf:
        raise GltfError(f"{path}: not a glTF file (no 'asset' in its JSON)")
    return gltf, binary


def read_gltf_json(path) -> dict:
    """The JSON of a ``.gltf`` / ``.glb`` / ``.vrm`` file (no buffers read)."""
    return _load_json_and_bin(Path(path))[0]


def _open(path: Path) -> _File:
    gltf, binary = _load_json_and_bin(path)
    version = str(gltf.get("asset", {}).get("version", "2.0"))
    if not version.startswith("2"):
        raise GltfError(f"{path}: glTF version {version}; only glTF 2.0 is read")
    unknown = sorted(set(gltf.get("extensionsRequired", [])) - _SUPPORTED_REQUIRED)
    if unknown:
        raise GltfError(f"{path}: requires glTF extensions this reader does not know: {unknown}")
    buffers: list[bytes | None] = []
    for i, b in enumerate(gltf.get("buffers", [])):
        uri = b.get("uri")
        fallback = b.get("extensions", {})
        if uri is None:
            if any(k in fallback for k in _MESHOPT):
                buffers.append(None)  # meshopt fallback buffer: never read, its views are decoded
            elif i == 0 and binary is not None:
                buffers.append(binary)
            else:
                raise GltfError(f"{path}: buffer {i} has no uri and no GLB binary chunk")
        elif uri.startswith("data:"):
            try:
                buffers.append(base64.b64decode(uri.split(",", 1)[1]))
            except (IndexError, ValueError) as exc:
                raise GltfError(f"{path}: buffer {i} has a malformed data URI") from exc
        else:
            from urllib.parse import unquote

            ext_path = path.parent / unquote(uri)
            if not ext_path.exists():
                raise GltfError(
                    f"{path}: refers to {uri}, which is missing beside it (copy its .bin along, or "
                    "export a single .glb)"
                )
            buffers.append(ext_path.read_bytes())
    return _File(gltf, buffers, path)


def _accessor(f: _File, index: int) -> np.ndarray:
    """(count, width) float64 values of an accessor: strides, sparse and normalized included."""
    accs = f.gltf.get("accessors", [])
    if not 0 <= index < len(accs):
        raise GltfError(f"accessor {index} does not exist ({len(accs)} accessors)")
    acc = accs[index]
    dtype = _COMPONENT.get(acc.get("componentType"))
    width = _WIDTH.get(acc.get("type"))
    if dtype is None or width is None:
        raise GltfError(
            f"accessor {index}: unsupported componentType/type {acc.get('componentType')}/{acc.get('type')}"
        )
    count = int(acc["count"])
    if "bufferView" in acc:
        out = _strided(f, acc["bufferView"], acc.get("byteOffset", 0), dtype, count, width, acc.get("type"))
    else:
        out = np.zeros((count, width), dtype)
    sp = acc.get("sparse")
    if sp and sp.get("count"):
        idx = sp["indices"]
        ind = _strided(
            f,
            idx["bufferView"],
            idx.get("byteOffset", 0),
            _COMPONENT[idx["componentType"]],
            sp["count"],
            1,
            "SCALAR",
        )[:, 0]
        val = sp["values"]
        vals = _strided(
            f, val["bufferView"], val.get("byteOffset", 0), dtype, sp["count"], width, acc.get("type")
        )
        if ind.size and int(ind.max()) >= count:
            raise GltfError(f"accessor {index}: sparse indices out of range")
        out = out.copy()
        out[ind.astype(np.int64)] = vals
    res = out.astype(np.float64)
    if acc.get("normalized") and np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        res = np.maximum(res / info.max, -1.0)  # glTF: unsigned v / max, signed max(v / max, -1)
    return res


def _strided(
    f: _File, view_index: int, offset: int, dtype, count: int, width: int, kind: str | None
) -> np.ndarray:
    data = f.view_bytes(view_index)
    view = f.gltf["bufferViews"][view_index]
    item = np.dtype(dtype).itemsize
    elem = item * width
    if kind in ("MAT2", "MAT3") and item < 4:
        raise GltfError("byte-aligned small matrices are not supported")
    stride = view.get("byteStride") or elem
    need = stride * (count - 1) + elem if count else 0
    if offset + need > len(data):
        raise GltfError(f"buffer view {view_index} is too short for the accessor reading it")
    if count == 0:
        return np.zeros((0, width), dtype)
    le = np.dtype(dtype).newbyteorder("<")
    return np.ndarray((count, width), dtype=le, buffer=data, offset=offset, strides=(stride, item)).copy()


def has_skin(path) -> bool:
    """Whether a glTF / GLB / VRM file holds a skin (only its JSON is read)."""
    try:
        g = read_gltf_json(path)
    except (GltfError, OSError):
        return False
    return bool(g.get("skins"))


# --------------------------------------------------------------------------------------------------
# The rig
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Channel:
    node: int
    path: str  # "translation" | "rotation" | "scale"
    interpolation: str
    times: np.ndarray  # (K,)
    values: np.ndarray  # (K, C) or (K, 3, C) for CUBICSPLINE (in-tangent, value, out-tangent)


@dataclass(frozen=True)
class Clip:
    """One animation of a file.

    Attributes
    ----------
    name : the animation's name (``"animation_<i>"`` when it has none).
    duration : seconds from 0 to the last key.
    channels : the node channels (translation, rotation, scale) it drives.
    fps : its frame rate (:func:`clip_fps`), what :meth:`frame_times` samples it at by default.
    """

    name: str
    duration: float
    channels: tuple[_Channel, ...] = field(repr=False)
    fps: float = DEFAULT_FPS

    def frame_times(self, fps: float | None = None) -> np.ndarray:
        """The uniform grid the clip is resampled on.

        Parameters
        ----------
        fps : frames per second (default: the clip's own :attr:`fps`).

        Returns
        -------
        (T,) float64 times ``k / fps`` from 0 up to the first at or after :attr:`duration` (at
        least one frame), so the last key is always reached: uneven keys whose last one falls
        between two frames end on one more frame, holding it.
        """
        fps = self.fps if fps is None else float(fps)
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be finite and positive, got {fps}")
        # A hundredth of a frame absorbs float32 key times (1e-4 frames after 1000 frames).
        n = int(np.ceil(self.duration * fps - 1e-2)) + 1
        return np.arange(max(n, 1), dtype=np.float64) / fps


def _declared_fps(value) -> float | None:
    """``animation.extras.fps`` as a float, or None when absent or not a finite positive number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if np.isfinite(value) and value > 0 else None


def _snap_fps(fps: float) -> float:
    """``fps`` snapped to a whole rate or an NTSC one (``n * 1000 / 1001``) within 1e-4 of it:
    float32 key times put ``1 / step`` a few millionths off the rate the file was made at."""
    for rate in (round(fps), round(fps * 1.001) / 1.001):
        if rate > 0 and abs(fps - rate) <= 1e-4 * rate:
            return float(rate)
    return float(fps)


def clip_fps(times: Sequence[np.ndarray], declared=None) -> tuple[float, bool]:
    """The frame rate of a clip from its channels' key times.

    One over the median step between consecutive keys (pooled over the channels, so a channel of
    two keys, start and end, does not count more than one keyed every frame); the steps within 5 %
    of the median are averaged first and the rate snapped to a whole or NTSC one within 1e-4, to
    undo float32 rounding. ``declared`` (``animation.extras.fps``) is taken instead when the median
    step is a whole number of its frames (within 2 %): the keys are then on its grid.

    Parameters
    ----------
    times : (K,) key times of each channel, seconds.
    declared : the ``extras.fps`` of the animation, if any.

    Returns
    -------
    ``(fps, agrees)``: the rate, and False when a declared rate was left out because the keys
    contradict it. Keys that give no rate (one each) give ``declared`` or :data:`DEFAULT_FPS`; keys
    sparser than :data:`MIN_KEY_FPS` give :data:`DEFAULT_FPS`.
    """
    steps = np.concatenate([np.diff(np.asarray(t, dtype=np.float64)) for t in times] + [np.zeros(0)])
    steps = steps[steps > 0]
    rate = _declared_fps(declared)
    if steps.size == 0:
        return (rate or DEFAULT_FPS), True
    median = float(np.median(steps))
    if rate is not None:
        k = median * rate
        if round(k) >= 1 and abs(k - round(k)) <= 0.02 * round(k):
            return rate, True
    fps = 1.0 / float(steps[np.abs(steps - median) <= 0.05 * median].mean())
    fps = DEFAULT_FPS if fps < MIN_KEY_FPS else _snap_fps(fps)
    return fps, rate is None


def _sample_channel(ch: _Channel, t: np.ndarray) -> np.ndarray:
    """(T, C) values of one channel at times ``t`` (clamped to its keys)."""
    times, vals = ch.times, ch.values
    k = len(times)
    tc = np.clip(t, times[0], times[-1])
    i = np.clip(np.searchsorted(times, tc, side="right") - 1, 0, max(k - 2, 0))
    if k == 1:
        v = vals[:, 1] if ch.interpolation == "CUBICSPLINE" else vals
        return np.repeat(v[:1], len(t), axis=0)
    t0, t1 = times[i], times[i + 1]
    dt = np.where(t1 > t0, t1 - t0, 1.0)
    u = np.clip((tc - t0) / dt, 0.0, 1.0)
    if ch.interpolation == "STEP":
        out = vals[np.where(tc >= t1, i + 1, i)]
    elif ch.interpolation == "CUBICSPLINE":
        p0, m0 = vals[i, 1], vals[i, 2] * dt[:, None]
        p1, m1 = vals[i + 1, 1], vals[i + 1, 0] * dt[:, None]
        u2, u3 = u * u, u * u * u
        out = (
            (2 * u3 - 3 * u2 + 1)[:, None] * p0 + (u3 - 2 * u2 + u)[:, None] * m0
            + (-2 * u3 + 3 * u2)[:, None] * p1 + (u3 - u2)[:, None] * m1
        )  # fmt: skip
        if ch.path == "rotation":
            out = out / np.maximum(np.linalg.norm(out, axis=-1, keepdims=True), 1e-12)
    elif ch.path == "rotation":
        out = _slerp(vals[i], vals[i + 1], u)
    else:
        out = (1 - u)[:, None] * vals[i] + u[:, None] * vals[i + 1]
    return out


@dataclass(frozen=True)
class RiggedMesh:
    """A skinned character read by :func:`read_rig`, in the file's frame and units (glTF: metres).

    Attributes
    ----------
    vertices : (V, 3) float64 rest (bind-pose) vertices, in the scene's world frame.
    faces : (F, 3) int64 triangles (every primitive and skin merged; points and lines dropped).
    joint_names : (J,) names of the skeleton's joint nodes (a node without a name is ``node_<i>``).
    parents : (J,) int64 parent joint of every joint (-1: a root of the skeleton).
    rest_joints : (J, 4, 4) float64 world transform of every joint in the rest pose.
    vertex_joints : (V, K) int64 joints of every vertex; vertex_weights : (V, K) float64, rows
        summing to 1. A posed vertex is ``sum_k w_k G_{j_k} R_{j_k}^-1 v`` with ``G`` the joints'
        posed and ``R`` their rest world transforms (the inverse bind matrices are absorbed in the
        rest vertices: every bone of a skin maps bind space to the scene by the same transform).
    clips : the file's animations.
    nodes : node index of every joint (into the file's ``nodes``).
    forward : ``"+z"`` (glTF's convention) or ``"-z"`` (a VRM 0.x avatar).
    up : ``"+y"`` always (glTF's convention).
    notes : what was read, fixed or ignored.
    """

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    joint_names: tuple[str, ...]
    parents: np.ndarray = field(repr=False)
    rest_joints: np.ndarray = field(repr=False)
    vertex_joints: np.ndarray = field(repr=False)
    vertex_weights: np.ndarray = field(repr=False)
    clips: tuple[Clip, ...] = field(repr=False)
    nodes: np.ndarray = field(repr=False)
    forward: str = "+z"
    up: str = "+y"
    notes: tuple[str, ...] = ()
    _scene: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def num_joints(self) -> int:
        """J."""
        return len(self.joint_names)

    def clip(self, name: str) -> Clip:
        """The clip of that name (``KeyError`` listing the names when there is none)."""
        for c in self.clips:
            if c.name == name:
                return c
        raise KeyError(f"no clip {name!r}; clips: {[c.name for c in self.clips]}")

    def joint_weights(self) -> np.ndarray:
        """(V, J) float64 skinning weight of every joint (bones of one joint summed)."""
        w = np.zeros((len(self.vertices), self.num_joints))
        rows = np.repeat(np.arange(len(self.vertices)), self.vertex_joints.shape[1])
        np.add.at(w, (rows, self.vertex_joints.ravel()), self.vertex_weights.ravel())
        return w

    def joint_world(
        self, clip: Clip | str | None = None, times: Sequence[float] | np.ndarray | None = None
    ) -> np.ndarray:
        """World transforms of the joints, at rest or at times of a clip.

        Parameters
        ----------
        clip : a :class:`Clip` or its name; None for the rest pose.
        times : (T,) seconds (default: every frame of the clip at its fps, :meth:`Clip.frame_times`).

        Returns
        -------
        (T, J, 4, 4) float64 (``T = 1`` at rest).
        """
        if clip is None:
            return self.rest_joints[None].copy()
        c = self.clip(clip) if isinstance(clip, str) else clip
        t = c.frame_times() if times is None else np.asarray(times, dtype=np.float64).reshape(-1)
        world = _node_world_at(self._scene, c, t)
        return world[:, self.nodes]

    def pose(self, joint_world: np.ndarray) -> np.ndarray:
        """Linear blend skinning of the rest mesh by joint world transforms.

        Parameters
        ----------
        joint_world : (T, J, 4, 4) or (J, 4, 4) float (:meth:`joint_world`).

        Returns
        -------
        (T, V, 3) float64 posed vertices (``(V, 3)`` for one pose).
        """
        g = np.asarray(joint_world, dtype=np.float64)
        one = g.ndim == 3
        g = g[None] if one else g
        if g.shape[1:] != (self.num_joints, 4, 4):
            raise ValueError(f"joint_world must be (T, {self.num_joints}, 4, 4), got {g.shape}")
        m = (g @ np.linalg.inv(self.rest_joints))[:, :, :3, :]  # (T, J, 3, 4) rest -> posed
        vh = np.concatenate([self.vertices, np.ones((len(self.vertices), 1))], axis=1)
        out = np.zeros((len(g), len(self.vertices), 3))
        for k in range(self.vertex_joints.shape[1]):
            w = self.vertex_weights[:, k]
            if not np.any(w):
                continue
            out += w[None, :, None] * np.einsum("tvij,vj->tvi", m[:, self.vertex_joints[:, k]], vh)
        return out[0] if one else out

    def joint_world_from_rotations(
        self, rotations: np.ndarray, root_offset: np.ndarray | None = None
    ) -> np.ndarray:
        """Joint world transforms that turn every joint by a world rotation relative to the rest.

        Joint ``j`` is turned by ``D_j`` about itself and carried by its parent:
        ``p_j = p_parent + D_parent (p_j^rest - p_parent^rest)``, ``G_j = [D_j R_j^rest | p_j]``; a root
        moves by ``root_offset``. This is how a clip of another skeleton with the same joints (or the
        kit's own poses) poses this rig without assuming its bones' local axes.

        Parameters
        ----------
        rotations : (T, J, 3, 3) float world rotations relative to the rest (identity: rest).
        root_offset : (T, 3) float translation of the roots (default zero).

        Returns
        -------
        (T, J, 4, 4) float64, for :meth:`pose`.
        """
        d = np.asarray(rotations, dtype=np.float64)
        if d.ndim != 4 or d.shape[1:] != (self.num_joints, 3, 3):
            raise ValueError(f"rotations must be (T, {self.num_joints}, 3, 3), got {d.shape}")
        n_t = len(d)
        off = (
            np.zeros((n_t, 3)) if root_offset is None else np.asarray(root_offset, np.float64).reshape(n_t, 3)
        )
        rest_p = self.rest_joints[:, :3, 3]
        out = np.zeros((n_t, self.num_joints, 4, 4))
        out[:, :, 3, 3] = 1.0
        out[:, :, :3, :3] = d @ self.rest_joints[None, :, :3, :3]
        for j in range(self.num_joints):  # parents come first (hierarchy order)
            p = self.parents[j]
            if p < 0:
                out[:, j, :3, 3] = rest_p[j] + off
            else:
                out[:, j, :3, 3] = out[:, p, :3, 3] + np.einsum("tij,j->ti", d[:, p], rest_p[j] - rest_p[p])
        return out

    def posed(self, clip: Clip | str, times=None) -> np.ndarray:
        """(T, V, 3) float64 vertices at times of a clip (default every frame at the clip's fps)."""
        return self.pose(self.joint_world(clip, times))


def _local_trs(node: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray] | np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    return (
        np.asarray(node.get("translation", [0, 0, 0]), np.float64),
        np.asarray(node.get("rotation", [0, 0, 0, 1]), np.float64),
        np.asarray(node.get("scale", [1, 1, 1]), np.float64),
    )


def _scene_graph(gltf: dict) -> dict:
    """Parents, topological order and default local transforms of every node of the scene."""
    nodes = gltf.get("nodes", [])
    parent = np.full(len(nodes), -1, dtype=np.int64)
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            if not 0 <= c < len(nodes):
                raise GltfError(f"node {i} has a child {c} that does not exist")
            if parent[c] != -1:
                raise GltfError(f"node {c} has two parents: the node hierarchy is not a tree")
            parent[c] = i
    order: list[int] = []
    seen = np.zeros(len(nodes), dtype=bool)
    roots = [i for i in range(len(nodes)) if parent[i] == -1]
    stack = list(reversed(roots))
    while stack:
        i = stack.pop()
        if seen[i]:
            raise GltfError("the node hierarchy has a cycle")
        seen[i] = True
        order.append(i)
        stack.extend(reversed(nodes[i].get("children", [])))
    if not seen.all():
        raise GltfError("the node hierarchy has a cycle")
    return {"nodes": nodes, "parent": parent, "order": order, "local": [_local_trs(n) for n in nodes]}


def _node_world_at(scene: dict, clip: Clip | None, t: np.ndarray) -> np.ndarray:
    """(T, N, 4, 4) world transforms of every node at times ``t`` of a clip (None: default)."""
    n_t = len(t)
    driven: dict[int, dict[str, np.ndarray]] = {}
    if clip is not None:
        for ch in clip.channels:
            driven.setdefault(ch.node, {})[ch.path] = _sample_channel(ch, t)
    world = np.zeros((n_t, len(scene["nodes"]), 4, 4))
    for i in scene["order"]:
        loc = scene["local"][i]
        d = driven.get(i)
        if isinstance(loc, np.ndarray):
            if d:
                # A matrix node is not animatable per the specification; decompose to honour it anyway.
                tr, rq, sc = _decompose(loc)
                loc = (tr, rq, sc)
            else:
                m = np.broadcast_to(loc, (n_t, 4, 4))
        if not isinstance(loc, np.ndarray):
            tr, rq, sc = loc
            if d:
                tr = d.get("translation", np.broadcast_to(tr, (n_t, 3)))
                rq = d.get("rotation", np.broadcast_to(rq, (n_t, 4)))
                sc = d.get("scale", np.broadcast_to(sc, (n_t, 3)))
            m = trs_matrix(tr, rq, sc)
            m = np.broadcast_to(m, (n_t, 4, 4))
        p = scene["parent"][i]
        world[:, i] = m if p < 0 else world[:, p] @ m
    return world


def _decompose(m: np.ndarray):
    from scipy.spatial.transform import Rotation

    t = m[:3, 3].copy()
    s = np.linalg.norm(m[:3, :3], axis=0)
    r = m[:3, :3] / np.where(s > 0, s, 1.0)
    if np.linalg.det(r) < 0:
        s[0], r[:, 0] = -s[0], -r[:, 0]
    return t, Rotation.from_matrix(r).as_quat(), s


def _read_clips(f: _File, notes: list[str]) -> tuple[Clip, ...]:
    clips, weights_ignored = [], 0
    for ai, anim in enumerate(f.gltf.get("animations", [])):
        samplers = anim.get("samplers", [])
        channels = []
        for ch in anim.get("channels", []):
            target = ch.get("target", {})
            path = target.get("path")
            if "node" not in target:
                continue
            if path == "weights":
                weights_ignored += 1
                continue
            if path not in ("translation", "rotation", "scale"):
                continue
            s = samplers[ch["sampler"]]
            interp = s.get("interpolation", "LINEAR")
            if interp not in ("LINEAR", "STEP", "CUBICSPLINE"):
                raise GltfError(f"animation {ai}: unknown interpolation {interp!r}")
            times = _accessor(f, s["input"])[:, 0]
            vals = _accessor(f, s["output"])
            width = 4 if path == "rotation" else 3
            if vals.shape[1] != width:
                raise GltfError(f"animation {ai}: a {path} channel with {vals.shape[1]} components")
            if interp == "CUBICSPLINE":
                if len(vals) != 3 * len(times):
                    raise GltfError(f"animation {ai}: a CUBICSPLINE sampler needs 3 values per key")
                vals = vals.reshape(len(times), 3, width)
            elif len(vals) != len(times):
                raise GltfError(f"animation {ai}: a sampler with {len(times)} keys and {len(vals)} values")
            if len(times) == 0:
                continue
            if np.any(np.diff(times) < 0):
                raise GltfError(f"animation {ai}: key times are not increasing")
            channels.append(_Channel(int(target["node"]), path, interp, times, vals))
        if channels:
            dur = max(float(c.times[-1]) for c in channels)
            name = anim.get("name") or f"animation_{ai}"
            extras = anim.get("extras")
            declared = extras.get("fps") if isinstance(extras, dict) else None
            fps, agrees = clip_fps([c.times for c in channels], declared)
            if not agrees:
                notes.append(
                    f"clip {name!r}: extras.fps {declared} disagrees with its key times: read at {fps:g} fps"
                )
            clips.append(Clip(name, dur, tuple(channels), fps))
    if weights_ignored:
        notes.append(f"ignored {weights_ignored} morph-target weight channels (the pose is the skeleton's)")
    return tuple(clips)


def _primitive_arrays(f: _File, prim: dict) -> dict[str, np.ndarray]:
    """Attributes and ``indices`` of a primitive, Draco-decoded when it is compressed."""
    ext = prim.get("extensions", {})
    if _DRACO in ext:
        from zptlib.io.gltf_compression import decode_draco_primitive

        d = decode_draco_primitive(f.gltf, prim, f.view_bytes)
        out = {}
        for name, v in d.attributes.items():
            a = np.asarray(v)
            acc = f.gltf["accessors"][prim["attributes"][name]] if name in prim.get("attributes", {}) else {}
            vals = a.astype(np.float64)
            if acc.get("normalized") and np.issubdtype(a.dtype, np.integer):
                vals = np.maximum(vals / np.iinfo(a.dtype).max, -1.0)  # as _accessor decodes them
            out[name] = vals
        out["indices"] = np.asarray(d.indices, dtype=np.int64).reshape(-1)
        return out
    out = {name: _accessor(f, idx) for name, idx in prim.get("attributes", {}).items()}
    if "indices" in prim:
        out["indices"] = _accessor(f, prim["indices"])[:, 0].astype(np.int64)
    return out


def _triangles(idx: np.ndarray, mode: int, n: int) -> np.ndarray:
    if mode == 4:
        return idx.reshape(-1, 3)
    if mode == 5:  # strip: alternate the winding so every triangle faces the same way
        tri = np.stack([idx[:-2], idx[1:-1], idx[2:]], axis=1)
        tri[1::2] = tri[1::2][:, [1, 0, 2]]
        return tri
    if mode == 6:  # fan
        return np.stack([np.full(len(idx) - 2, idx[0]), idx[1:-1], idx[2:]], axis=1)
    return np.zeros((0, 3), np.int64)


def read_rig(path) -> RiggedMesh:
    """Read a rigged character from a ``.glb``, ``.gltf`` or ``.vrm`` file.

    Parameters
    ----------
    path : str or Path.

    Returns
    -------
    :class:`RiggedMesh`: the rest mesh (bind pose, scene frame), the skeleton, the skin and the clips.

    Raises
    ------
    FileNotFoundError
        No such file.
    GltfError
        Not a glTF 2.0 file, a truncated buffer, an extension this reader does not know, a file with
        no skin, no triangle mesh, or joints whose hierarchy is not a tree.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"glTF file not found: {path}")
    f = _open(path)
    g = f.gltf
    notes = f.notes
    scene = _scene_graph(g)
    skins = g.get("skins", [])
    if not skins:
        raise GltfError(f"{path}: has no skin (not a rigged character); read it with zptlib.io.meshio")
    default = _node_world_at(scene, None, np.zeros(1))[0]  # (N, 4, 4)

    joint_nodes: list[int] = []
    for s in skins:
        for j in s.get("joints", []):
            if j not in joint_nodes:
                joint_nodes.append(int(j))
    # Joints are kept in the file's hierarchy order, so parents come before children.
    rank = {n: k for k, n in enumerate(scene["order"])}
    joint_nodes.sort(key=rank.__getitem__)
    jindex = {n: k for k, n in enumerate(joint_nodes)}

    bones_joint: list[int] = []
    bones_ibm: list[np.ndarray] = []
    bones_skinned: list[bool] = []
    verts, faces, vb, vw = [], [], [], []
    n_v = 0
    morph = static = points = 0
    in_scene = _scene_nodes(g, scene)
    for ni, node in enumerate(scene["nodes"]):
        if "mesh" not in node or ni not in in_scene:
            continue
        mesh = g["meshes"][node["mesh"]]
        skin_i = node.get("skin")
        for prim in mesh.get("primitives", []):
            mode = prim.get("mode", 4)
            if mode not in (4, 5, 6):
                points += 1
                continue
            a = _primitive_arrays(f, prim)
            if "POSITION" not in a:
                continue
            pos = a["POSITION"][:, :3]
            nv = len(pos)
            idx = a.get("indices", np.arange(nv, dtype=np.int64))
            tri = _triangles(idx, mode, nv)
            if prim.get("targets"):
                morph += 1
            if skin_i is not None and "JOINTS_0" in a and "WEIGHTS_0" in a:
                skin = skins[skin_i]
                sj = [int(j) for j in skin["joints"]]
                ibm = (
                    _accessor(f, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
                    if "inverseBindMatrices" in skin
                    else np.broadcast_to(np.eye(4), (len(sj), 4, 4))
                )
                if len(ibm) < len(sj):
                    raise GltfError(f"{path}: skin {skin_i} has fewer inverse bind matrices than joints")
                base = len(bones_joint)
                bones_joint += [jindex[j] for j in sj]
                bones_ibm += list(ibm[: len(sj)])
                bones_skinned += [True] * len(sj)
                js = [a["JOINTS_0"]] + [a[f"JOINTS_{k}"] for k in range(1, 4) if f"JOINTS_{k}" in a]
                ws = [a["WEIGHTS_0"]] + [a[f"WEIGHTS_{k}"] for k in range(1, 4) if f"WEIGHTS_{k}" in a]
                jj = np.concatenate(js[: len(ws)], axis=1).astype(np.int64)
                ww = np.concatenate(ws[: len(js)], axis=1)
                if jj.size and jj.max() >= len(sj):
                    raise GltfError(
                        f"{path}: a vertex refers to joint {jj.max()} of a skin with {len(sj)} joints"
                    )
                ww = np.where(ww > 0, ww, 0.0)
                tot = ww.sum(axis=1, keepdims=True)
                unweighted = tot[:, 0] <= 0
                ww = np.where(unweighted[:, None], 0.0, ww / np.where(tot > 0, tot, 1.0))
                ww[unweighted, 0] = 1.0  # a vertex with no weight follows its first listed joint
                vb.append(jj + base)
                vw.append(ww)
                verts.append(pos)  # bind space; placed below once the bones are known
            else:
                # An unskinned mesh: rigidly attached to its nearest joint ancestor, or static.
                anc = scene["parent"][ni]
                while anc >= 0 and anc not in jindex:
                    anc = scene["parent"][anc]
                world = default[ni]
                if anc < 0:
                    static += 1
                    anc = joint_nodes[0]  # outside the skeleton: it follows the skeleton's root
                off = np.linalg.inv(default[anc]) @ world
                bones_joint.append(jindex[anc])
                bones_ibm.append(off)
                bones_skinned.append(False)
                vb.append(np.full((nv, 1), len(bones_joint) - 1, np.int64))
                vw.append(np.ones((nv, 1)))
                verts.append(pos)
            faces.append(tri + n_v)
            n_v += nv
    if not verts:
        raise GltfError(f"{path}: has a skin but no triangle mesh")
    if points:
        notes.append(f"ignored {points} point or line primitives")
    if morph:
        notes.append(f"ignored the morph targets of {morph} primitives (the rest is the base mesh)")
    if static:
        notes.append(f"{static} meshes outside the skeleton: attached rigidly to the skeleton's root joint")

    k = max(a.shape[1] for a in vb)
    vertex_bones = np.concatenate([np.pad(a, ((0, 0), (0, k - a.shape[1]))) for a in vb])
    vertex_weights = np.concatenate([np.pad(a, ((0, 0), (0, k - a.shape[1]))) for a in vw])
    bone_joint = np.asarray(bones_joint, dtype=np.int64)
    bone_offset = np.asarray(bones_ibm, dtype=np.float64)
    skinned = np.asarray(bones_skinned, dtype=bool)
    gj = default[np.asarray(joint_nodes)]  # (J, 4, 4) the file's default pose
    pos_all = np.concatenate(verts)

    # Rest = bind pose. T_b = G_j IBM_b maps bind space to the scene; one T for every skinned bone
    # means the file's nodes are the bind pose (up to one transform of the whole skeleton).
    t_b = gj[bone_joint] @ bone_offset
    rest_joints = gj
    if skinned.any():
        ts = t_b[skinned]
        scale = max(float(np.abs(ts[:, :3, :3]).max()), 1e-12)
        extent = float(np.ptp(pos_all, axis=0).max()) or 1.0
        spread = float(np.abs(ts[:, :3, :3] - ts[:1, :3, :3]).max()) / scale
        # Translations are compared at the character's size, not in absolute file units.
        spread_t = float(np.abs(ts[:, :3, 3] - ts[:1, :3, 3]).max()) / (extent * scale)
        if spread > 1e-4 or spread_t > 1e-4:
            # The nodes are posed: rebuild the bind pose from the IBMs. Bind space sits in the
            # scene either as the skeleton's parent node (an armature) or as the scene itself;
            # of the two, the one whose rebuilt skeleton lies closest to the file's own joints.
            root_node = joint_nodes[int(np.argmin([rank[n] for n in joint_nodes]))]
            parent = scene["parent"][root_node]
            cands = [np.eye(4)] + ([default[parent]] if parent >= 0 else [])
            best = None
            for g0 in cands:
                trial = gj.copy()
                for b in np.flatnonzero(skinned):
                    trial[bone_joint[b]] = g0 @ np.linalg.inv(bone_offset[b])
                err = float(np.linalg.norm(trial[:, :3, 3] - gj[:, :3, 3], axis=1).mean())
                if best is None or err < best[0]:
                    best = (err, trial)
            rest_joints = best[1]
            t_b = rest_joints[bone_joint] @ bone_offset
            notes.append(
                "the file's nodes are not in the bind pose: the rest is the bind pose rebuilt from the "
                "inverse bind matrices"
            )
    ph = np.concatenate([pos_all, np.ones((len(pos_all), 1))], axis=1)
    rest_v = np.zeros((len(pos_all), 3))
    for c in range(k):
        rest_v += vertex_weights[:, c : c + 1] * np.einsum("vij,vj->vi", t_b[vertex_bones[:, c], :3, :], ph)
    vertex_joints = bone_joint[vertex_bones]
    if not np.isfinite(rest_v).all():
        raise GltfError(f"{path}: the rest pose has NaN or infinite coordinates (singular transforms?)")

    parents = np.full(len(joint_nodes), -1, dtype=np.int64)
    for k_j, n in enumerate(joint_nodes):
        p = scene["parent"][n]
        while p >= 0 and p not in jindex:
            p = scene["parent"][p]
        parents[k_j] = jindex[p] if p >= 0 else -1
    names = tuple(scene["nodes"][n].get("name") or f"node_{n}" for n in joint_nodes)
    forward = "+z"
    ext = g.get("extensions", {})
    if "VRM" in ext and "VRMC_vrm" not in ext:
        forward = "-z"  # VRM 0.x avatars face -Z; VRM 1.0 faces +Z like glTF
        notes.append("a VRM 0.x avatar: faces -Z")
    clips = _read_clips(f, notes)
    faces_all = np.concatenate(faces).astype(np.int64)
    return RiggedMesh(
        vertices=rest_v, faces=faces_all, joint_names=names, parents=parents, rest_joints=rest_joints,
        vertex_joints=vertex_joints, vertex_weights=vertex_weights, clips=clips, nodes=np.asarray(joint_nodes, dtype=np.int64),
        forward=forward, notes=tuple(notes), _scene=scene,
    )  # fmt: skip


def _scene_nodes(gltf: dict, scene: dict) -> set[int]:
    """Nodes of the default scene (every node when the file names no scene)."""
    scenes = gltf.get("scenes", [])
    if not scenes:
        return set(range(len(scene["nodes"])))
    roots = scenes[gltf.get("scene", 0)].get("nodes", [])
    out, stack = set(), list(roots)
    while stack:
        i = stack.pop()
        out.add(i)
        stack.extend(scene["nodes"][i].get("children", []))
    return out


@dataclass(frozen=True)
class GltfMesh:
    """The triangles of a glTF scene, as :func:`read_mesh` reads them.

    Attributes
    ----------
    vertices : (V, 3) float64 in the scene's world frame (a rigged file: its bind pose).
    faces : (F, 3) int64.
    rigged : the file has a skin.
    forward : ``"+z"`` (glTF) or ``"-z"`` (VRM 0.x).
    notes : what was read or ignored.
    """

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    rigged: bool = False
    forward: str = "+z"
    notes: tuple[str, ...] = ()


def read_mesh(path) -> GltfMesh:
    """Every triangle of a glTF / GLB / VRM scene with its node transforms applied.

    A rigged file is read by :func:`read_rig` (its bind pose: an exporter's armature transform
    applied, the skinned mesh node's own transform ignored as the specification says); a static
    one merges its meshes through the node hierarchy of its default scene (a mirroring node's
    triangles flipped so they still face out). Draco and meshopt compression are decoded.

    Raises
    ------
    FileNotFoundError, GltfError
        As :func:`read_rig`; a scene with no triangles.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"glTF file not found: {path}")
    f = _open(path)
    g = f.gltf
    if g.get("skins"):
        r = read_rig(path)
        note = f"a rigged glTF ({r.num_joints} joints, {len(r.clips)} clips): read in its bind pose"
        return GltfMesh(r.vertices, r.faces, True, r.forward, (note, *r.notes))
    scene = _scene_graph(g)
    world = _node_world_at(scene, None, np.zeros(1))[0]
    keep = _scene_nodes(g, scene)
    vs, fs, n, flipped, skipped = [], [], 0, 0, 0
    for ni in scene["order"]:
        node = scene["nodes"][ni]
        if "mesh" not in node or ni not in keep:
            continue
        m = world[ni]
        for prim in g["meshes"][node["mesh"]].get("primitives", []):
            mode = prim.get("mode", 4)
            if mode not in (4, 5, 6):
                skipped += 1
                continue
            a = _primitive_arrays(f, prim)
            if "POSITION" not in a:
                continue
            pos = a["POSITION"][:, :3]
            tri = _triangles(a.get("indices", np.arange(len(pos), dtype=np.int64)), mode, len(pos))
            if np.linalg.det(m[:3, :3]) < 0:
                tri, flipped = tri[:, ::-1], flipped + 1
            vs.append(pos @ m[:3, :3].T + m[:3, 3])
            fs.append(tri + n)
            n += len(pos)
    if not vs:
        raise GltfError(f"{path}: contains no triangle mesh")
    notes = f.notes
    if len(vs) > 1:
        notes.append(f"merged {len(vs)} primitives with their node transforms")
    if flipped:
        notes.append(f"{flipped} mirrored scene nodes: their triangles' winding flipped")
    if skipped:
        notes.append(f"ignored {skipped} point or line primitives")
    forward = "-z" if "VRM" in g.get("extensions", {}) and "VRMC_vrm" not in g.get("extensions", {}) else "+z"
    return GltfMesh(np.concatenate(vs), np.concatenate(fs).astype(np.int64), False, forward, tuple(notes))
