"""zptlib/pipeline/batch.py: ``zpt transfer DIR`` and ``zpt rig DIR`` over a folder of characters.

A folder of two small characters and a box (refused: not a biped) with two clips of four frames,
no test-time training: every job's outputs are where the single-file command puts them, the
summary lists every job, a second run skips the done jobs, a deleted or half-written output redoes
only its job, a changed option (or none recorded) redoes the jobs it made, two worker processes
write the same numbers as one, and an empty folder is an error.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from zptlib.pipeline import batch, cli

pytestmark = pytest.mark.usefixtures("private_shape_cache", "motion_clips")


@pytest.fixture(scope="module")
def motion_clips():
    """The built-in clips on disk: the batch's worker processes read them by name (a fresh clone has
    not built them yet; seconds, cached afterwards)."""
    from data_gen import build
    from zptlib.core.presets import preset_name

    build.build("motions", preset_name(), quiet=True)


CLIPS = ["--motion", "walk", "--motion", "run", "--frames", "0:4", "--no-ttt", "--quiet"]


def _run(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def _summary(out: Path) -> dict[tuple[str, str], dict]:
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and tuple(rows[0]) == batch.SUMMARY_COLUMNS
    return {(Path(r["target"]).stem, r["clip"]): r for r in rows}


def _statuses(out: Path) -> dict[tuple[str, str], str]:
    return {k: r["status"] for k, r in _summary(out).items()}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Two low-poly characters, a box and a text file."""
    import trimesh

    from data_gen.cartoon import make_character
    from tests.mesh_helpers import box

    d = tmp_path_factory.mktemp("characters")
    for name, seed in (("alice", 3), ("bob", 5)):
        ch = make_character("lowpoly", seed, "test")
        trimesh.Trimesh(ch.vertices, ch.faces, process=False).export(d / f"{name}.obj")
    trimesh.Trimesh(*box([0, 0.5, 0], [0.5, 1.0, 0.3]), process=False).export(d / "crate.obj")
    (d / "readme.txt").write_text("not a mesh")
    return d


@pytest.fixture(scope="module")
def first_run(folder, tmp_path_factory, private_shape_cache):
    out = tmp_path_factory.mktemp("batch") / "out"
    return out, _run(["transfer", folder, *CLIPS, "--out", out])


def test_a_batch_writes_every_job_like_the_single_file_command(first_run, folder, tmp_path):
    from zptlib.io.export import read_animated_glb

    out, (code, stdout, stderr) = first_run
    assert code == 1  # the box was refused
    assert "6 jobs: 4 done, 0 skipped, 2 refused, 0 failed" in stdout and "Traceback" not in stdout + stderr
    assert stderr.count("refused: ") == 2 and "crate.obj" in stderr
    rows = _summary(out)
    assert sorted(rows) == [(c, m) for c in ("alice", "bob", "crate") for m in ("run", "walk")]
    for c in ("alice", "bob"):
        for m in ("walk", "run"):
            d = out / c / m
            names = sorted(p.name for p in d.iterdir())
            assert names == sorted([f"frame_{i:04d}.obj" for i in range(4)] + [f"{m}.glb", "transfer.json"])
            assert read_animated_glb(d / f"{m}.glb").frames.shape[0] == 4
            r = rows[(c, m)]
            assert r["status"] == "done" and float(r["seconds"]) > 0 and r["message"].startswith("4 frames")
            assert r["outputs"] == f"{c}/{m}/frame_*.obj (4);{c}/{m}/{m}.glb;{c}/{m}/transfer.json"
    for m in ("walk", "run"):
        r = rows[("crate", m)]
        assert r["status"] == "refused" and "does not look like a standing biped" in r["message"]
        assert r["outputs"] == ""
    assert not (out / "crate").exists() and not list(out.rglob(".*"))  # no staging left
    # The same files as `zpt transfer alice.obj --motion walk` writes (transfer.json: the timings differ).
    single = tmp_path / "single"
    assert _run(["transfer", folder / "alice.obj", *CLIPS[:2], *CLIPS[4:], "--out", single])[0] == 0
    for name in ["walk.glb"] + [f"frame_{i:04d}.obj" for i in range(4)]:
        assert (single / name).read_bytes() == (out / "alice" / "walk" / name).read_bytes(), name


