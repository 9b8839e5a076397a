"""Tests of zptlib/pipeline/cli.py (``python -m zptlib``, ``zpt``): commands, outputs, refusals, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zptlib.pipeline import cli
from zptlib.pipeline import sources
from zptlib.pipeline import transfer as T


pytestmark = pytest.mark.usefixtures("private_shape_cache")


@pytest.fixture(scope="module")
def character_file(tmp_path_factory):
    """A low-poly stylized character written as a Z-up OBJ in centimetres."""
    import trimesh

    from data_gen.cartoon import make_character

    ch = make_character("lowpoly", 4, "test")
    v = 100.0 * ch.vertices @ np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]).T
    path = tmp_path_factory.mktemp("mesh") / "robot.obj"
    trimesh.Trimesh(v, ch.faces, process=False).export(path)
    return path, len(v)


@pytest.fixture(scope="module")
def codes_file(tmp_path_factory):
    codes = T.load_models().prior.sample(3, seed=2).codes
    path = tmp_path_factory.mktemp("pose") / "three.npy"
    np.save(path, codes)
    return path


@pytest.mark.slow
def test_help_lists_the_commands():
    run = subprocess.run([sys.executable, "-m", "zptlib", "--help"], capture_output=True, text=True)
    assert run.returncode == 0 and "transfer" in run.stdout and "motions" in run.stdout
    # The console script is installed beside the interpreter (`pip install -e .` in the Makefile).
    zpt = Path(sys.executable).parent / "zpt"
    assert zpt.exists(), "the zpt console script is not installed: run `make venv`"
    run = subprocess.run([str(zpt), "transfer", "--help"], capture_output=True, text=True)
    assert run.returncode == 0 and "--motion" in run.stdout and "--no-ttt" in run.stdout


@pytest.mark.slow
def test_transfer_writes_frames_glb_and_summary_and_refuses_to_overwrite(
    character_file, codes_file, tmp_path, capsys
):
    from zptlib.io.export import read_animated_glb

    mesh, nv = character_file
    out = tmp_path / "out"
    args = ["transfer", str(mesh), "--pose-file", str(codes_file), "--out", str(out), "--no-ttt", "--quiet"]
    before = mesh.read_bytes()
    assert cli.main(args) == 0
    assert mesh.read_bytes() == before  # the input is only read
    names = sorted(p.name for p in out.iterdir())
    assert names == ["frame_0000.obj", "frame_0001.obj", "frame_0002.obj", "three.glb", "transfer.json"]
    glb = read_animated_glb(out / "three.glb")
    assert glb.frames.shape == (3, nv, 3)
    summary = json.loads((out / "transfer.json").read_text())
    assert (
        summary["frames"] == 3
        and summary["normalisation"]["up"] == "+z"
        and summary["normalisation"]["unit"] == "cm"
    )
    # The same output again: refused, one line, no traceback; --force overwrites.
    capsys.readouterr()
    assert cli.main(args) == cli.USAGE_ERROR
    err = capsys.readouterr().err
    assert err.startswith("error:") and "--force" in err and "Traceback" not in err
    assert cli.main(args + ["--force", "--frames", "0:2", "--no-frames", "--preview"]) == 0
    assert read_animated_glb(out / "three.glb").frames.shape == (2, nv, 3)
    import matplotlib.image

    img = matplotlib.image.imread(out / "preview.png")  # rest + 2 frames side by side
    assert img.ndim == 3 and img.shape[1] > img.shape[0] and img[..., :3].std() > 0.01
    assert "preview.png" in json.loads((out / "transfer.json").read_text())["files"]


def test_method_picks_a_baseline_and_is_recorded(character_file, codes_file, tmp_path):
    mesh, nv = character_file
    out = {}
    for method in ("skinning", "part-level"):
        d = tmp_path / method
        assert cli.main(["transfer", str(mesh), "--pose-file", str(codes_file), "--out", str(d), "--method", method,
                         "--quiet", "--no-frames", "--frames", "0:1"]) == 0  # fmt: skip
        summary = json.loads((d / "transfer.json").read_text())
        assert summary["method"] == method and summary["ttt"] is False  # the baselines have no TTT
        out[method] = (d / "three.glb").read_bytes()
    assert out["skinning"] != out["part-level"]
    with pytest.raises(SystemExit):
        cli.main(["transfer", str(mesh), "--pose-file", str(codes_file), "--out", str(tmp_path / "x"),
                  "--method", "magic"])  # fmt: skip


def test_motion_by_name(character_file, tmp_path, monkeypatch):
    from data_gen.motions import test_motions

    clips = {m.name: m for m in test_motions()}
    monkeypatch.setattr(sources, "_find_motion", lambda name: clips[name])
    mesh, nv = character_file
    out = tmp_path / "walk"
    assert cli.main(["transfer", str(mesh), "--motion", "walk", "--frames", "0:8:4", "--out", str(out), "--no-ttt",
                     "--quiet", "--format", "ply"]) == 0  # fmt: skip
    assert (
        (out / "walk.glb").exists()
        and (out / "frame_0001.ply").exists()
        and not (out / "frame_0002.ply").exists()
    )


@pytest.mark.parametrize(
    "content, suffix, match",
    [
        (None, ".obj", "does not exist"),
        (b"", ".obj", "empty"),
        (b"this is not a mesh at all\n", ".obj", ""),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n", ".obj", "face"),
    ],
    ids=["missing", "empty", "not a mesh", "point cloud"],
)
def test_bad_targets_are_one_line_errors(tmp_path, codes_file, capsys, content, suffix, match):
    target = tmp_path / f"bad{suffix}"
    if content is not None:
        target.write_bytes(content)
    code = cli.main(
        ["transfer", str(target), "--pose-file", str(codes_file), "--out", str(tmp_path / "o"), "--quiet"]
    )
    err = capsys.readouterr().err
    assert code == cli.USAGE_ERROR
    assert err.startswith("error:") and err.count("\n") == 1 and "Traceback" not in err
    assert match.lower() in err.lower()
    assert not (tmp_path / "o").exists()  # nothing written on failure


def test_bad_options_are_errors(character_file, tmp_path, capsys):
    mesh, _ = character_file
    for extra, match in [(["--frames", "a:b"], "--frames"), (["--units", "-1"], "positive"),
                         (["--units", "inch"], "metres per file unit")]:  # fmt: skip
        code = cli.main(["transfer", str(mesh), "--motion", "walk", "--out", str(tmp_path / "x"), *extra])
        assert code == cli.USAGE_ERROR and match in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: --motion and --pose-file are exclusive
        cli.main(["transfer", str(mesh), "--motion", "walk", "--pose-file", "p.npy", "--out", "x"])


def test_parse_frames():
    assert cli.parse_frames(None) is None
    assert cli.parse_frames("0:30") == slice(0, 30)
    assert cli.parse_frames("0:60:2") == slice(0, 60, 2)
    assert cli.parse_frames(":10") == slice(None, 10)
    assert cli.parse_frames("3") == [3] and cli.parse_frames("0,5,10") == [0, 5, 10]
    for bad in ("x", "1:2:3:4", "1,,2"):
        with pytest.raises(ValueError, match="--frames"):
            cli.parse_frames(bad)


def test_read_pose_file(tmp_path):
    np.save(tmp_path / "c.npy", np.zeros((2, 32), np.float32))
    assert cli.read_pose_file(tmp_path / "c.npy").shape == (2, 32)
    np.savez(tmp_path / "j.npz", positions=np.zeros((1, 3, 3)), names=np.array(["pelvis", "head", "neck"]))
    j = cli.read_pose_file(tmp_path / "j.npz")
    assert isinstance(j, T.Joints) and j.names == ("pelvis", "head", "neck")
    (tmp_path / "j.json").write_text(
        json.dumps({"names": ["Hips"], "positions": [[[0, 1, 0]]], "name_map": "mixamo"})
    )
    j = cli.read_pose_file(tmp_path / "j.json")
    assert j.name_map == "mixamo" and j.positions.shape == (1, 1, 3)
    (tmp_path / "b.bvh").write_text("HIERARCHY\n")
    assert cli.read_pose_file(tmp_path / "b.bvh") == tmp_path / "b.bvh"
    np.savez(tmp_path / "e.npz", other=np.zeros(3))
    with pytest.raises(ValueError, match="needs"):
        cli.read_pose_file(tmp_path / "e.npz")
    (tmp_path / "p.txt").write_text("1 2 3")
    with pytest.raises(ValueError, match="unsupported extension"):
        cli.read_pose_file(tmp_path / "p.txt")
    with pytest.raises(FileNotFoundError):
        cli.read_pose_file(tmp_path / "missing.npy")


def test_name_value_splits_at_the_first_equals_and_refuses_empty_sides():
    import argparse

    assert cli.name_value("ours=checkpoints/shape.pt") == ("ours", "checkpoints/shape.pt")
    assert cli.name_value("a=b=c") == ("a", "b=c")  # a value may hold "="
    for bad in ("no-equals", "=path", "name=", ""):
        with pytest.raises(argparse.ArgumentTypeError, match="NAME=VALUE"):
            cli.name_value(bad)
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoints", nargs="+", type=cli.name_value)
    assert dict(ap.parse_args(["--checkpoints", "a=1", "b=2"]).checkpoints) == {"a": "1", "b": "2"}
