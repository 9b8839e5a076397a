"""Decoding compressed glTF 2.0 geometry: Draco mesh primitives and meshopt buffer views.

Two extensions compress the binary data of a glTF file, and the rigged-glTF reader calls the two
entry points here for them:

* ``KHR_draco_mesh_compression`` compresses a whole mesh primitive into one buffer view;
  :func:`decode_draco_primitive` decodes it with the ``DracoPy`` package (an optional dependency,
  imported on first use) into indices and per-vertex attributes typed as the primitive's accessors
  declare.
* ``EXT_meshopt_compression`` and ``KHR_meshopt_compression`` compress single buffer views;
  :func:`decode_meshopt_view` decodes one into the bytes the uncompressed view would hold. This
  decoder is pure numpy, written from the extensions' specification (Appendix A, bitstream, and
  Appendix B, filters): the attribute codec (mode ``ATTRIBUTES``, versions 0 and, for the KHR
  extension, 1), the triangle codec (``TRIANGLES``), the index sequence codec (``INDICES``) and
  the ``OCTAHEDRAL``, ``QUATERNION``, ``EXPONENTIAL`` and ``COLOR`` filters.

The attribute codec's byte groups are located by a short Python loop (their sizes depend on
their contents) and then unpacked for all groups at once; the triangle codec is inherently
sequential and runs one Python step per triangle, about 1 us each.

Malformed input raises :class:`GltfCompressionError` (a ``ValueError``) naming what is wrong,
never an ``IndexError`` from deep inside the decoder.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "DRACO_EXTENSION",
    "MESHOPT_EXTENSIONS",
    "GltfCompressionError",
    "DracoPrimitive",
    "MeshoptView",
    "decode_draco_primitive",
    "decode_meshopt_view",
    "meshopt_view_params",
    "decode_meshopt_attributes",
    "decode_meshopt_triangles",
    "decode_meshopt_indices",
    "apply_meshopt_filter",
]

DRACO_EXTENSION = "KHR_draco_mesh_compression"
#: Extension names of the meshopt codec; the KHR one adds attribute codec v1 and the COLOR filter.
MESHOPT_EXTENSIONS = ("KHR_meshopt_compression", "EXT_meshopt_compression")
DRACO_PIN = "DracoPy==2.2.0"

#: glTF accessor componentType -> numpy dtype (little-endian, as glTF stores them).
COMPONENT_DTYPES = {
    5120: np.dtype("i1"),
    5121: np.dtype("u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
#: glTF accessor type -> number of components.
TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}

MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR")

# Bitstream constants of the meshopt codecs (Appendix A of the specification).
_VERTEX_HEADER = 0xA0
_TRIANGLE_HEADER = 0xE1
_SEQUENCE_HEADER = 0xD1
_TRIANGLE_TAIL = 16  # the codeaux table
_SEQUENCE_TAIL = 4
_VERTEX_TAIL_MIN = {0: 32, 1: 24}
#: Bits per delta of each 2-bit group header, for v0 and for v1's control modes 0 and 1.
_GROUP_BITS = {None: (0, 2, 4, 8), 0: (0, 1, 2, 4), 1: (1, 2, 4, 8)}


class GltfCompressionError(ValueError):
    """Compressed glTF data that cannot be decoded: malformed, truncated, or of an unsupported kind."""


@dataclass(frozen=True)
class DracoPrimitive:
    """A decoded Draco mesh primitive.

    Attributes
    ----------
    indices : (F*3,) uint32
        Triangle list, three vertex indices per triangle (empty for a point cloud).
    attributes : dict[str, ndarray]
        glTF attribute name (``POSITION``, ``NORMAL``, ``TEXCOORD_0``, ``JOINTS_0``, ``WEIGHTS_0``,
        ...) -> (N, k) array of the dtype of the primitive's accessor for it (e.g. ``(N, 3) float32``
        positions, ``(N, 4) uint16`` joints). Integer arrays of ``normalized`` accessors hold the
        stored integers, exactly as an uncompressed buffer view would.
    """

    indices: np.ndarray
    attributes: dict[str, np.ndarray]


@dataclass(frozen=True)
class MeshoptView:
    """The parameters of a meshopt-compressed buffer view (its extension object, with defaults).

    Attributes
    ----------
    extension : str
        ``"EXT_meshopt_compression"`` or ``"KHR_meshopt_compression"``.
    buffer : int
        Index of the buffer holding the compressed bytes.
    byte_offset, byte_length : int
        Where the compressed bytes lie in that buffer.
    byte_stride : int
        Size of one decoded element in bytes.
    count : int
        Number of decoded elements (vertices, or indices for the two index modes).
    mode : str
        ``"ATTRIBUTES"``, ``"TRIANGLES"`` or ``"INDICES"``.
    filter : str
        ``"NONE"``, ``"OCTAHEDRAL"``, ``"QUATERNION"``, ``"EXPONENTIAL"`` or ``"COLOR"``.
    """

    extension: str
    buffer: int
    byte_offset: int
    byte_length: int
    byte_stride: int
    count: int
    mode: str
    filter: str


# --------------------------------------------------------------------------------------------------
# Draco


def decode_draco_primitive(
    gltf: dict, primitive: dict, buffer_view_bytes: Callable[[int], bytes]
) -> DracoPrimitive:
    """Decode a ``KHR_draco_mesh_compression`` mesh primitive.

    Parameters
    ----------
    gltf : dict
        The parsed glTF JSON; its ``accessors`` describe the decoded attributes.
    primitive : dict
        A mesh primitive with ``extensions["KHR_draco_mesh_compression"] = {"bufferView": i,
        "attributes": {name: draco_unique_id, ...}}``.
    buffer_view_bytes : callable
        ``buffer_view_bytes(i)`` returns the raw bytes of buffer view ``i``.

    Returns
    -------
    DracoPrimitive
        ``indices`` (F*3,) uint32, always a triangle list (Draco stores triangles, whatever the
        primitive's ``mode``), and, for every attribute named in the extension, an (N, k) array of
        its accessor's componentType. Attributes of the primitive that the extension does not
        name are not in the Draco data and are left to the caller (they are stored uncompressed).

    Raises
    ------
    GltfCompressionError
        DracoPy is not installed, the extension object is malformed, the Draco data does not decode,
        lacks an attribute the extension names, or disagrees with the accessors (component count,
        vertex count, values out of the accessor type's range).
    """
    ext = (primitive.get("extensions") or {}).get(DRACO_EXTENSION)
    if not isinstance(ext, dict):
        raise GltfCompressionError(f"primitive has no {DRACO_EXTENSION} extension object")
    if not isinstance(ext.get("bufferView"), int):
        raise GltfCompressionError(f"{DRACO_EXTENSION}: 'bufferView' must be an integer index")
    unique_ids = ext.get("attributes")
    if not isinstance(unique_ids, dict) or not all(isinstance(v, int) for v in unique_ids.values()):
        raise GltfCompressionError(f"{DRACO_EXTENSION}: 'attributes' must map names to Draco unique ids")

    draco = _import_dracopy()
    data = bytes(buffer_view_bytes(ext["bufferView"]))
    try:
        decoded = draco.decode(data)
    except Exception as exc:  # DracoPy's errors (FileTypeException, ...) subclass only Exception
        raise GltfCompressionError(
            f"{DRACO_EXTENSION}: buffer view {ext['bufferView']} is not decodable Draco data ({exc})"
        ) from exc

    faces = getattr(decoded, "faces", None)
    if faces is None:
        indices = np.zeros(0, np.uint32)
    else:
        indices = np.ascontiguousarray(np.asarray(faces).reshape(-1), dtype=np.uint32)
    by_id = {int(a["unique_id"]): a for a in decoded.attributes}

    accessors = gltf.get("accessors", [])
    attributes: dict[str, np.ndarray] = {}
    n_vertices = None
    for name, uid in unique_ids.items():
        if uid not in by_id:
            raise GltfCompressionError(
                f"{DRACO_EXTENSION}: attribute {name} has Draco unique id {uid}, which the Draco data "
                f"does not contain (it has ids {sorted(by_id)})"
            )
        values = np.asarray(by_id[uid]["data"])
        if values.ndim == 1:
            values = values[:, None]
        acc_index = (primitive.get("attributes") or {}).get(name)
        if acc_index is None:
            # No accessor to say the type: keep what Draco stored.
            arr = values
        else:
            if not isinstance(acc_index, int) or not 0 <= acc_index < len(accessors):
                raise GltfCompressionError(f"attribute {name}: accessor {acc_index!r} does not exist")
            arr = _as_accessor(values, accessors[acc_index], name)
        if n_vertices is not None and len(arr) != n_vertices:
            raise GltfCompressionError(
                f"{DRACO_EXTENSION}: attribute {name} has {len(arr)} values, others {n_vertices}"
            )
        n_vertices = len(arr)
        attributes[name] = arr
    if n_vertices is not None and len(indices) and int(indices.max()) >= n_vertices:
        raise GltfCompressionError(
            f"{DRACO_EXTENSION}: a triangle refers to vertex {int(indices.max())} of {n_vertices}"
        )
    return DracoPrimitive(indices=indices, attributes=attributes)


def _import_dracopy() -> Any:
    try:
        return importlib.import_module("DracoPy")
    except ImportError as exc:
        raise GltfCompressionError(
            f"this glTF file is Draco-compressed ({DRACO_EXTENSION}); install DracoPy "
            f"(pip install {DRACO_PIN})"
        ) from exc


def _as_accessor(values: np.ndarray, accessor: dict, name: str) -> np.ndarray:
    """Draco's decoded (N, k) values as the (N, k) array the accessor declares.

    Draco hands back its own storage type (DracoPy widens small integers to uint32 and dequantises
    positions to float32), so the values are converted to the accessor's componentType: floats to
    a normalized integer type are rescaled, floats to an unnormalized integer type are rounded, and
    integers must fit the target type.
    """
    ctype = accessor.get("componentType")
    if ctype not in COMPONENT_DTYPES:
        raise GltfCompressionError(f"attribute {name}: unknown accessor componentType {ctype!r}")
    dtype = COMPONENT_DTYPES[ctype]
    width = TYPE_WIDTHS.get(accessor.get("type"))
    if width is None:
        raise GltfCompressionError(f"attribute {name}: unknown accessor type {accessor.get('type')!r}")
    if values.shape[1] != width:
        raise GltfCompressionError(
            f"attribute {name}: Draco stores {values.shape[1]} components, its accessor is "
            f"{accessor.get('type')} ({width})"
        )
    count = accessor.get("count")
    if count is not None and count != len(values):
        raise GltfCompressionError(
            f"attribute {name}: Draco decoded {len(values)} vertices, its accessor says {count}"
        )
    if dtype.kind == "f":
        return values.astype(dtype)
    info = np.iinfo(dtype)
    if values.dtype.kind == "f":
        if not np.all(np.isfinite(values)):
            raise GltfCompressionError(f"attribute {name}: non-finite values for an integer accessor")
        if accessor.get("normalized"):
            # glTF's normalisation: unsigned c / max, signed max(c / max, -1), so scale by max.
            lo = -1.0 if info.min < 0 else 0.0
            values = np.clip(values, lo, 1.0) * info.max
        values = np.rint(values)
    if values.size and (values.min() < info.min or values.max() > info.max):
        raise GltfCompressionError(
            f"attribute {name}: Draco values [{values.min()}, {values.max()}] do not fit its accessor's {dtype}"
        )
    return values.astype(dtype)


# --------------------------------------------------------------------------------------------------
# meshopt: the buffer view


def meshopt_view_params(view: dict) -> MeshoptView:
    """Read and validate the meshopt extension object of a buffer view.

    Parameters
    ----------
    view : dict
        A glTF bufferView with ``extensions["EXT_meshopt_compression"]`` or
        ``extensions["KHR_meshopt_compression"]``.

    Returns
    -------
    MeshoptView

    Raises
    ------
    GltfCompressionError
        No meshopt extension, a missing or mistyped property, an unknown mode or filter, or a
        stride/count/filter combination the specification forbids.
    """
    exts = view.get("extensions") or {}
    names = [k for k in MESHOPT_EXTENSIONS if k in exts]
    if not names:
        raise GltfCompressionError(
            "buffer view has no EXT_meshopt_compression/KHR_meshopt_compression extension"
        )
    if len(names) > 1:
        raise GltfCompressionError("buffer view uses both EXT_ and KHR_meshopt_compression (not allowed)")
    name = names[0]
    ext = exts[name]
    if not isinstance(ext, dict):
        raise GltfCompressionError(f"{name}: the extension object is not a JSON object")

    def integer(key: str, default: int | None = None) -> int:
        v = ext.get(key, default)
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise GltfCompressionError(f"{name}: '{key}' must be a non-negative integer, got {v!r}")
        return v

    p = MeshoptView(
        extension=name,
        buffer=integer("buffer"),
        byte_offset=integer("byteOffset", 0),
        byte_length=integer("byteLength"),
        byte_stride=integer("byteStride"),
        count=integer("count"),
        mode=ext.get("mode"),
        filter=ext.get("filter", "NONE"),
    )
    if p.mode not in MODES:
        raise GltfCompressionError(f"{name}: unknown mode {p.mode!r} (expected one of {', '.join(MODES)})")
    if p.filter not in FILTERS:
        raise GltfCompressionError(
            f"{name}: unknown filter {p.filter!r} (expected one of {', '.join(FILTERS)})"
        )
    if p.filter == "COLOR" and name == "EXT_meshopt_compression":
        raise GltfCompressionError(f"{name}: the COLOR filter exists only in KHR_meshopt_compression")
    s = p.byte_stride
    if p.mode == "ATTRIBUTES":
        if s % 4 or not 4 <= s <= 256:
            raise GltfCompressionError(
                f"{name}: ATTRIBUTES needs byteStride a multiple of 4 in [4, 256], got {s}"
            )
    else:
        if s not in (2, 4):
            raise GltfCompressionError(f"{name}: {p.mode} needs byteStride 2 or 4, got {s}")
        if p.filter != "NONE":
            raise GltfCompressionError(f"{name}: {p.mode} takes no filter, got {p.filter}")
        if p.mode == "TRIANGLES" and p.count % 3:
            raise GltfCompressionError(f"{name}: TRIANGLES needs count divisible by 3, got {p.count}")
    allowed = {"OCTAHEDRAL": (4, 8), "QUATERNION": (8,), "COLOR": (4, 8)}.get(p.filter)
    if allowed is not None and s not in allowed:
        raise GltfCompressionError(
            f"{name}: filter {p.filter} needs byteStride {' or '.join(map(str, allowed))}, got {s}"
        )
    length = view.get("byteLength")
    if length is not None and length != s * p.count:
        raise GltfCompressionError(
            f"{name}: the buffer view's byteLength {length} is not byteStride*count = {s * p.count}"
        )
    return p


def decode_meshopt_view(gltf: dict, view: dict, buffer_bytes: Callable[[int], bytes]) -> bytes:
    """Decode a meshopt-compressed buffer view into the bytes of the uncompressed view.

    Parameters
    ----------
    gltf : dict
        The parsed glTF JSON (its ``buffers`` are checked against the extension's ``buffer``).
    view : dict
        The bufferView, with ``extensions["EXT_meshopt_compression"]`` or
        ``["KHR_meshopt_compression"]`` = ``{"buffer", "byteOffset", "byteLength", "byteStride",
        "count", "mode", "filter"}``.
    buffer_bytes : callable
        ``buffer_bytes(b)`` returns the whole bytes of buffer ``b``.

    Returns
    -------
    bytes
        ``count * byteStride`` bytes laid out as the uncompressed buffer view (tightly packed
        elements of ``byteStride`` bytes; indices as little-endian uint16 or uint32).

    Raises
    ------
    GltfCompressionError
        Malformed extension object, compressed range outside its buffer, bad header byte, truncated
        or overlong bitstream, an attribute codec version the extension does not allow.
    """
    p = meshopt_view_params(view)
    buffers = gltf.get("buffers")
    if isinstance(buffers, list) and not p.buffer < len(buffers):
        raise GltfCompressionError(
            f"{p.extension}: buffer {p.buffer} does not exist ({len(buffers)} buffers)"
        )
    buf = buffer_bytes(p.buffer)
    end = p.byte_offset + p.byte_length
    if end > len(buf):
        raise GltfCompressionError(
            f"{p.extension}: compressed bytes [{p.byte_offset}, {end}) run past the end of buffer "
            f"{p.buffer} ({len(buf)} bytes; truncated file?)"
        )
    data = bytes(buf[p.byte_offset : end])
    if p.mode == "ATTRIBUTES":
        versions = (0, 1) if p.extension == "KHR_meshopt_compression" else (0,)
        out = decode_meshopt_attributes(data, p.count, p.byte_stride, versions=versions)
        out = apply_meshopt_filter(out, p.filter)
        return out.tobytes()
    if p.mode == "TRIANGLES":
        idx = decode_meshopt_triangles(data, p.count)
    else:
        idx = decode_meshopt_indices(data, p.count)
    return idx.astype("<u2" if p.byte_stride == 2 else "<u4").tobytes()


# --------------------------------------------------------------------------------------------------
# meshopt: mode ATTRIBUTES


def _sentinel_counts() -> dict[int, np.ndarray]:
    """Per byte value, how many of its 1-, 2- and 4-bit fields are all ones (an escaped delta)."""
    v = np.arange(256)
    out = {}
    for bits in (1, 2, 4):
        mask = (1 << bits) - 1
        out[bits] = sum((((v >> s) & mask) == mask).astype(np.int64) for s in range(0, 8, bits))
    return out


_SENTINELS = _sentinel_counts()
_LANE = np.arange(16)
#: Per bit width: which packed byte holds delta m of a group, and at what shift. 1-bit deltas are
#: packed from the least significant bit, 2- and 4-bit ones from the most significant.
_UNPACK = {
    1: (_LANE >> 3, _LANE & 7),
    2: (_LANE >> 2, 6 - 2 * (_LANE & 3)),
    4: (_LANE >> 1, 4 - 4 * (_LANE & 1)),
}


def decode_meshopt_attributes(
    data: bytes, count: int, stride: int, versions: tuple[int, ...] = (0, 1)
) -> np.ndarray:
    """Decode a meshopt attribute stream (mode ``ATTRIBUTES``, no filter applied).

    Parameters
    ----------
    data : bytes
        The compressed stream, header byte to tail block, exactly ``byteLength`` long.
    count : int
        Number of elements.
    stride : int
        Bytes per element, a multiple of 4 in [4, 256].
    versions : tuple of int
        Codec versions to accept (0 only for ``EXT_meshopt_compression``).

    Returns
    -------
    (count, stride) uint8
        The decoded elements' bytes.

    Raises
    ------
    GltfCompressionError
        Bad header byte, a version not in ``versions``, truncated data, bytes left over before the
        tail, or an invalid channel mode.
    """
    if stride % 4 or not 4 <= stride <= 256:
        raise GltfCompressionError(
            f"meshopt attributes: byteStride {stride} is not a multiple of 4 in [4, 256]"
        )
    if not data:
        raise GltfCompressionError("meshopt attributes: empty stream")
    header = data[0]
    version = header & 0x0F
    if header & 0xF0 != _VERTEX_HEADER or version > 1:
        raise GltfCompressionError(
            f"meshopt attributes: bad header byte 0x{header:02x} (expected 0xa0 or 0xa1)"
        )
    if version not in versions:
        raise GltfCompressionError(
            f"meshopt attributes: codec version {version} (header 0x{header:02x}) is not allowed here "
            f"(allowed: {versions}; version 1 needs KHR_meshopt_compression)"
        )
    channel_bytes = stride // 4
    tail = stride + (channel_bytes if version else 0)
    tail_padded = max(tail, _VERTEX_TAIL_MIN[version])
    limit = len(data) - tail_padded
    if limit < 1:
        raise GltfCompressionError(
            f"meshopt attributes: {len(data)} bytes cannot hold a {tail_padded}-byte tail (truncated data)"
        )
    baseline = np.frombuffer(data, np.uint8, stride, len(data) - tail)
    channels = data[len(data) - tail + stride : len(data)] if version else bytes(channel_bytes)
    for c in channels:
        if c & 15 >= 3 or (c & 15 < 2 and c >> 4):
            raise GltfCompressionError(f"meshopt attributes: invalid channel mode byte 0x{c:02x}")
    if count == 0:
        if limit != 1:
            raise GltfCompressionError("meshopt attributes: stray bytes in a stream of 0 elements")
        return np.zeros((0, stride), np.uint8)

    src = np.frombuffer(data, np.uint8)
    # Prefix sums of escaped-delta counts, so a group's extra-byte count is two list look-ups.
    prefix = {b: np.concatenate([[0], np.cumsum(t[src])]).tolist() for b, t in _SENTINELS.items()}
    deltas, pos = _locate_groups(data, src, prefix, count, stride, version, limit)
    if pos != limit:
        raise GltfCompressionError(
            f"meshopt attributes: {limit - pos} unread bytes before the tail (corrupt stream or wrong count)"
        )
    return _undelta(deltas, baseline, channels, stride)


def _locate_groups(
    data: bytes, src: np.ndarray, prefix: dict, count: int, stride: int, version: int, limit: int
) -> tuple[np.ndarray, int]:
    """Walk the attribute blocks and return the (count, stride) uint8 byte deltas and the end offset.

    Each group's size depends on its contents, so the walk is sequential; it only records where each
    group lies and its bit width, and the groups are then unpacked per bit width at once.
    """
    max_block = min((8192 // stride) & ~15, 256)
    n_blocks = -(-count // max_block)
    # Deltas per block as (stride, aligned elements), so group g of byte k lands at k*aligned + 16*g.
    aligned = [-(-min(max_block, count - b * max_block) // 16) * 16 for b in range(n_blocks)]
    bases = np.concatenate([[0], np.cumsum([a * stride for a in aligned])]).tolist()
    flat = np.zeros(bases[-1] + 16, np.uint8)

    records: dict[int, tuple[list[int], list[int]]] = {b: ([], []) for b in (1, 2, 4, 8)}
    literal_runs = []
    pos = 1
    for blk in range(n_blocks):
        n = min(max_block, count - blk * max_block)
        groups = aligned[blk] // 16
        header_size = (groups + 3) // 4
        control = b""
        if version:
            control = data[pos : pos + stride // 4]
            pos += stride // 4
            if pos > limit:
                raise GltfCompressionError("meshopt attributes: truncated data (control header)")
        for k in range(stride):
            ctrl = (control[k >> 2] >> ((k & 3) * 2)) & 3 if version else None
            dest = bases[blk] + k * aligned[blk]
            if ctrl == 2:  # all deltas of this byte are zero
                continue
            if ctrl == 3:  # stored verbatim, no group headers
                literal_runs.append((pos, dest, n))
                pos += n
                if pos > limit:
                    raise GltfCompressionError("meshopt attributes: truncated data (literal bytes)")
                continue
            widths = _GROUP_BITS[ctrl]
            head = pos
            pos += header_size
            if pos > limit:
                raise GltfCompressionError("meshopt attributes: truncated data (group headers)")
            for g in range(groups):
                bits = widths[(data[head + (g >> 2)] >> ((g & 3) * 2)) & 3]
                if bits == 0:
                    continue
                starts, dests = records[bits]
                starts.append(pos)
                dests.append(dest + 16 * g)
                if bits == 8:
                    pos += 16
                else:
                    packed = 2 * bits
                    p = prefix[bits]
                    pos += packed + p[pos + packed] - p[pos]
                if pos > limit:
                    raise GltfCompressionError("meshopt attributes: truncated data (delta groups)")

    for bits, (starts, dests) in records.items():
        if not starts:
            continue
        start = np.asarray(starts)[:, None]
        target = np.asarray(dests)[:, None] + _LANE
        if bits == 8:
            flat[target] = src[start + _LANE]
            continue
        byte, shift = _UNPACK[bits]
        fields = (src[start + byte] >> shift) & ((1 << bits) - 1)
        escaped = fields == (1 << bits) - 1
        # Escaped deltas follow the packed bytes, one byte each, in lane order.
        extra = start + 2 * bits + np.cumsum(escaped, axis=1) - 1
        flat[target] = np.where(escaped, src[np.where(escaped, extra, 0)], fields)
    for start, dest, n in literal_runs:
        flat[dest : dest + n] = src[start : start + n]

    parts = []
    for blk in range(n_blocks):
        n = min(max_block, count - blk * max_block)
        block = flat[bases[blk] : bases[blk + 1]].reshape(stride, aligned[blk])
        parts.append(block[:, :n].T)
    return np.concatenate(parts), pos


def _undelta(deltas: np.ndarray, baseline: np.ndarray, channels: bytes, stride: int) -> np.ndarray:
    """Integrate the (N, stride) byte deltas from the baseline element, per 4-byte channel mode."""
    out = np.empty(deltas.shape, np.uint8)
    for c, mode in enumerate(channels):
        cols = slice(4 * c, 4 * c + 4)
        d = np.ascontiguousarray(deltas[:, cols])
        base = np.ascontiguousarray(baseline[cols])
        if mode & 15 == 0:  # zigzag byte deltas
            v = (d >> 1) ^ (0 - (d & 1)).astype(np.uint8)
            out[:, cols] = np.cumsum(np.vstack([base, v]), axis=0, dtype=np.uint8)[1:]
        elif mode & 15 == 1:  # zigzag 16-bit deltas, little-endian
            d16 = d.view("<u2")
            v = (d16 >> 1) ^ (0 - (d16 & 1)).astype(np.uint16)
            acc = np.cumsum(np.vstack([base.view("<u2"), v]), axis=0, dtype=np.uint16)[1:]
            out[:, cols] = acc.astype("<u2").view(np.uint8)
        else:  # 32-bit XOR deltas, rotated right by the mode's high nibble
            d32 = d.view("<u4")[:, 0].astype(np.uint32)
            r = mode >> 4
            if r:
                d32 = (d32 >> np.uint32(r)) | (d32 << np.uint32(32 - r))
            acc = np.bitwise_xor.accumulate(np.concatenate([base.view("<u4"), d32]))[1:]
            out[:, cols] = acc.astype("<u4").view(np.uint8).reshape(-1, 4)
    return out


# --------------------------------------------------------------------------------------------------
# meshopt: modes TRIANGLES and INDICES


def decode_meshopt_triangles(data: bytes, count: int) -> np.ndarray:
    """Decode a meshopt triangle stream (mode ``TRIANGLES``).

    Parameters
    ----------
    data : bytes
        The compressed stream: header ``0xe1``, one code byte per triangle, extra data, and the
        16-byte ``codeaux`` table.
    count : int
        Number of indices (three per triangle).

    Returns
    -------
    (count,) uint32
        The triangle list.

    Raises
    ------
    GltfCompressionError
        Bad header byte, count not divisible by 3, truncated data, bytes left before the table, or
        a read of a FIFO entry never written.
    """
    if count % 3:
        raise GltfCompressionError(f"meshopt triangles: count {count} is not divisible by 3")
    n_tri = count // 3
    if len(data) < 1 + n_tri + _TRIANGLE_TAIL:
        raise GltfCompressionError(
            f"meshopt triangles: {len(data)} bytes cannot hold {n_tri} triangle codes (truncated data)"
        )
    if data[0] != _TRIANGLE_HEADER:
        raise GltfCompressionError(f"meshopt triangles: bad header byte 0x{data[0]:02x} (expected 0xe1)")
    end = len(data) - _TRIANGLE_TAIL
    codeaux = data[end:]
    out = [0] * count
    # Ring buffers of 16 entries; -1 marks an entry never written (reading one is invalid).
    edge_a = [-1] * 16
    edge_b = [-1] * 16
    verts = [-1] * 16
    eo = vo = 0
    nxt = last = 0
    dp = 1 + n_tri
    mask = 0xFFFFFFFF

    def varint() -> int:
        nonlocal dp
        v = shift = 0
        for _ in range(5):
            if dp >= end:
                raise GltfCompressionError("meshopt triangles: truncated data (index varint)")
            byte = data[dp]
            dp += 1
            v |= (byte & 0x7F) << shift
            shift += 7
            if byte < 0x80:
                return v & mask
        raise GltfCompressionError("meshopt triangles: index varint longer than 5 bytes")

    def explicit() -> int:
        nonlocal last
        v = varint()
        last = (last + ((v >> 1) ^ -(v & 1))) & mask
        return last

    o = 0
    for i in range(1, 1 + n_tri):
        code = data[i]
        hi = code >> 4
        lo = code & 15
        if hi < 15:
            e = (eo - 1 - hi) & 15
            a = edge_a[e]
            b = edge_b[e]
            if lo == 0:
                c = nxt
                nxt = (nxt + 1) & mask
                verts[vo] = c
                vo = (vo + 1) & 15
            elif lo < 13:
                c = verts[(vo - 1 - lo) & 15]
            else:
                if lo == 13:
                    c = last = (last - 1) & mask
                elif lo == 14:
                    c = last = (last + 1) & mask
                else:
                    c = explicit()
                verts[vo] = c
                vo = (vo + 1) & 15
            edge_a[eo], edge_b[eo] = c, b
            eo = (eo + 1) & 15
            edge_a[eo], edge_b[eo] = a, c
            eo = (eo + 1) & 15
        else:
            if lo < 14:
                aux = codeaux[lo]
            else:
                if dp >= end:
                    raise GltfCompressionError("meshopt triangles: truncated data (explicit triangle)")
                aux = data[dp]
                dp += 1
                if aux == 0:  # restart of the `next` sequence (concatenated streams)
                    nxt = 0
            z = aux >> 4
            w = aux & 15
            # All FIFO reads see the state before this triangle's pushes.
            bz = verts[(vo - z) & 15]
            cw = verts[(vo - w) & 15]
            if lo == 15:
                a = explicit()
            else:
                a = nxt
                nxt = (nxt + 1) & mask
            # Only the explicit forms (0xfe, 0xff) give nibble 15 its "read an index" meaning.
            new_b = z == 0 or (z == 15 and lo >= 14)
            new_c = w == 0 or (w == 15 and lo >= 14)
            if z == 0:
                b = nxt
                nxt = (nxt + 1) & mask
            elif new_b:
                b = explicit()
            else:
                b = bz
            if w == 0:
                c = nxt
                nxt = (nxt + 1) & mask
            elif new_c:
                c = explicit()
            else:
                c = cw
            verts[vo] = a
            vo = (vo + 1) & 15
            if new_b:
                verts[vo] = b
                vo = (vo + 1) & 15
            if new_c:
                verts[vo] = c
                vo = (vo + 1) & 15
            edge_a[eo], edge_b[eo] = b, a
            eo = (eo + 1) & 15
            edge_a[eo], edge_b[eo] = c, b
            eo = (eo + 1) & 15
            edge_a[eo], edge_b[eo] = a, c
            eo = (eo + 1) & 15
        out[o] = a
        out[o + 1] = b
        out[o + 2] = c
        o += 3
    if dp != end:
        raise GltfCompressionError(
            f"meshopt triangles: {end - dp} unread bytes before the codeaux table (corrupt stream or wrong count)"
        )
    idx = np.array(out, dtype=np.int64)
    if idx.size and idx.min() < 0:
        raise GltfCompressionError("meshopt triangles: the stream reads a FIFO entry that was never written")
    return idx.astype(np.uint32)


def decode_meshopt_indices(data: bytes, count: int) -> np.ndarray:
    """Decode a meshopt index sequence (mode ``INDICES``).

    Parameters
    ----------
    data : bytes
        The compressed stream: header ``0xd1``, one varint per index, 4 tail bytes.
    count : int
        Number of indices.

    Returns
    -------
    (count,) uint32
        The indices.

    Raises
    ------
    GltfCompressionError
        Bad header byte, truncated data, a varint of more than 5 bytes, or bytes left before the tail.
    """
    if len(data) < 1 + count + _SEQUENCE_TAIL:
        raise GltfCompressionError(
            f"meshopt indices: {len(data)} bytes cannot hold {count} indices (truncated data)"
        )
    if data[0] != _SEQUENCE_HEADER:
        raise GltfCompressionError(f"meshopt indices: bad header byte 0x{data[0]:02x} (expected 0xd1)")
    body = np.frombuffer(data, np.uint8, len(data) - 1 - _SEQUENCE_TAIL, 1)
    ends = np.flatnonzero(body < 0x80)
    if len(ends) < count:
        raise GltfCompressionError(
            f"meshopt indices: {len(ends)} complete varints for {count} indices (truncated data)"
        )
    used = int(ends[count - 1]) + 1 if count else 0
    if used != len(body):
        raise GltfCompressionError(
            f"meshopt indices: {len(body) - used} unread bytes before the tail (corrupt stream or wrong count)"
        )
    if count == 0:
        return np.zeros(0, np.uint32)
    ends = ends[:count]
    starts = np.concatenate([[0], ends[:-1] + 1])
    if np.any(ends - starts >= 5):
        raise GltfCompressionError("meshopt indices: index varint longer than 5 bytes")
    # Varint value: 7 bits per byte, little-endian groups; bits past 32 are dropped (wraparound).
    group = np.repeat(np.arange(count), ends - starts + 1)
    shift = 7 * (np.arange(len(body)) - starts[group])
    v = np.add.reduceat((body & 0x7F).astype(np.uint64) << shift.astype(np.uint64), starts)
    v = (v & 0xFFFFFFFF).astype(np.uint32)
    which = v & 1
    z = v >> 1
    delta = (z >> 1) ^ (0 - (z & 1)).astype(np.uint32)
    out = np.empty(count, np.uint32)
    for baseline in (0, 1):
        sel = which == baseline
        out[sel] = np.cumsum(delta[sel], dtype=np.uint32)
    return out


# --------------------------------------------------------------------------------------------------
# meshopt: filters


def apply_meshopt_filter(elements: np.ndarray, filter_name: str) -> np.ndarray:
    """Apply a meshopt decoding filter to decoded attribute elements.

    Parameters
    ----------
    elements : (N, stride) uint8
        The attribute codec's output.
    filter_name : str
        ``"NONE"``, ``"OCTAHEDRAL"`` (stride 4 or 8), ``"QUATERNION"`` (stride 8),
        ``"EXPONENTIAL"`` (stride a multiple of 4) or ``"COLOR"`` (stride 4 or 8).

    Returns
    -------
    (N, stride) uint8
        The filtered elements' bytes: snorm8/16 unit vectors, snorm16 quaternions, float32 values or
        unorm8/16 RGBA, as the referencing accessors read them.

    Raises
    ------
    GltfCompressionError
        Unknown filter, or a stride the filter does not allow.
    """
    stride = elements.shape[1]
    elements = np.ascontiguousarray(elements, dtype=np.uint8)
    if filter_name == "NONE":
        return elements
    allowed = {"OCTAHEDRAL": (4, 8), "QUATERNION": (8,), "COLOR": (4, 8)}
    if filter_name == "EXPONENTIAL":
        if stride % 4:
            raise GltfCompressionError(f"filter EXPONENTIAL needs byteStride a multiple of 4, got {stride}")
        return _filter_exponential(elements)
    if filter_name not in allowed:
        raise GltfCompressionError(
            f"unknown meshopt filter {filter_name!r} (expected one of {', '.join(FILTERS)})"
        )
    if stride not in allowed[filter_name]:
        raise GltfCompressionError(
            f"filter {filter_name} needs byteStride {' or '.join(map(str, allowed[filter_name]))}, got {stride}"
        )
    if filter_name == "OCTAHEDRAL":
        return _filter_octahedral(elements)
    if filter_name == "QUATERNION":
        return _filter_quaternion(elements)
    return _filter_color(elements)


def _round_away(x: np.ndarray) -> np.ndarray:
    """Round half away from zero, in float32 like the reference decoder (int(x + copysign(0.5, x)))."""
    half = np.where(x >= 0, np.float32(0.5), np.float32(-0.5))
    return np.trunc(x + half)


def _filter_octahedral(elements: np.ndarray) -> np.ndarray:
    signed = np.dtype("i1") if elements.shape[1] == 4 else np.dtype("<i2")
    q = elements.view(signed).astype(np.float32)
    top = np.float32(np.iinfo(signed).max)
    x, y = q[:, 0], q[:, 1]
    z = q[:, 2] - np.abs(x) - np.abs(y)
    t = np.minimum(z, np.float32(0))
    x = x + np.where(x >= 0, t, -t)
    y = y + np.where(y >= 0, t, -t)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = top / np.sqrt(x * x + y * y + z * z)
    # A zero third component does not encode 1.0 (invalid per the spec); give a zero vector, not NaN.
    s = np.where(np.isfinite(s), s, np.float32(0)).astype(np.float32)
    out = elements.view(signed).copy()
    for j, v in enumerate((x, y, z)):
        out[:, j] = np.clip(_round_away(v * s), -top, top).astype(signed)
    return out.view(np.uint8)


def _filter_quaternion(elements: np.ndarray) -> np.ndarray:
    q = elements.view("<i2")
    sf = (q[:, 3] | 3).astype(np.float32)
    x, y, z = (q[:, j].astype(np.float32) for j in range(3))
    ww = sf * sf * np.float32(2) - x * x - y * y - z * z
    w = np.sqrt(np.maximum(ww, np.float32(0)))
    # The stored components are scaled by sqrt(2) (the dropped largest one is >= every other).
    ss = np.float32(32767.0 / np.sqrt(2.0)) / sf
    comps = [np.clip(_round_away(v * ss), -32767, 32767).astype(np.int16) for v in (x, y, z, w)]
    qc = (q[:, 3] & 3).astype(np.int64)
    out = np.empty_like(q)
    rows = np.arange(len(q))
    for j, v in enumerate(comps):
        out[rows, (qc + 1 + j) & 3] = v  # x, y, z follow the dropped component cyclically; w is it
    return out.view(np.uint8)


def _filter_exponential(elements: np.ndarray) -> np.ndarray:
    v = elements.view("<u4")
    # Sign-extend the low 24 bits (mantissa) and the high 8 bits (exponent), without signed overflow.
    m = (v << np.uint32(8)).view("<i4") >> 8
    e = v.view("<i4") >> 24
    # ldexp rounds once, as the reference's 2^e * float(m) does: the result is exact per the spec.
    # Exponents outside [-100, 100] are invalid (unspecified result): no overflow warnings for them.
    with np.errstate(over="ignore", under="ignore"):
        out = np.ldexp(m.astype(np.float32), e.astype(np.int32)).astype("<f4")
    return out.view(np.uint8)


def _filter_color(elements: np.ndarray) -> np.ndarray:
    wide = elements.shape[1] == 8
    unsigned = np.dtype("<u2") if wide else np.dtype("u1")
    signed = np.dtype("<i2") if wide else np.dtype("i1")
    u = elements.view(unsigned).astype(np.int64)
    s = elements.view(signed).astype(np.int64)
    top = np.float32(65535 if wide else 255)
    alpha = u[:, 3]
    # `scale` is (1 << K) - 1: all bits up to alpha's most significant one (bit K-1) set.
    scale = alpha.copy()
    for sh in (1, 2, 4, 8):
        scale |= scale >> sh
    y, co, cg = u[:, 0], s[:, 1], s[:, 2]
    r = y + co - cg
    g = y + cg
    b = y - co - cg
    a = ((alpha << 1) & scale) | (alpha & 1)  # alpha has K-1 bits; widen it, repeating its low bit
    with np.errstate(divide="ignore"):
        ss = np.where(scale > 0, top / scale.astype(np.float32), np.float32(0)).astype(np.float32)
    out = np.empty((len(u), 4), unsigned)
    for j, v in enumerate((r, g, b, a)):
        f = np.trunc(v.astype(np.float32) * ss + np.float32(0.5))
        out[:, j] = np.clip(f, 0, top).astype(unsigned)
    return out.view(np.uint8)