def test_a_second_run_skips_the_done_jobs_and_redoes_only_missing_or_half_written_ones(
    first_run, folder, tmp_path
):
    out = tmp_path / "out"
    shutil.copytree(first_run[0], out)
    glb = out / "alice" / "walk" / "walk.glb"
    before = glb.stat().st_mtime_ns
    code, stdout, _ = _run(["transfer", folder, *CLIPS, "--out", out])
    assert code == 1 and "0 done, 4 skipped, 2 refused" in stdout
    assert glb.stat().st_mtime_ns == before
    assert _summary(out)[("alice", "walk")]["message"].startswith("outputs complete")
    # One deleted frame: that job alone is redone.
    (out / "alice" / "run" / "frame_0002.obj").unlink()
    _run(["transfer", folder, *CLIPS, "--out", out])
    assert _statuses(out) == {("alice", "walk"): "skipped", ("alice", "run"): "done", ("bob", "walk"): "skipped",
                              ("bob", "run"): "skipped", ("crate", "walk"): "refused", ("crate", "run"): "refused"}  # fmt: skip
    assert (out / "alice" / "run" / "frame_0002.obj").is_file()
    # A killed job: its half-written files in the staging directory, no transfer.json yet; and a
    # truncated GLB under its final name. Neither is taken as done.
    (out / "bob" / "walk" / "transfer.json").unlink()
    stale = batch.staging_dir(batch.transfer_jobs([folder / "bob.obj"], folder, ["walk"], out)[0])
    stale.mkdir()
    (stale / "walk.glb").write_bytes(b"glTF\x02\x00\x00\x00")
    whole = (out / "bob" / "run" / "run.glb").read_bytes()
    (out / "bob" / "run" / "run.glb").write_bytes(whole[: len(whole) // 2])
    _run(["transfer", folder, *CLIPS, "--out", out])
    s = _statuses(out)
    assert (s[("bob", "walk")], s[("bob", "run")], s[("alice", "walk")]) == ("done", "done", "skipped")
    assert not stale.exists() and (out / "bob" / "walk" / "transfer.json").is_file()
    assert (out / "bob" / "run" / "run.glb").read_bytes() == whole
    # --force redoes everything.
    code, stdout, _ = _run(["transfer", folder, *CLIPS, "--out", out, "--force"])
    assert "4 done, 0 skipped, 2 refused" in stdout


def test_a_changed_option_redoes_the_job_and_the_same_options_skip_it(first_run, folder, tmp_path):
    """Outputs complete but made with other frames (which the outputs alone cannot tell apart) are
    redone, their extra frames removed; the same options again skip; no record redoes too."""
    only = tmp_path / "only"  # alice alone: the first run's alice/walk is this batch's one job
    only.mkdir()
    shutil.copy(folder / "alice.obj", only)
    out = tmp_path / "out"
    shutil.copytree(first_run[0], out)
    job = batch.transfer_jobs([only / "alice.obj"], only, ["walk"], out)[0]
    record = out / "alice" / "walk.options.json"
    assert batch.options_path(job, batch.TransferSettings(None, ())) == record and record.is_file()
    walk = ["transfer", only, "--motion", "walk", "--no-ttt", "--quiet", "--out", out]
    # Same options as the first run's (its other clip, run, is not an option of this job): skipped.
    assert "1 jobs: 0 done, 1 skipped" in _run([*walk, "--frames", "0:4"])[1]
    code, stdout, _ = _run([*walk, "--frames", "0:3"])
    assert code == 0 and "1 jobs: 1 done, 0 skipped" in stdout
    row = _summary(out)[("alice", "walk")]
    assert row["status"] == "redone: options changed"
    assert row["message"].startswith("changed: frames; 3 frames")
    assert sorted(p.name for p in (out / "alice" / "walk").iterdir()) == sorted(
        [f"frame_{i:04d}.obj" for i in range(3)] + ["walk.glb", "transfer.json"]
    )
    assert json.loads(record.read_text())["options"]["frames"] == "slice(0, 3, None)"
    assert "1 jobs: 0 done, 1 skipped" in _run([*walk, "--frames", "0:3"])[1]
    # Outputs without a record (a kit from before the records, a run killed just before it): redone.
    record.unlink()
    assert "1 jobs: 1 done, 0 skipped" in _run([*walk, "--frames", "0:3"])[1]
    assert _summary(out)[("alice", "walk")]["status"] == "redone: options not recorded"
    assert record.is_file() and "1 skipped" in _run([*walk, "--frames", "0:3"])[1]


@pytest.mark.slow
def test_two_workers_write_the_same_numbers_as_one(first_run, folder, tmp_path):
    from zptlib.io.export import read_animated_glb

    out = tmp_path / "out"
    code, stdout, _ = _run(["transfer", folder, *CLIPS, "--out", out, "--workers", "2"])
    assert code == 1 and "6 jobs: 4 done, 0 skipped, 2 refused, 0 failed" in stdout
    assert _statuses(out) == _statuses(first_run[0])
    for c in ("alice", "bob"):
        for m in ("walk", "run"):
            a = read_animated_glb(first_run[0] / c / m / f"{m}.glb")
            b = read_animated_glb(out / c / m / f"{m}.glb")
            np.testing.assert_array_equal(a.frames, b.frames)
            np.testing.assert_array_equal(a.faces, b.faces)


def test_zpt_rig_on_a_folder_writes_one_glb_per_character(folder, tmp_path):
    from zptlib.io.gltf_rig import read_rig

    out = tmp_path / "rigs"
    args = ["rig", folder, "--out", out, "--motion", "walk", "--motion", "jump", "--frames", "0:4", "--quiet"]
    code, stdout, stderr = _run(args)
    assert code == 1 and "3 jobs: 2 done, 0 skipped, 1 refused, 0 failed" in stdout and "crate.obj" in stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "alice.glb", "alice.options.json", "bob.glb", "bob.options.json", "summary.csv"
    ]  # fmt: skip
    for name in ("alice", "bob"):
        back = read_rig(out / f"{name}.glb")
        assert [c.name for c in back.clips] == ["walk", "jump"] and back.num_joints == 21
    rows = _summary(out)
    assert (
        rows[("alice", "walk;jump")]["status"] == "done"
        and rows[("alice", "walk;jump")]["outputs"] == "alice.glb"
    )
    assert rows[("crate", "walk;jump")]["status"] == "refused"
    # Done jobs are skipped, and other clips make the GLB incomplete: redone.
    assert "0 done, 2 skipped, 1 refused" in _run(args)[1]
    assert "2 done, 0 skipped, 1 refused" in _run(args[:-5] + ["--frames", "0:4", "--quiet"])[1]
    assert [c.name for c in read_rig(out / "alice.glb").clips] == ["walk"]
    row = _summary(out)[("alice", "walk")]
    assert row["status"] == "redone: options changed"
    assert row["message"].startswith("changed: clips, sources;")
    # Only characters: exit status 0.
    only = tmp_path / "only"
    only.mkdir()
    for name in ("alice", "bob"):
        shutil.copy(folder / f"{name}.obj", only)
    code, stdout, _ = _run(
        ["rig", only, "--out", tmp_path / "r2", "--motion", "walk", "--frames", "0:2", "--quiet"]
    )
    assert code == 0 and "2 jobs: 2 done" in stdout


def test_a_failing_job_is_reported_and_the_batch_goes_on(folder, tmp_path, monkeypatch):
    from zptlib.pipeline import outputs

    real = outputs.transfer_files

    def flaky(target, *a, **k):
        if Path(target).stem == "alice":
            raise RuntimeError("boom")
        return real(target, *a, **k)

    monkeypatch.setattr(outputs, "transfer_files", flaky)
    out = tmp_path / "out"
    code, stdout, stderr = _run(["transfer", folder, *CLIPS[:2], *CLIPS[4:], "--out", out])
    assert code == 1 and "3 jobs: 1 done, 0 skipped, 1 refused, 1 failed" in stdout and "errors.log" in stdout
    assert "failed: " in stderr and "Traceback" not in stdout + stderr
    rows = _summary(out)
    assert (
        rows[("alice", "walk")]["status"] == "failed"
        and rows[("alice", "walk")]["message"] == "RuntimeError: boom"
    )
    assert rows[("bob", "walk")]["status"] == "done" and (out / "bob" / "walk" / "walk.glb").is_file()
    log = (out / "errors.log").read_text()
    assert "alice.obj" in log and "Traceback" in log and "RuntimeError: boom" in log
    assert not (out / "alice").exists() or not list((out / "alice").iterdir())  # nothing half-written


def test_an_empty_folder_and_bad_batch_options_are_one_line_errors(folder, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("x")
    (empty / "sub").mkdir()
    (empty / "sub" / "deep.obj").write_text("v 0 0 0\n")
    for argv, match in [
        (["transfer", empty, "--motion", "walk", "--out", tmp_path / "o"], "no mesh files (.obj, .ply"),
        (["rig", empty, "--out", tmp_path / "o"], "--recursive"),
        (["transfer", folder / "alice.obj", "--motion", "walk", "--motion", "run", "--out", tmp_path / "o"],
         "several clips need a directory TARGET"),
        (["transfer", folder, "--motion", "walk", "--motion", "walk", "--out", tmp_path / "o"], "same name"),
        (["transfer", folder, "--motion", "moonwalk", "--out", tmp_path / "o"], "unknown motion 'moonwalk'"),
        (["transfer", folder, "--motion", "walk", "--out", folder], "is the TARGET directory"),
        (["rig", folder, "--out", tmp_path / "x.glb"], "--out is a directory"),
    ]:  # fmt: skip
        code, stdout, stderr = _run(argv)
        assert code == cli.USAGE_ERROR and stderr.startswith("error: ") and stderr.count("\n") == 1, stderr
        assert match in stderr, stderr
    assert not (tmp_path / "o").exists()
    with pytest.raises(SystemExit):
        cli.main(
            ["transfer", str(folder), "--motion", "walk", "--out", str(tmp_path / "o"), "--workers", "0"]
        )


def test_list_targets_and_job_names(tmp_path):
    for rel in (
        "b.OBJ",
        "a.ply",
        "c.glb",
        "notes.txt",
        ".hidden.obj",
        "sub/d.stl",
        ".git/e.obj",
        "out/f.obj",
    ):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("x")
    names = lambda paths: [p.relative_to(tmp_path).as_posix() for p in paths]  # noqa: E731
    assert names(batch.list_targets(tmp_path)) == ["a.ply", "b.OBJ", "c.glb"]
    found = batch.list_targets(tmp_path, recursive=True, exclude=tmp_path / "out")
    assert names(found) == ["a.ply", "b.OBJ", "c.glb", "sub/d.stl"]
    jobs = batch.transfer_jobs(found, tmp_path, ["walk", "run"], tmp_path / "o")
    assert [(j.name, j.clips[0]) for j in jobs][-2:] == [("sub/d", "walk"), ("sub/d", "run")]
    assert jobs[-1].out == tmp_path / "o" / "sub" / "d" / "run"
    assert batch.rig_jobs(found, tmp_path, ["walk"], tmp_path / "o")[0].out == tmp_path / "o" / "a.glb"
    (tmp_path / "a.obj").write_text("x")
    with pytest.raises(ValueError, match="would write the same outputs"):
        batch.transfer_jobs(batch.list_targets(tmp_path), tmp_path, ["walk"], tmp_path / "o")
    result = batch.BatchResult([batch.JobResult(jobs[0], "done"), batch.JobResult(jobs[1], "skipped")])
    assert result.exit_status == 0 and result.counts()["skipped"] == 1
    assert batch.BatchResult([batch.JobResult(jobs[0], "failed")]).exit_status == 1
