"""Tests of the shipped example character (zptlib.io.meshio.EXAMPLE_MESH, benchmarks/make_examples.py):
it is small and packaged, reads as the Z-up centimetre biped it was written as, and the command line
poses it with the shipped BVH into a GLB that glTF readers load."""

from __future__ import annotations

import fnmatch
import hashlib
import importlib.util
import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from zptlib import REPO_ROOT
from zptlib.io.bvh import EXAMPLE_BVH, read_bvh
from zptlib.io.meshio import EXAMPLE_MESH, load_mesh, to_canonical
from zptlib.pipeline.transfer import check_biped

#: The issue's limit on the shipped OBJ.
MAX_BYTES = 600_000


def _make_examples():
    """benchmarks/make_examples.py as a module (benchmarks/ is no package)."""
    spec = importlib.util.spec_from_file_location(
        "make_examples", REPO_ROOT / "benchmarks" / "make_examples.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def example():
    return load_mesh(EXAMPLE_MESH)


def test_example_is_small_and_in_the_package_data():
    assert EXAMPLE_MESH.is_file() and EXAMPLE_MESH.suffix == ".obj"
    assert EXAMPLE_MESH.stat().st_size < MAX_BYTES
    data = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    patterns = data["tool"]["setuptools"]["package-data"]["zptlib"]
    rel = EXAMPLE_MESH.relative_to(REPO_ROOT / "zptlib").as_posix()
    assert any(fnmatch.fnmatch(rel, p) for p in patterns), f"{rel} not matched by {patterns}"
    # zptlib names no generator module, not even in a data file's comments.
    assert "data_gen" not in EXAMPLE_MESH.read_text()


def test_example_reads_as_a_z_up_centimetre_biped(example):
    v, f = example.vertices, example.faces
    assert example.format == "obj" and not example.notes
    assert v.shape[1] == 3 and len(f) > 1000 and f.min() == 0 and f.max() == len(v) - 1
    # Written as a DCC tool exports: feet on z = 0, a person's height in centimetres, centred on x.
    assert v[:, 2].min() == 0.0 and 150.0 < v[:, 2].max() < 200.0
    assert abs(v[:, 0].min() + v[:, 0].max()) < 1e-3
    canon = to_canonical(v, f)
    n = canon.normalisation
    assert (n.up, n.forward, n.unit, n.scale) == ("+z", "-y", "cm", 0.01)
    assert canon.notes == [f"up +z, forward -y, {n.scale_reason}"]  # detected without a doubt
    check = check_biped(canon, raise_error=False)
    assert check.is_biped and not check.warnings


def test_obj_text_round_trips_through_the_reader(example, tmp_path):
    """The writer's frame convention is the one the detection reads back: canonical -> OBJ -> canonical."""
    mk = _make_examples()
    canon = to_canonical(example.vertices, example.faces)
    path = tmp_path / "again.obj"
    path.write_text(mk.obj_text(canon.vertices, canon.faces, "again"))
    back = load_mesh(path)
    assert np.allclose(back.vertices, canon.vertices @ mk.TO_FILE.T, atol=1e-4)  # 4 decimals of cm
    again = to_canonical(back.vertices, back.faces)
    assert (again.normalisation.up, again.normalisation.forward) == ("+z", "-y")
    assert np.abs(again.vertices - canon.vertices).max() < 1e-5  # metres
    assert np.array_equal(back.faces, canon.faces)


@pytest.mark.slow
def test_cli_poses_the_example_with_the_shipped_bvh(example, tmp_path, monkeypatch):
    import trimesh

    from zptlib.io.export import read_animated_glb

    monkeypatch.setenv("ZPT_CACHE", str(tmp_path / "cache"))  # the subprocess inherits it
    before = _sha(EXAMPLE_MESH)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "zptlib", "transfer", str(EXAMPLE_MESH), "--pose-file", str(EXAMPLE_BVH),
           "--no-ttt", "--frames", "0:3", "--quiet", "--out", str(out)]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert _sha(EXAMPLE_MESH) == before  # the input is only read
    stem = EXAMPLE_BVH.stem
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{stem}.glb", "transfer.json"] + [f"frame_{i:04d}.obj" for i in range(3)]
    )
    summary = json.loads((out / "transfer.json").read_text())
    assert summary["pose_kind"] == "bvh" and summary["frames"] == 3
    assert summary["normalisation"]["up"] == "+z" and summary["normalisation"]["unit"] == "cm"

    nv = len(example.vertices)
    anim = read_animated_glb(out / f"{stem}.glb")
    assert anim.frames.shape == (3, nv, 3)
    assert np.array_equal(anim.faces, example.faces)
    assert np.abs(anim.rest - example.vertices).max() < 1e-3  # the file's own rest mesh, float32
    assert anim.fps == pytest.approx(read_bvh(EXAMPLE_BVH).fps)
    # Posed, in the file's frame and units: it moved, it kept its size, and its feet stay near z = 0.
    assert np.abs(anim.frames - anim.rest).max(axis=(1, 2)).min() > 1.0  # cm
    height = np.ptp(anim.frames[..., 2], axis=1)
    assert np.all((height > 0.8 * 171.0) & (height < 1.1 * 171.3))
    assert np.abs(anim.frames[..., 2].min(axis=1)).max() < 5.0
    # Another glTF reader agrees on the vertex count (morph targets aside).
    scene = trimesh.load(out / f"{stem}.glb", process=False)
    assert sum(len(g.vertices) for g in scene.geometry.values()) == nv
