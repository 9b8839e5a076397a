"""Compressed glTF buffers (zptlib.io.gltf_compression): Draco primitives and meshopt buffer views.

The meshopt decoder is checked three ways: against hand-made vectors from the specification, against
the small spec-following encoders below (so it is covered without any extra package), and, when
the ``meshoptimizer`` package is installed, against the reference library's own encoders and
decoders. The Draco path round-trips meshes through DracoPy when it is installed.
"""

import ctypes
import sys
import time

import numpy as np
import pytest

from zptlib.io import gltf_compression as gc
from zptlib.io.gltf_compression import (
    DracoPrimitive,
    GltfCompressionError,
    apply_meshopt_filter,
    decode_draco_primitive,
    decode_meshopt_attributes,
    decode_meshopt_indices,
    decode_meshopt_triangles,
    decode_meshopt_view,
)

RNG_SEED = 7


# --------------------------------------------------------------------------------------------------
# Spec-following encoders (test-only): written from Appendix A independently of the decoder.


def _zigzag(v: int, bits: int) -> int:
    mask = (1 << bits) - 1
    v &= mask
    return (~(v << 1) & mask) if v >> (bits - 1) else (v << 1) & mask


def _rotl(v: int, r: int) -> int:
    return ((v << r) | (v >> ((32 - r) & 31))) & 0xFFFFFFFF


def _encode_group(deltas: list[int], bits: int) -> bytes:
    if bits == 0:
        return b""
    if bits == 8:
        return bytes(deltas)
    sentinel = (1 << bits) - 1
    fields = [min(d, sentinel) for d in deltas]
    packed = bytearray(2 * bits)
    for m, f in enumerate(fields):
        if bits == 1:
            packed[m >> 3] |= f << (m & 7)
        elif bits == 2:
            packed[m >> 2] |= f << (6 - 2 * (m & 3))
        else:
            packed[m >> 1] |= f << (4 - 4 * (m & 1))
    return bytes(packed) + bytes(d for d in deltas if d >= sentinel)


def _group_size(deltas: list[int], bits: int) -> int | None:
    if bits == 0:
        return 0 if not any(deltas) else None
    return len(_encode_group(deltas, bits))


