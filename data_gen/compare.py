"""Compare two built data folders array by array (``data/<preset>`` or one set directory).

Usage::

    python -m data_gen.compare data/fast /tmp/data_fast_before
    python -m data_gen.compare data/fast /tmp/old --ignore manifest_hash

Every ``.npz`` file must hold the same keys, and every array the same dtype, shape and values
(``np.array_equal``); a 0-d string array holding JSON (a character's ``meta``, the provenance of
the evaluation pairs) is compared as parsed JSON, so that timing entries can be left out. Every
``manifest.json`` is compared without its timing fields; any other file byte for byte. Timing
entries (left out everywhere): any key containing ``seconds`` and ``built_at`` / ``workers``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

#: Keys that hold wall times (or the worker count) rather than content.
TIMING_KEYS = ("built_at", "workers")


def _is_timing(key: str) -> bool:
    return "seconds" in key or key in TIMING_KEYS


def strip_keys(obj, ignore: tuple[str, ...] = ()):
    """A JSON value without its timing entries and the keys in ``ignore`` (at every depth)."""
    if isinstance(obj, dict):
        return {k: strip_keys(v, ignore) for k, v in obj.items() if not (_is_timing(k) or k in ignore)}
    if isinstance(obj, list):
        return [strip_keys(v, ignore) for v in obj]
    return obj


def _json_or_none(a: np.ndarray):
    if a.ndim != 0 or a.dtype.kind != "U":
        return None
    try:
        return json.loads(str(a))
    except json.JSONDecodeError:
        return None


def compare_npz(a: Path, b: Path, ignore: tuple[str, ...] = ()) -> list[str]:
    """Differences between two ``.npz`` files (an empty list when they are equal)."""
    out = []
    with np.load(a) as za, np.load(b) as zb:
        if sorted(za.files) != sorted(zb.files):
            return [f"{a}: keys {sorted(za.files)} != {sorted(zb.files)}"]
        for k in za.files:
            x, y = za[k], zb[k]
            jx, jy = _json_or_none(x), _json_or_none(y)
            if jx is not None and jy is not None:
                if strip_keys(jx, ignore) != strip_keys(jy, ignore):
                    out.append(f"{a}[{k}]: JSON differs")
            elif x.dtype != y.dtype or x.shape != y.shape:
                out.append(f"{a}[{k}]: {x.dtype}{x.shape} != {y.dtype}{y.shape}")
            elif not np.array_equal(x, y):
                out.append(f"{a}[{k}]: values differ")
    return out


def compare_dirs(a: Path, b: Path, ignore: tuple[str, ...] = ()) -> list[str]:
    """Differences between two data folders: missing files, then file by file (see the module doc).

    ``ignore`` names JSON keys to leave out besides the timing ones (e.g. ``manifest_hash`` when
    comparing with a build whose manifests were hashed differently)."""
    a, b = Path(a), Path(b)
    fa = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    fb = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    out = [f"only in {a}: {p}" for p in sorted(fa - fb)] + [f"only in {b}: {p}" for p in sorted(fb - fa)]
    for rel in sorted(fa & fb):
        pa, pb = a / rel, b / rel
        if rel.suffix == ".npz":
            out += compare_npz(pa, pb, ignore)
        elif rel.name == "manifest.json":
            ma, mb = (strip_keys(json.loads(p.read_text()), ignore) for p in (pa, pb))
            if ma != mb:
                keys = sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k))
                out.append(f"{pa}: manifest differs in {keys}")
        elif pa.read_bytes() != pb.read_bytes():
            out.append(f"{pa}: bytes differ")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m data_gen.compare", description=__doc__.split("\n")[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--ignore", nargs="*", default=[], help="JSON keys to leave out besides timing")
    args = parser.parse_args(argv)
    n = sum(1 for p in args.a.rglob("*") if p.is_file())
    diffs = compare_dirs(args.a, args.b, tuple(args.ignore))
    for d in diffs:
        print(d)
    print(f"{n} files compared: {'equal' if not diffs else f'{len(diffs)} differences'}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
