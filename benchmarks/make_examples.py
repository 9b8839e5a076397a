"""Write the kit's shipped example character, ``zptlib/data/examples/mannequin.obj``, again.

Usage: ``python benchmarks/make_examples.py [--out DIR] [--check]``

The character is mannequin 0 of the test split (:func:`data_gen.hardsurface.make_mannequin`): the
mannequin family is the test-only style family, never in a training mix, so the example is a kind
of character the shape and pose modules have not seen. It is written as a DCC tool exports an OBJ
(Blender's "Z up, -Y forward"): Z up, facing -Y, centimetres, feet on z = 0, the pelvis on the Z
axis, the generator's vertex order, one ``v`` line per vertex with four decimals (1 micrometre) and
one ``f`` line per triangle; no normals or texture coordinates, which the kit does not read.

The file is deterministic (same code, same bytes): ``--check`` writes it to a temporary folder and
exits with status 1 if it differs from the shipped one.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from zptlib.io.meshio import EXAMPLE_MESH

#: Which generated character the example is.
FAMILY, SEED, SPLIT = "mannequin", 0, "test"
#: Canonical (x left, y up, z forward; metres) -> the file's (x, y, z) in centimetres: Y up becomes
#: Z up and +Z forward becomes -Y forward, a proper rotation (x, y, z) -> (x, -z, y).
TO_FILE = 100.0 * np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def example_character():
    """The rigged character behind the example: a :class:`zptlib.core.character.Character` (canonical frame)."""
    from data_gen.hardsurface import make_mannequin

    return make_mannequin(SEED, SPLIT)


def obj_text(vertices: np.ndarray, faces: np.ndarray, name: str) -> str:
    """The OBJ file of a canonical mesh in the file frame of :data:`TO_FILE`.

    Parameters
    ----------
    vertices : (V, 3) float canonical vertices (metres, Y up, facing +Z).
    faces : (F, 3) int triangles.
    name : the object's name (``o`` line).

    Returns
    -------
    str, the whole file.
    """
    v = np.asarray(vertices, dtype=np.float64) @ TO_FILE.T
    v[np.abs(v) < 5e-5] = 0.0  # no "-0.0000" lines: the same bytes on every platform
    f = np.asarray(faces, dtype=np.int64) + 1
    head = [
        f"# zpt-kit example character: {name}, T-pose, {len(v)} vertices, {len(f)} triangles",
        "# Z up, facing -Y, centimetres, feet on z = 0 (an OBJ as Blender exports it with up Z, forward -Y)",
        "# written by benchmarks/make_examples.py",
        f"o {name}",
    ]
    lines = [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in v] + [f"f {a} {b} {c}" for a, b, c in f]
    return "\n".join(head + lines) + "\n"


def write_example(directory: Path = EXAMPLE_MESH.parent) -> Path:
    """Write the example OBJ into ``directory`` (default: the package's); returns its path."""
    ch = example_character()
    path = Path(directory) / EXAMPLE_MESH.name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(obj_text(ch.vertices, ch.faces, ch.name))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=EXAMPLE_MESH.parent, help="folder to write to")
    ap.add_argument("--check", action="store_true", help="compare with the shipped file instead of writing")
    args = ap.parse_args(argv)
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            same = write_example(Path(tmp)).read_bytes() == EXAMPLE_MESH.read_bytes()
        print(f"{EXAMPLE_MESH.name}: {'up to date' if same else 'DIFFERS from a fresh build'}")
        return 0 if same else 1
    path = write_example(args.out)
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