def encode_attributes(
    data: np.ndarray, version: int = 0, channels: list[int] | None = None, controls=None
) -> bytes:
    """Encode (N, stride) uint8 elements with the meshopt attribute codec.

    ``channels`` gives v1's channel mode byte per 4-byte channel; ``controls(block, k, deltas)``
    returns v1's control mode for byte k (None: the smallest valid one).
    """
    n, stride = data.shape
    channels = channels or [0] * (stride // 4)
    baseline = data[0].copy() if n else np.zeros(stride, np.uint8)
    out = bytearray([0xA0 | version])
    max_block = min((8192 // stride) & ~15, 256)
    prev = baseline.astype(np.int64)
    widths = {None: (0, 2, 4, 8), 0: (0, 1, 2, 4), 1: (1, 2, 4, 8)}
    for blk, start in enumerate(range(0, n, max_block)):
        block = data[start : start + max_block].astype(np.int64)
        m = len(block)
        deltas = np.zeros((m, stride), np.int64)
        for i in range(m):
            for c, mode in enumerate(channels):
                lo = 4 * c
                if mode & 15 == 0:
                    for k in range(lo, lo + 4):
                        deltas[i, k] = _zigzag(int(block[i, k] - prev[k]), 8)
                elif mode & 15 == 1:
                    for k in (lo, lo + 2):
                        v = int(block[i, k]) | int(block[i, k + 1]) << 8
                        p = int(prev[k]) | int(prev[k + 1]) << 8
                        z = _zigzag(v - p, 16)
                        deltas[i, k], deltas[i, k + 1] = z & 0xFF, z >> 8
                else:
                    v = sum(int(block[i, lo + j]) << (8 * j) for j in range(4))
                    p = sum(int(prev[lo + j]) << (8 * j) for j in range(4))
                    z = _rotl(v ^ p, mode >> 4)
                    for j in range(4):
                        deltas[i, lo + j] = (z >> (8 * j)) & 0xFF
            prev = block[i]
        aligned = -(-m // 16) * 16
        padded = np.zeros((aligned, stride), np.int64)
        padded[:m] = deltas
        chosen = []
        for k in range(stride):
            col = padded[:, k].tolist()
            ctrl = controls(blk, k, col[:m]) if (version and controls) else None
            if version and ctrl is None:
                sizes = {
                    c: sum(
                        min(s for b in widths[c] if (s := _group_size(col[g : g + 16], b)) is not None)
                        for g in range(0, aligned, 16)
                    )
                    for c in (0, 1)
                }
                ctrl = 2 if not any(col) else min(sizes, key=sizes.get)
            chosen.append(ctrl)
        if version:
            ctrl_bytes = bytearray(stride // 4)
            for k, c in enumerate(chosen):
                ctrl_bytes[k >> 2] |= c << ((k & 3) * 2)
            out += ctrl_bytes
        for k in range(stride):
            col = padded[:, k].tolist()
            ctrl = chosen[k] if version else None
            if ctrl == 2:
                continue
            if ctrl == 3:
                out += bytes(col[:m])
                continue
            groups = aligned // 16
            header = bytearray((groups + 3) // 4)
            body = bytearray()
            for g in range(groups):
                part = col[16 * g : 16 * g + 16]
                options = [
                    (s, j) for j, b in enumerate(widths[ctrl]) if (s := _group_size(part, b)) is not None
                ]
                _, j = min(options)
                header[g >> 2] |= j << ((g & 3) * 2)
                body += _encode_group(part, widths[ctrl][j])
            out += header + body
    tail = bytes(baseline) + (bytes(channels) if version else b"")
    out += bytes(max(0, (32 if version == 0 else 24) - len(tail))) + tail
    return bytes(out)


def encode_indices(indices, baselines=None) -> bytes:
    """Encode an index sequence (mode INDICES), each index against baseline 0 or 1."""
    last = [0, 0]
    out = bytearray([0xD1])
    for i, v in enumerate(indices):
        b = 0 if baselines is None else baselines[i]
        d = (int(v) - last[b]) & 0xFFFFFFFF
        z = _zigzag(d, 32)
        last[b] = int(v)
        x = ((z << 1) | b) & 0xFFFFFFFF
        while True:
            out.append((x & 0x7F) | (0x80 if x > 0x7F else 0))
            x >>= 7
            if not x:
                break
    return bytes(out + bytes(4))


def _varint(x: int) -> bytes:
    out = bytearray()
    while True:
        out.append((x & 0x7F) | (0x80 if x > 0x7F else 0))
        x >>= 7
        if not x:
            return bytes(out)


#: A codeaux table (14 entries used, nibbles below 15, last two bytes zero).
CODEAUX = bytes([0x00, 0x01, 0x10, 0x11, 0x02, 0x20, 0x12, 0x21, 0x22, 0x03, 0x30, 0x13, 0x31, 0x23, 0, 0])


def encode_triangles(tris) -> bytes:
    """Encode a triangle list (mode TRIANGLES) using every code form the decoder knows."""
    edges: list[tuple[int, int]] = []  # most recent last
    verts: list[int] = []
    nxt = last = 0
    codes, extra = bytearray(), bytearray()

    def explicit(v: int) -> None:
        nonlocal last
        extra.extend(_varint(_zigzag(v - last, 32)))
        last = v

    def vertex_slot(v: int, limit: int) -> int | None:
        for j in range(min(limit, len(verts))):
            if verts[-1 - j] == v:
                return j
        return None

    for tri in tris:
        tri = [int(t) for t in tri]
        hit = None
        for r in range(3):
            a, b, c = tri[r:] + tri[:r]
            for x in range(min(15, len(edges))):
                if edges[-1 - x] == (a, b):
                    hit = (x, a, b, c)
                    break
            if hit:
                break
        if hit:
            x, a, b, c = hit
            y = vertex_slot(c, 13)
            if c == nxt:
                codes.append(x << 4)
                nxt += 1
                verts.append(c)
            elif y is not None and y > 0:
                codes.append(x << 4 | y)
            elif c in (last - 1, last + 1):
                codes.append(x << 4 | (13 if c == last - 1 else 14))
                last = c
                verts.append(c)
            else:
                codes.append(x << 4 | 15)
                explicit(c)
                verts.append(c)
            edges += [(c, b), (a, c)]
            continue
        a, b, c = tri
        if a == nxt:
            # Table form: every nibble is "next" (0) or a FIFO slot, and the pair is in the table.
            z = 0 if b == nxt + 1 else (j + 1 if (j := vertex_slot(b, 14)) is not None else None)
            n_after_b = nxt + 1 + (z == 0)
            w = 0 if c == n_after_b else (j + 1 if (j := vertex_slot(c, 14)) is not None else None)
            if z is not None and w is not None and (z << 4 | w) in CODEAUX[:14]:
                codes.append(0xF0 | CODEAUX.index(z << 4 | w))
                nxt = n_after_b + (w == 0)
                verts += [a] + ([b] if z == 0 else []) + ([c] if w == 0 else [])
                edges += [(b, a), (c, b), (a, c)]
                continue
        # Explicit form 0xff: a by value, b and c by next, FIFO slot or value.
        codes.append(0xFF)
        z = 0 if b == nxt else (j + 1 if (j := vertex_slot(b, 14)) is not None else 15)
        w = 0 if c == nxt + (z == 0) else (j + 1 if (j := vertex_slot(c, 14)) is not None else 15)
        if z == 0 and w == 0:
            w = 15  # an aux byte of 0 would mean "restart next"
        extra.append(z << 4 | w)
        explicit(a)
        if z == 0:
            nxt += 1
        elif z == 15:
            explicit(b)
        if w == 0:
            nxt += 1
        elif w == 15:
            explicit(c)
        verts += [a] + ([b] if z in (0, 15) else []) + ([c] if w in (0, 15) else [])
        edges += [(b, a), (c, b), (a, c)]
    return bytes([0xE1]) + bytes(codes) + bytes(extra) + CODEAUX


def _triangles(indices) -> list[tuple[int, ...]]:
    """Triangles in order, each rotated to start at its smallest index (the codec may rotate one)."""
    tris = np.asarray(indices).reshape(-1, 3)
    return [tuple(int(v) for v in np.roll(t, -int(np.argmin(t)))) for t in tris]


def _triangle_set(indices) -> list[tuple[int, ...]]:
    """Triangles as a sorted list, each rotation-normalised (Draco reorders and rotates them)."""
    return sorted(_triangles(indices))


def _grid(w: int, h: int) -> np.ndarray:
    i = np.arange(w * h).reshape(h, w)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    return np.stack([np.stack([a, b, c], 1), np.stack([b, d, c], 1)], 1).reshape(-1).astype(np.uint32)


def _smooth_elements(rng, n: int, stride: int) -> np.ndarray:
    """(n, stride) uint8 elements that look like vertex data: slow drift, some noise, floats."""
    out = np.cumsum(rng.integers(-2, 3, (n, stride)), axis=0).astype(np.uint8)
    if stride >= 8:
        out[:, 4:8] = np.cumsum(rng.normal(size=n) * 0.01).astype(np.float32).view(np.uint8).reshape(n, 4)
    if n > 3:
        out[n // 3, :] = rng.integers(0, 256, stride)  # a jump, so some deltas need escapes
    return out


def _view(ext: dict, name="KHR_meshopt_compression") -> dict:
    view = {"buffer": 1, "extensions": {name: ext}}
    if isinstance(ext.get("count"), int):
        view["byteLength"] = ext["byteStride"] * ext["count"]
    return view


# --------------------------------------------------------------------------------------------------
# meshopt: specification vectors


def test_four_bit_sentinel_example_from_the_spec():
    """Appendix A's example: 10 bytes of 4-bit deltas with two escapes decode to these 16 deltas."""
    group = bytes([0x17, 0x5F, 0xF0, 0xBC, 0x77, 0xA9, 0x21, 0x00, 0x34, 0xB5])
    expected = [-1, -4, -3, 26, -91, 0, -6, 6, -4, -4, 5, -5, 1, -1, 0, 0]
    base = [10, 20, 30, 40]
    # v0, stride 4, 16 elements: byte 0 uses mode 2 (4-bit), bytes 1-3 mode 0 (all zero).
    stream = bytes([0xA0, 0b10]) + group + bytes([0]) * 3 + bytes(28) + bytes(base)
    out = decode_meshopt_attributes(stream, 16, 4)
    assert out[:, 0].tolist() == ((base[0] + np.cumsum(expected)) % 256).tolist()
    assert (out[:, 1:] == base[1:]).all()


def test_leb128_examples_from_the_spec():
    """0x7f and 0x81 0x04 are 0x7f and 0x201 (then: baseline bit, zigzag delta).

    The spec's third example, 0xff 0xa0 0x05 => 0x1fd005, reads the groups most significant first;
    LEB128 and both reference decoders (C++ decodeVByte, meshopt_decoder_reference.js) read them
    least significant first, giving 0x1507f, which is what is decoded here.
    """
    stream = bytes([0xD1, 0x7F, 0x81, 0x04, 0xFF, 0xA0, 0x05, 0, 0, 0, 0])
    last = [0, 0]
    expected = []
    for v in (0x7F, 0x201, 0x1507F):
        z = v >> 1
        last[v & 1] = (last[v & 1] + (~(z >> 1) if z & 1 else z >> 1)) & 0xFFFFFFFF
        expected.append(last[v & 1])
    assert decode_meshopt_indices(stream, 3).tolist() == expected


def test_triangle_codes_by_hand():
    """Each code form once, with the FIFO states worked out by hand from the spec."""
    codes = [0xF0, 0x00, 0x0F, 0x1E, 0x0D, 0x03, 0xFE, 0xFF]
    # 0xf0: codeaux[0] = 0x00 -> (next, next, next) = (0, 1, 2); edges (1,0) (2,1) (0,2)
    # 0x00: edge 0 = (0, 2), c = next = 3 -> (0, 2, 3); edges (3,2) (0,3)
    # 0x0f: edge 0 = (0, 3), c explicit: zigzag 20 = +10 from last 0 -> 10; last = 10
    # 0x1e: edge 1 = (10, 3) [edges ... (10,3) (0,10)], c = last + 1 = 11
    # 0x0d: edge 0 = (10, 11)... pushed (c,b)=(11,3), (a,c)=(10,11): c = last - 1 = 10
    # 0x03: edge 0 = (10, 10) after the previous push (a, c) = (10, 10); c = vertex FIFO[3]
    #       vertex FIFO (most recent first): 10, 11, 10, 3, 2, 1, 0 -> 3
    # 0xfe + aux 0x00: restart next, then (next, next, next) = (0, 1, 2)
    # 0xff + aux 0x1f: a explicit (zigzag 1 = -1 from last 10 -> 9), b = FIFO[0] = 2, c explicit +5 -> 14
    data = bytes([20]) + bytes([0x00]) + bytes([0x1F, 1, 10])
    stream = bytes([0xE1, *codes]) + data + CODEAUX
    out = decode_meshopt_triangles(stream, 3 * len(codes)).reshape(-1, 3).tolist()
    assert out == [
        [0, 1, 2],
        [0, 2, 3],
        [0, 3, 10],
        [10, 3, 11],
        [10, 11, 10],
        [10, 10, 3],
        [0, 1, 2],
        [9, 2, 14],
    ]


def test_filters_by_hand():
    """One element per filter, computed from the spec's pseudo-code."""
    # Octahedral, 8-bit: (x, y) = (0, 0), one = 127 -> +Z; 4th component passes through.
    oct8 = np.array([[0, 0, 127, 0x55]], np.uint8)
    assert apply_meshopt_filter(oct8, "OCTAHEDRAL").view(np.int8).tolist() == [[0, 0, 127, 0x55]]
    # Octahedral, 16-bit, K = 12: x = one -> +X; (-1500, -1000) lies in the folded lower hemisphere.
    one = (1 << 11) - 1
    oct16 = np.array([[one, 0, one, 7], [-1500, -1000, one, -3]], np.int16)
    out = apply_meshopt_filter(oct16.view(np.uint8), "OCTAHEDRAL").view(np.int16)
    assert out[0].tolist() == [32767, 0, 0, 7]
    x, y = -1500 / one, -1000 / one
    z = 1 - abs(x) - abs(y)
    x, y = x - np.copysign(min(z, 0), x), y - np.copysign(min(z, 0), y)
    expected = np.array([x, y, z]) / np.linalg.norm([x, y, z]) * 32767
    assert z < 0 and np.abs(out[1, :3] - expected).max() <= 1
    assert out[1, 3] == -3
    # Quaternion: identity (w largest, index 3), 12-bit 1.0 with the index in its low 2 bits.
    q = np.array([[0, 0, 0, (((1 << 11) - 1) & ~3) | 3]], np.int16)
    assert apply_meshopt_filter(q.view(np.uint8), "QUATERNION").view(np.int16).tolist() == [[0, 0, 0, 32767]]
    # Quaternion: maximum component 0 -> output (w, x, y, z) order rotated.
    q = np.array([[16383, 0, 0, 32767 & ~3]], np.int16)  # x' = 0.5 * one / sqrt 2
    got = apply_meshopt_filter(q.view(np.uint8), "QUATERNION").view(np.int16)[0]
    x = 16383 / (32767 | 3) / np.sqrt(2)
    assert np.abs(got - np.array([np.sqrt(1 - x * x), x, 0, 0]) * 32767).max() <= 1
    # Exponential: 2^e * m, mantissa sign-extended from 24 bits.
    words = np.array([[(3 << 24) | 5, ((-2 & 0xFF) << 24) | (0xFFFFFD), 0]], np.uint32)
    out = apply_meshopt_filter(words.view(np.uint8), "EXPONENTIAL").view(np.float32)
    assert out.tolist() == [[40.0, -0.75, 0.0]]
    # Color, 8-bit, K = 8: Y = 100, Co = 20, Cg = -10 -> RGB (130, 90, 90); alpha 7 bits 0x55 | 0x80.
    col = np.array([[100, 20, -10 & 0xFF, 0x80 | 0x55]], np.uint8)
    got = apply_meshopt_filter(col, "COLOR")[0].tolist()
    assert got == [130, 90, 90, (0x55 << 1) | 1]


# --------------------------------------------------------------------------------------------------
# meshopt: round trips through the spec-following encoders above


@pytest.mark.parametrize("stride", [4, 8, 12, 20, 64, 256])
@pytest.mark.parametrize("count", [1, 16, 17, 100, 600])
def test_attribute_round_trip_v0(stride, count):
    rng = np.random.default_rng(RNG_SEED + stride + count)
    data = _smooth_elements(rng, count, stride)
    assert np.array_equal(decode_meshopt_attributes(encode_attributes(data, 0), count, stride), data)


@pytest.mark.parametrize("channels", [[0, 0], [1, 1], [0x02, 0x92], [0, 0xF2], [1, 0x52]])
def test_attribute_round_trip_v1_channel_modes(channels):
    rng = np.random.default_rng(RNG_SEED)
    data = _smooth_elements(rng, 300, 8)
    enc = encode_attributes(data, 1, channels=channels)
    assert np.array_equal(decode_meshopt_attributes(enc, 300, 8), data)


@pytest.mark.parametrize("control", [0, 1, 2, 3, "mixed"])
def test_attribute_round_trip_v1_control_modes(control):
    rng = np.random.default_rng(RNG_SEED)
    data = _smooth_elements(rng, 300, 8)
    data[:, 5] = 9  # a constant byte: its deltas are all zero
    data[:, 6] = np.cumsum(rng.random(300) < 0.05)  # rare small steps: 1-bit groups are smallest

    def controls(block, k, deltas):
        ctrl = (k + block) % 4 if control == "mixed" else control
        if ctrl == 2 and any(deltas):  # "all zero" only fits bytes that never change
            return 3 if control == "mixed" else None
        return ctrl

    enc = encode_attributes(data, 1, channels=[0, 1], controls=controls)
    assert np.array_equal(decode_meshopt_attributes(enc, 300, 8), data)


def test_attribute_decoding_is_fast():
    """20k vertices of 16 bytes decode in well under a second."""
    rng = np.random.default_rng(RNG_SEED)
    data = np.cumsum(rng.normal(size=(20_000, 4)), axis=0).astype(np.float32).view(np.uint8)
    enc = encode_attributes(data, 0)
    t = time.perf_counter()
    out = decode_meshopt_attributes(enc, 20_000, 16)
    assert time.perf_counter() - t < 0.5
    assert np.array_equal(out, data)


@pytest.mark.parametrize("seed", range(4))
def test_index_sequence_round_trip(seed):
    rng = np.random.default_rng(seed)
    # Deltas are 31-bit zigzag values: the spec limits them to [-2^30, 2^30 - 1].
    idx = np.concatenate([rng.integers(0, 2**30, 20), rng.integers(0, 50, 200)]).astype(np.uint32)
    baselines = rng.integers(0, 2, len(idx)).tolist()
    assert np.array_equal(decode_meshopt_indices(encode_indices(idx, baselines), len(idx)), idx)


def _first_use_order(tris: np.ndarray) -> np.ndarray:
    """Renumber vertices in order of first use, as meshopt encoders expect (so "next" codes occur)."""
    _, first = np.unique(tris.reshape(-1), return_index=True)
    order = np.unique(tris.reshape(-1))[np.argsort(first)]
    remap = np.empty(order.max() + 1, np.int64)
    remap[order] = np.arange(len(order))
    return remap[tris]


@pytest.mark.parametrize(
    "case", ["grid", "grid_in_use_order", "shuffled", "shuffled_in_use_order", "random", "wide"]
)
def test_triangle_round_trip(case):
    rng = np.random.default_rng(RNG_SEED)
    tris = _grid(12, 9).reshape(-1, 3)
    if case.startswith("shuffled"):
        tris = tris[rng.permutation(len(tris))]
    if case.endswith("in_use_order"):
        tris = _first_use_order(tris)
    elif case == "random":
        tris = rng.integers(0, 40, (150, 3))
    elif case == "wide":
        tris = np.concatenate([tris, rng.integers(0, 2**32 - 1, (10, 3), dtype=np.uint64)]).astype(np.uint32)
    enc = encode_triangles(tris)
    out = decode_meshopt_triangles(enc, tris.size)
    assert _triangles(out) == _triangles(np.asarray(tris, np.uint32))


def test_view_decoding_ext_and_khr():
    """decode_meshopt_view: compressed bytes at an offset in another buffer, each mode, uint16 indices."""
    rng = np.random.default_rng(RNG_SEED)
    verts = _smooth_elements(rng, 50, 12)
    tris = _grid(6, 5)
    streams = [encode_attributes(verts, 0), encode_triangles(tris.reshape(-1, 3)), encode_indices(tris)]
    buffer = b"\x00" * 7 + b"".join(streams)
    offsets = np.cumsum([7] + [len(s) for s in streams[:-1]]).tolist()
    gltf = {"buffers": [{"byteLength": 100}, {"byteLength": len(buffer)}]}
    params = [("ATTRIBUTES", 12, 50), ("TRIANGLES", 2, tris.size), ("INDICES", 4, tris.size)]
    for name in ("EXT_meshopt_compression", "KHR_meshopt_compression"):
        got = []
        for (mode, stride, count), off, s in zip(params, offsets, streams, strict=True):
            ext = {"buffer": 1, "byteOffset": off, "byteLength": len(s), "byteStride": stride, "count": count}
            ext["mode"] = mode
            got.append(decode_meshopt_view(gltf, _view(ext, name), lambda b: buffer if b == 1 else b""))
        assert got[0] == verts.tobytes()
        assert len(got[1]) == 2 * tris.size
        assert _triangles(np.frombuffer(got[1], "<u2")) == _triangles(tris)
        assert got[2] == tris.astype("<u4").tobytes()


def test_view_with_filter():
    q = np.array([[0, 0, 0, 2047 & ~3 | 3]] * 20, np.int16).view(np.uint8)
    enc = encode_attributes(q, 1)
    ext = {"buffer": 0, "byteLength": len(enc), "byteStride": 8, "count": 20, "mode": "ATTRIBUTES"}
    ext["filter"] = "QUATERNION"
    out = decode_meshopt_view({}, _view(ext), lambda b: enc)
    assert np.frombuffer(out, "<i2").reshape(20, 4).tolist() == [[0, 0, 0, 32767]] * 20


def _encode_color(rgba: np.ndarray, bits: int, stride: int) -> np.ndarray:
    """Port of meshopt_encodeFilterColor: YCoCg-R with truncated Co/Cg, alpha K-1 bits + top bit."""
    q = (np.clip(rgba, 0, 1) * ((1 << bits) - 1) + 0.5).astype(np.int64)
    r, g, b, a = q.T
    co = np.trunc((r - b) / 2).astype(np.int64)
    tmp = b + co
    cg = np.trunc((g - tmp) / 2).astype(np.int64)
    y = tmp + cg
    fa = (a >> 1) | (1 << (bits - 1))
    dtype = np.uint8 if stride == 4 else np.uint16
    mask = 0xFF if stride == 4 else 0xFFFF
    return (np.stack([y, co, cg, fa], 1) & mask).astype(dtype).view(np.uint8)


@pytest.mark.parametrize(("stride", "bits"), [(4, 8), (4, 6), (8, 16), (8, 10)])
def test_color_filter_round_trip(stride, bits):
    rng = np.random.default_rng(RNG_SEED)
    rgba = rng.random((500, 4))
    out = apply_meshopt_filter(_encode_color(rgba, bits, stride), "COLOR")
    top = 255 if stride == 4 else 65535
    got = out.view(np.uint8 if stride == 4 else np.uint16) / top
    # Quantised to K bits (alpha to K-1, Co/Cg truncated by one bit), then rounded to the output type.
    assert np.abs(got[:, :3] - rgba[:, :3]).max() <= 2.0 / ((1 << bits) - 1) + 1.0 / top
    assert np.abs(got[:, 3] - rgba[:, 3]).max() <= 2.0 / ((1 << bits) - 1) + 1.0 / top


# --------------------------------------------------------------------------------------------------
# meshopt: against the reference library (when the meshoptimizer package is installed)


@pytest.fixture
def meshopt():
    mo = pytest.importorskip("meshoptimizer")
    yield mo
    mo.encode_vertex_version(0)
    mo.encode_index_version(1)


def _lib(mo):
    from meshoptimizer._loader import lib

    return lib


def _encode_level(mo, data: np.ndarray, level: int) -> bytes:
    lib = _lib(mo)
    n, size = data.shape
    fn = getattr(lib, "meshopt_encodeVertexBufferLevel", None)
    if fn is None:
        pytest.skip("meshoptimizer build without meshopt_encodeVertexBufferLevel")
    fn.restype = ctypes.c_size_t
    fn.argtypes = [
        ctypes.c_void_p,
        ctypes.c_size_t,
        ctypes.c_void_p,
        ctypes.c_size_t,
        ctypes.c_size_t,
        ctypes.c_int,
    ]
    bound = lib.meshopt_encodeVertexBufferBound(n, size)
    out = np.zeros(bound, np.uint8)
    data = np.ascontiguousarray(data)
    written = fn(out.ctypes.data, bound, data.ctypes.data, n, size, level)
    return bytes(out[:written])


@pytest.mark.parametrize("version", [0, 1])
@pytest.mark.parametrize("stride", [4, 16, 36, 256])
def test_attributes_match_reference_encoder(meshopt, version, stride):
    rng = np.random.default_rng(RNG_SEED + stride)
    meshopt.encode_vertex_version(version)
    for count in (1, 15, 17, 700):
        data = _smooth_elements(rng, count, stride)
        for level in (0, 1, 2, 3) if version else (2,):
            enc = _encode_level(meshopt, data, level) if version else meshopt.encode_vertex_buffer(data)
            assert enc[0] == 0xA0 | version
            assert np.array_equal(decode_meshopt_attributes(enc, count, stride), data)


def test_indices_match_reference_codecs(meshopt):
    rng = np.random.default_rng(RNG_SEED)
    meshopt.encode_index_version(1)
    grid = _grid(40, 30)
    optimised = np.zeros_like(grid)
    meshopt.optimize_vertex_cache(optimised, grid)
    for idx in (grid, optimised, rng.integers(0, 500, 600).astype(np.uint32)):
        enc = meshopt.encode_index_buffer(idx)
        out = decode_meshopt_triangles(enc, len(idx))
        assert np.array_equal(out, meshopt.decode_index_buffer(len(idx), 4, enc))
        assert _triangle_set(out) == _triangle_set(idx)
        seq = meshopt.encode_index_sequence(idx)
        assert np.array_equal(decode_meshopt_indices(seq, len(idx)), idx)


def _encode_filter(mo, name: str, values: np.ndarray, stride: int, bits: int, *extra) -> np.ndarray:
    fn = getattr(_lib(mo), name)
    fn.restype = None
    out = np.zeros(len(values) * stride, np.uint8)
    values = np.ascontiguousarray(values, np.float32)
    args = [ctypes.c_size_t(len(values)), ctypes.c_size_t(stride), ctypes.c_int(bits)]
    fn(
        out.ctypes.data_as(ctypes.c_void_p),
        *args,
        values.ctypes.data_as(ctypes.c_void_p),
        *map(ctypes.c_int, extra),
    )
    return out.reshape(len(values), stride)


@pytest.mark.parametrize(("stride", "bits"), [(4, 8), (4, 4), (8, 16), (8, 10)])
def test_octahedral_filter_matches_reference(meshopt, stride, bits):
    rng = np.random.default_rng(RNG_SEED)
    v = rng.normal(size=(2000, 4))
    v[:, :3] /= np.linalg.norm(v[:, :3], axis=1, keepdims=True)
    enc = _encode_filter(meshopt, "meshopt_encodeFilterOct", v, stride, bits)
    dt = np.int8 if stride == 4 else np.int16
    ours = apply_meshopt_filter(enc, "OCTAHEDRAL").view(dt).astype(int)
    ref = (
        meshopt.decode_filter_oct(enc.reshape(-1).copy(), len(v), stride).view(dt).reshape(-1, 4).astype(int)
    )
    assert np.abs(ours - ref).max() <= 1  # the spec allows one unit in the last place
    top = np.iinfo(dt).max
    assert np.abs(ours[:, :3] / top - v[:, :3]).max() < 4.0 / (1 << (bits - 1)) + 2.0 / top


@pytest.mark.parametrize("bits", [16, 12, 6])
def test_quaternion_filter_matches_reference(meshopt, bits):
    rng = np.random.default_rng(RNG_SEED)
    q = rng.normal(size=(2000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    enc = _encode_filter(meshopt, "meshopt_encodeFilterQuat", q, 8, bits)
    ours = apply_meshopt_filter(enc, "QUATERNION").view(np.int16).astype(int)
    ref = meshopt.decode_filter_quat(enc.reshape(-1).copy(), len(q), 8).view(np.int16).reshape(-1, 4)
    assert np.abs(ours - ref).max() <= 1
    got = ours / 32767
    err = np.minimum(np.abs(got - q).max(1), np.abs(got + q).max(1))  # q and -q are one rotation
    assert err.max() < 2.0 / (1 << (bits - 1)) + 2.0 / 32767


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_exponential_filter_matches_reference_exactly(meshopt, mode):
    rng = np.random.default_rng(RNG_SEED)
    f = (rng.normal(size=(1000, 3)) * 10.0 ** rng.integers(-6, 6, (1000, 1))).astype(np.float32)
    for bits in (24, 13):
        enc = _encode_filter(meshopt, "meshopt_encodeFilterExp", f, 12, bits, mode)
        ours = apply_meshopt_filter(enc, "EXPONENTIAL")
        ref = meshopt.decode_filter_exp(enc.reshape(-1).copy(), len(f), 12).reshape(-1, 12)
        assert np.array_equal(ours, ref)


# --------------------------------------------------------------------------------------------------
# meshopt: errors


def _attr_view(stream: bytes, count=16, stride=4, name="KHR_meshopt_compression", **kw) -> dict:
    ext = {"buffer": 0, "byteLength": len(stream), "byteStride": stride, "count": count, "mode": "ATTRIBUTES"}
    ext.update(kw)
    return _view(ext, name)


def _decode(view: dict, stream: bytes):
    return decode_meshopt_view({"buffers": [{"byteLength": len(stream)}]}, view, lambda b: stream)


@pytest.fixture
def stream16() -> bytes:
    return encode_attributes(_smooth_elements(np.random.default_rng(RNG_SEED), 16, 4), 0)


def test_unknown_mode_and_filter(stream16):
    with pytest.raises(GltfCompressionError, match="unknown mode 'STRIPS'"):
        _decode(_attr_view(stream16, mode="STRIPS"), stream16)
    with pytest.raises(GltfCompressionError, match="unknown filter 'ZIP'"):
        _decode(_attr_view(stream16, filter="ZIP"), stream16)
    with pytest.raises(GltfCompressionError, match="unknown meshopt filter"):
        apply_meshopt_filter(np.zeros((1, 4), np.uint8), "ZIP")


def test_spec_constraints_on_views(stream16):
    with pytest.raises(GltfCompressionError, match="needs byteStride 8"):
        _decode(_attr_view(stream16, filter="QUATERNION"), stream16)
    with pytest.raises(GltfCompressionError, match="multiple of 4"):
        _decode(_attr_view(stream16, stride=6), stream16)
    with pytest.raises(GltfCompressionError, match="only in KHR"):
        _decode(_attr_view(stream16, name="EXT_meshopt_compression", filter="COLOR"), stream16)
    with pytest.raises(GltfCompressionError, match="byteLength 10"):
        view = _attr_view(stream16)
        view["byteLength"] = 10
        _decode(view, stream16)
    with pytest.raises(GltfCompressionError, match="'count' must be"):
        _decode(_attr_view(stream16, count=None), stream16)
    with pytest.raises(GltfCompressionError, match="divisible by 3"):
        ext = {"buffer": 0, "byteLength": 9, "byteStride": 4, "count": 4, "mode": "TRIANGLES"}
        _decode(_view(ext), stream16)
    with pytest.raises(GltfCompressionError, match="no EXT_meshopt"):
        _decode({"buffer": 0, "byteLength": 4}, stream16)
    with pytest.raises(GltfCompressionError, match="run past the end of buffer"):
        _decode(_attr_view(stream16, byteOffset=5), stream16)
    with pytest.raises(GltfCompressionError, match="buffer 3 does not exist"):
        _decode(_attr_view(stream16, buffer=3), stream16)


def test_version_1_needs_khr():
    data = _smooth_elements(np.random.default_rng(RNG_SEED), 16, 4)
    enc = encode_attributes(data, 1)
    assert np.frombuffer(_decode(_attr_view(enc), enc), np.uint8).tolist() == data.reshape(-1).tolist()
    with pytest.raises(GltfCompressionError, match="version 1 needs KHR_meshopt_compression"):
        _decode(_attr_view(enc, name="EXT_meshopt_compression"), enc)


def test_bad_header_bytes(stream16):
    bad = b"\xb0" + stream16[1:]
    with pytest.raises(GltfCompressionError, match="bad header byte 0xb0"):
        decode_meshopt_attributes(bad, 16, 4)
    with pytest.raises(GltfCompressionError, match="bad header byte 0xa2"):
        decode_meshopt_attributes(b"\xa2" + stream16[1:], 16, 4)
    tri = encode_triangles(_grid(3, 3).reshape(-1, 3))
    with pytest.raises(GltfCompressionError, match="bad header byte 0xe0"):
        decode_meshopt_triangles(b"\xe0" + tri[1:], 24)
    seq = encode_indices(_grid(3, 3))
    with pytest.raises(GltfCompressionError, match="bad header byte 0xd0"):
        decode_meshopt_indices(b"\xd0" + seq[1:], 24)


def test_truncated_and_overlong_attribute_streams():
    data = _smooth_elements(np.random.default_rng(RNG_SEED), 300, 8)
    enc = encode_attributes(data, 0)
    body, tail = enc[:-32], enc[-32:]
    with pytest.raises(GltfCompressionError, match="truncated"):
        decode_meshopt_attributes(body[: len(body) // 2] + tail, 300, 8)
    with pytest.raises(GltfCompressionError, match="truncated"):
        decode_meshopt_attributes(enc[:20], 300, 8)
    with pytest.raises(GltfCompressionError, match="unread bytes before the tail"):
        decode_meshopt_attributes(body + b"\x00\x00" + tail, 300, 8)
    with pytest.raises(GltfCompressionError, match="unread bytes before the tail|truncated"):
        decode_meshopt_attributes(enc, 200, 8)  # wrong count


def test_invalid_channel_mode():
    data = _smooth_elements(np.random.default_rng(RNG_SEED), 16, 4)
    enc = bytearray(encode_attributes(data, 1))
    for bad in (3, 0x13, 0x10):
        enc[-1] = bad
        with pytest.raises(GltfCompressionError, match="invalid channel mode"):
            decode_meshopt_attributes(bytes(enc), 16, 4)


def test_truncated_and_overlong_index_streams():
    tris = _grid(5, 5)
    enc = encode_triangles(tris.reshape(-1, 3)[::-1])  # reversed order needs explicit indices
    with pytest.raises(GltfCompressionError, match="truncated"):
        decode_meshopt_triangles(enc[:10], tris.size)
    with pytest.raises(GltfCompressionError, match="truncated"):
        decode_meshopt_triangles(enc[: 1 + tris.size // 3 + 2] + CODEAUX, tris.size)
    with pytest.raises(GltfCompressionError, match="unread bytes"):
        decode_meshopt_triangles(enc[:-16] + b"\x00" + CODEAUX, tris.size)
    seq = encode_indices(tris)
    with pytest.raises(GltfCompressionError, match="truncated"):
        decode_meshopt_indices(seq[:-10] + bytes(4), tris.size)
    with pytest.raises(GltfCompressionError, match="unread bytes"):
        decode_meshopt_indices(seq[:-4] + b"\x05" + bytes(4), tris.size)
    with pytest.raises(GltfCompressionError, match="longer than 5 bytes"):
        decode_meshopt_indices(b"\xd1" + b"\x80" * 5 + b"\x00" + bytes(4), 1)


def test_empty_streams():
    assert decode_meshopt_attributes(encode_attributes(np.zeros((0, 8), np.uint8), 1), 0, 8).shape == (0, 8)
    assert decode_meshopt_triangles(bytes([0xE1]) + CODEAUX, 0).shape == (0,)
    assert decode_meshopt_indices(bytes([0xD1, 0, 0, 0, 0]), 0).shape == (0,)
    with pytest.raises(GltfCompressionError, match="stray bytes"):
        decode_meshopt_attributes(encode_attributes(np.zeros((1, 8), np.uint8), 1), 0, 8)


def test_corrupt_streams_raise_only_gltf_compression_errors():
    """Random byte flips either decode or raise GltfCompressionError, never IndexError and the like."""
    rng = np.random.default_rng(RNG_SEED)
    data = _smooth_elements(rng, 200, 12)
    tris = _first_use_order(_grid(8, 6).reshape(-1, 3))
    cases = [
        (encode_attributes(data, 0), lambda b: decode_meshopt_attributes(b, 200, 12)),
        (encode_attributes(data, 1, channels=[0, 1, 0x32]), lambda b: decode_meshopt_attributes(b, 200, 12)),
        (encode_triangles(tris), lambda b: decode_meshopt_triangles(b, tris.size)),
        (encode_indices(tris.reshape(-1)), lambda b: decode_meshopt_indices(b, tris.size)),
    ]
    for stream, decode in cases:
        for _ in range(150):
            bad = bytearray(stream)
            for i in rng.integers(0, len(bad), rng.integers(1, 4)):
                bad[i] = rng.integers(0, 256)
            if rng.random() < 0.3:
                cut = int(rng.integers(0, len(bad)))
                bad = bad[:cut] + bad[cut + 1 :]
            try:
                decode(bytes(bad))
            except GltfCompressionError:
                pass


def test_unwritten_fifo_entry():
    """The first triangle cannot reuse an edge: nothing was pushed yet."""
    with pytest.raises(GltfCompressionError, match="never written"):
        decode_meshopt_triangles(bytes([0xE1, 0x10]) + CODEAUX, 3)


# --------------------------------------------------------------------------------------------------
# Draco


def _draco_mesh(rng):
    """A small curved 6x5 grid sheet: positions, faces and per-vertex attributes."""
    grid = _grid(6, 5).reshape(-1, 3)
    u, v = np.meshgrid(np.linspace(0, 1, 6), np.linspace(0, 1, 5))
    pos = np.stack([u.ravel(), v.ravel(), np.sin(3 * u.ravel()) * 0.2], 1)
    normals = rng.normal(size=(len(pos), 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    uv = np.stack([u.ravel(), v.ravel()], 1)
    joints = rng.integers(0, 30, (len(pos), 4)).astype(np.uint16)
    weights = rng.random((len(pos), 4)).astype(np.float32)
    weights /= weights.sum(1, keepdims=True)
    return pos, grid.astype(np.uint32), normals, uv, joints, weights


def _accessor(ctype: int, kind: str, count: int, normalized: bool = False) -> dict:
    acc = {"componentType": ctype, "type": kind, "count": count}
    if normalized:
        acc["normalized"] = True
    return acc


def _draco_gltf(mesh, encoded: bytes, weights_accessor: dict | None = None):
    """A glTF dict and primitive for a DracoPy-encoded mesh, unique ids taken from the Draco data."""
    draco = pytest.importorskip("DracoPy")
    decoded = draco.decode(encoded)
    ids = {
        int(a["attribute_type"]): int(a["unique_id"]) for a in decoded.attributes if a["attribute_type"] != 4
    }
    pos = mesh[0]
    n = len(decoded.points)
    accessors = [
        _accessor(5126, "VEC3", n),
        _accessor(5126, "VEC3", n),
        _accessor(5126, "VEC2", n),
        _accessor(5123, "VEC4", n),
        weights_accessor or _accessor(5126, "VEC4", n),
        _accessor(5125, "SCALAR", len(mesh[1]) * 3),
    ]
    primitive = {
        "attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2, "JOINTS_0": 3, "WEIGHTS_0": 4},
        "indices": 5,
        "mode": 4,
        "extensions": {
            "KHR_draco_mesh_compression": {
                "bufferView": 2,
                "attributes": {
                    "POSITION": ids[0],
                    "NORMAL": ids[1],
                    "TEXCOORD_0": ids[3],
                    "JOINTS_0": 7,
                    "WEIGHTS_0": 9,
                },
            }
        },
    }
    assert len(pos) == n
    return {"accessors": accessors, "bufferViews": [{}, {}, {"buffer": 0}]}, primitive


def _encode_draco(mesh, **kw) -> bytes:
    draco = pytest.importorskip("DracoPy")
    pos, faces, normals, uv, joints, weights = mesh
    return draco.encode(
        pos, faces, quantization_bits=14, normals=normals, tex_coord=uv,
        generic_attributes={7: joints, 9: weights}, **kw,
    )  # fmt: skip


def test_draco_round_trip():
    mesh = _draco_mesh(np.random.default_rng(RNG_SEED))
    pos, faces, normals, uv, joints, weights = mesh
    enc = _encode_draco(mesh)
    gltf, prim = _draco_gltf(mesh, enc)
    out = decode_draco_primitive(gltf, prim, lambda i: enc if i == 2 else b"")
    assert isinstance(out, DracoPrimitive)
    assert out.indices.dtype == np.uint32 and out.indices.shape == (faces.size,)
    p = out.attributes["POSITION"]
    assert p.dtype == np.float32 and p.shape == pos.shape
    # Draco reorders vertices: match each decoded vertex to its original by position.
    dist = np.linalg.norm(p[:, None].astype(np.float64) - pos[None], axis=2)
    order = dist.argmin(1)
    extent = np.ptp(pos, axis=0).max()
    assert dist.min(1).max() <= extent / (1 << 14) * 2  # within 14-bit quantisation
    assert len(set(order.tolist())) == len(pos)
    assert _triangle_set(order[out.indices]) == _triangle_set(faces)
    assert out.attributes["JOINTS_0"].dtype == np.uint16
    assert np.array_equal(out.attributes["JOINTS_0"], joints[order])
    assert out.attributes["WEIGHTS_0"].dtype == np.float32
    assert np.abs(out.attributes["WEIGHTS_0"] - weights[order]).max() < 1e-6
    assert out.attributes["TEXCOORD_0"].shape == (len(pos), 2)
    assert np.abs(out.attributes["TEXCOORD_0"] - uv[order]).max() < 1e-6
    assert np.abs(out.attributes["NORMAL"] - normals[order]).max() < 1e-6


def test_draco_attributes_take_the_accessor_type():
    """Float weights under a normalized UNSIGNED_BYTE accessor come back as its integers."""
    mesh = _draco_mesh(np.random.default_rng(RNG_SEED))
    enc = _encode_draco(mesh, preserve_order=True)
    gltf, prim = _draco_gltf(mesh, enc, weights_accessor=_accessor(5121, "VEC4", len(mesh[0]), True))
    out = decode_draco_primitive(gltf, prim, lambda i: enc)
    w = out.attributes["WEIGHTS_0"]
    assert w.dtype == np.uint8
    assert np.abs(w / 255.0 - mesh[5]).max() <= 0.5 / 255 + 1e-6
    assert out.indices.reshape(-1, 3).tolist() == mesh[1].tolist()  # preserve_order keeps faces


def test_draco_errors():
    mesh = _draco_mesh(np.random.default_rng(RNG_SEED))
    enc = _encode_draco(mesh)
    gltf, prim = _draco_gltf(mesh, enc)
    ext = prim["extensions"]["KHR_draco_mesh_compression"]
    ext["attributes"]["WEIGHTS_0"] = 42
    with pytest.raises(GltfCompressionError, match="unique id 42"):
        decode_draco_primitive(gltf, prim, lambda i: enc)
    ext["attributes"]["WEIGHTS_0"] = 9
    gltf["accessors"][3]["type"] = "VEC3"
    with pytest.raises(GltfCompressionError, match="JOINTS_0: Draco stores 4 components"):
        decode_draco_primitive(gltf, prim, lambda i: enc)
    gltf["accessors"][3]["type"] = "VEC4"
    gltf["accessors"][3]["componentType"] = 5121
    gltf["accessors"][3]["count"] = len(mesh[0])
    mesh[4][:] = 300
    enc = _encode_draco(mesh)
    with pytest.raises(GltfCompressionError, match="do not fit"):
        decode_draco_primitive(gltf, prim, lambda i: enc)
    with pytest.raises(GltfCompressionError, match="not decodable Draco data"):
        decode_draco_primitive(gltf, prim, lambda i: b"not draco at all")
    with pytest.raises(GltfCompressionError, match="no KHR_draco_mesh_compression"):
        decode_draco_primitive(gltf, {"attributes": {}}, lambda i: enc)
    gltf["accessors"][0]["count"] = 3
    with pytest.raises(GltfCompressionError, match="accessor says 3"):
        decode_draco_primitive(gltf, prim, lambda i: _encode_draco(_draco_mesh(np.random.default_rng(1))))


def test_draco_missing_package(monkeypatch):
    monkeypatch.setitem(sys.modules, "DracoPy", None)  # makes `import DracoPy` raise ImportError
    prim = {"extensions": {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}}
    with pytest.raises(GltfCompressionError, match=r"Draco-compressed.*pip install DracoPy==2\.2\.0"):
        decode_draco_primitive({}, prim, lambda i: b"")


def test_public_names():
    assert set(gc.__all__) <= set(dir(gc))
    assert issubclass(GltfCompressionError, ValueError)
