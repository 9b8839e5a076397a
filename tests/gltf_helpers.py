"""Small hand-built glTF files for the rig reader's tests."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
_COMP = {
    np.dtype(np.float32): 5126,
    np.dtype(np.uint16): 5123,
    np.dtype(np.uint32): 5125,
    np.dtype(np.uint8): 5121,
}


class GltfBuilder:
    """Accumulates buffer views and accessors; writes a GLB or a .gltf + .bin pair."""

    def __init__(self) -> None:
        self.bin = bytearray()
        self.json: dict = {"asset": {"version": "2.0"}, "bufferViews": [], "accessors": []}
        #: Buffers after the BIN chunk's (buffer 0), e.g. a data-URI buffer of compressed streams.
        self.extra_buffers: list[dict] = []

    def accessor(self, array, *, width: int | None = None, normalized: bool = False) -> int:
        a = np.ascontiguousarray(array)
        w = width or (a.shape[1] if a.ndim > 1 else 1)
        while len(self.bin) % 4:
            self.bin.append(0)
        off = len(self.bin)
        self.bin += a.tobytes()
        self.json["bufferViews"].append({"buffer": 0, "byteOffset": off, "byteLength": a.nbytes})
        acc = {
            "bufferView": len(self.json["bufferViews"]) - 1,
            "componentType": _COMP[a.dtype],
            "count": int(a.size // w),
            "type": _TYPES[w],
        }
        if normalized:
            acc["normalized"] = True
        if a.dtype == np.float32 and w == 3:
            flat = a.reshape(-1, 3)
            acc["min"], acc["max"] = flat.min(0).tolist(), flat.max(0).tolist()
        self.json["accessors"].append(acc)
        return len(self.json["accessors"]) - 1

    def write_glb(self, path: Path) -> Path:
        while len(self.bin) % 4:
            self.bin.append(0)
        self.json["buffers"] = [{"byteLength": len(self.bin)}, *self.extra_buffers]
        js = json.dumps(self.json).encode()
        js += b" " * (-len(js) % 4)
        total = 12 + 8 + len(js) + 8 + len(self.bin)
        out = struct.pack("<III", 0x46546C67, 2, total)
        out += struct.pack("<II", len(js), 0x4E4F534A) + js
        out += struct.pack("<II", len(self.bin), 0x004E4942) + bytes(self.bin)
        path.write_bytes(out)
        return path

    def write_gltf(self, path: Path) -> Path:
        bin_path = path.with_suffix(".bin")
        bin_path.write_bytes(bytes(self.bin))
        self.json["buffers"] = [{"byteLength": len(self.bin), "uri": bin_path.name}]
        path.write_text(json.dumps(self.json))
        return path


def quat(axis, deg) -> np.ndarray:
    """glTF quaternion (x, y, z, w) of a rotation by ``deg`` degrees about ``axis``."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    h = np.radians(deg) / 2
    return np.concatenate([a * np.sin(h), [np.cos(h)]])


def two_bone_rig(armature: dict | None = None, *, unit: float = 1.0):
    """A vertical bar of 8 vertices skinned to a root joint (bottom half) and a child joint at
    height 1 (top half), in file units ``unit`` per metre-of-rest; an optional armature node above.

    Returns the builder (no animation yet), the bind-space vertices and the node indices.
    """
    b = GltfBuilder()
    v = np.array(
        [[x, y, z] for y in (0.0, 2.0) for x in (-0.1, 0.1) for z in (-0.1, 0.1)], dtype=np.float32
    ) * unit  # fmt: skip
    f = np.array(
        [[0, 1, 5], [0, 5, 4], [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]], np.uint16
    )
    joints = np.zeros((8, 4), np.uint8)
    joints[4:, 0] = 1
    weights = np.zeros((8, 4), np.float32)
    weights[:, 0] = 1.0
    pos = b.accessor(v)
    idx = b.accessor(f.reshape(-1), width=1)
    ja = b.accessor(joints)
    wa = b.accessor(weights)
    # Bind: root at the origin, child at height 1 * unit, both unrotated, in bind space.
    ibm = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
    ibm[1, 1, 3] = -1.0 * unit
    ibm_acc = b.accessor(ibm.transpose(0, 2, 1).reshape(-1, 16), width=16)  # column-major
    nodes = [
        {"name": "Hips", "children": [1]},  # 0: root joint
        {"name": "Spine", "translation": [0.0, 1.0 * unit, 0.0]},  # 1: child joint
        {"name": "body", "mesh": 0, "skin": 0},  # 2: skinned mesh node
    ]
    roots = [0, 2]
    if armature is not None:
        nodes.append(dict(armature, name="Armature", children=[0, 2]))
        roots = [3]
    b.json.update(
        nodes=nodes,
        scenes=[{"nodes": roots}],
        scene=0,
        meshes=[
            {
                "primitives": [
                    {"attributes": {"POSITION": pos, "JOINTS_0": ja, "WEIGHTS_0": wa}, "indices": idx}
                ]
            }
        ],
        skins=[{"joints": [0, 1], "inverseBindMatrices": ibm_acc}],
    )
    return b, v.astype(np.float64), {"root": 0, "child": 1, "mesh": 2}
