"""Speed as a user feels it (issue (P)): the stage timings of zptlib.core.timing, the stages a whole
``zpt transfer`` records, and the caches a second transfer reads instead of refitting (the source
avatar's shape code, a clip's pose codes, one directory for the kit's caches), each giving what a
fit gives, bit for bit."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from zptlib import REPO_ROOT
from zptlib.core import timing
from zptlib.io.meshio import EXAMPLE_MESH

# --- zptlib.core.timing ---------------------------------------------------------------------------


def test_a_stage_outside_a_recording_records_nothing():
    with timing.stage("x"):
        pass
    timing.book("x", 1.0)
    with timing.recording() as times:
        pass
    assert times == {}


def test_stages_are_exclusive_and_add_up_within_the_wall_time():
    t0 = time.perf_counter()
    with timing.recording() as times:
        with timing.stage("outer"):
            time.sleep(0.02)
            with timing.stage("inner"):
                time.sleep(0.03)
            with timing.stage("inner"):  # a stage entered again adds up
                time.sleep(0.01)
            timing.book("booked", 1e6)  # never more than the open stage has left
        with timing.recording() as nested:  # takes the stages over while it is open
            with timing.stage("elsewhere"):
                pass
    wall = time.perf_counter() - t0
    assert set(times) == {"outer", "inner", "booked"} and set(nested) == {"elsewhere"}
    assert all(v >= 0 for v in times.values())
    assert times["inner"] >= 0.04 and times["booked"] >= 0.02 - 1e-3
    assert sum(times.values()) <= wall


def test_a_stage_decorates_a_function_and_survives_an_exception():
    @timing.stage("f")
    def f(fail):
        """f's docstring."""
        if fail:
            raise RuntimeError("boom")
        return 3

    with timing.recording() as times:
        assert f(False) == 3
        with pytest.raises(RuntimeError):
            f(True)
    assert f.__doc__ == "f's docstring." and set(times) == {"f"}


# --- a whole transfer, by stage -------------------------------------------------------------------

#: The stages every ``zpt transfer`` of a mesh file with a clip and TTT records ("average human" is read
#: once per process, so an earlier test may have taken it).
TRANSFER_STAGES = {"model loading", "pose source", "mesh reading", "preparation", "shape fit", "parts",
                   "driving avatar fit", "TTT", "deform", "writing outputs"}  # fmt: skip


def test_a_transfer_records_its_stages_within_its_wall_time(tmp_path, monkeypatch):
    from zptlib.pipeline import cli

    monkeypatch.setenv("ZPT_CACHE", str(tmp_path / "cache"))
    argv = ["transfer", str(EXAMPLE_MESH), "--motion", "walk", "--frames", "0:2", "--out", str(tmp_path / "o"),
            "--quiet", "--no-frames"]  # fmt: skip
    t0 = time.perf_counter()
    with timing.recording() as times:
        assert cli.main(argv) == 0
    wall = time.perf_counter() - t0
    assert TRANSFER_STAGES <= set(times), sorted(TRANSFER_STAGES - set(times))
    assert all(v >= 0 for v in times.values()), times
    assert sum(times.values()) <= wall
    # Without a recording the library keeps no record, and the file it writes is as before.
    assert "timings_s" in json.loads((tmp_path / "o" / "transfer.json").read_text())


def _bench():
    spec = importlib.util.spec_from_file_location(
        "bench_transfer", REPO_ROOT / "benchmarks" / "bench_transfer.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_the_benchmark_times_a_fresh_process_and_compares_outputs(tmp_path):
    bench = _bench()
    cache = tmp_path / "cache"
    (cache / "bodies").mkdir(parents=True)
    for f in bench._body_cache_files():  # this session's average human: no Anny build in the child
        (cache / "bodies" / f.name).write_bytes(f.read_bytes())
    run = bench.run_once(REPO_ROOT, EXAMPLE_MESH, "walk", "0:2", tmp_path / "a", cache)
    assert TRANSFER_STAGES | {"import", "interpreter start", "interpreter exit", "other"} <= set(run["times"])
    assert all(v >= 0 for v in run["times"].values())
    assert sum(run["times"].values()) <= run["wall"] + 1e-6
    again = bench.run_once(REPO_ROOT, EXAMPLE_MESH, "walk", "0:2", tmp_path / "b", cache)  # warm: read
    notes = json.loads((tmp_path / "b" / "transfer.json").read_text())["notes"]
    assert any(n.startswith("shape code read from the cache") for n in notes)
    # The same files bar the warm run's note; its timings and the cache key are not compared.
    assert bench.same_outputs(tmp_path / "a", tmp_path / "b") == (
        False,
        "1 of 4 files differ, e.g. transfer.json",
    )
    d = json.loads((tmp_path / "b" / "transfer.json").read_text())
    d["notes"] = [n for n in d["notes"] if not n.startswith("shape code read from the cache")]
    (tmp_path / "b" / "transfer.json").write_text(json.dumps(d))
    assert bench.same_outputs(tmp_path / "a", tmp_path / "b") == (True, "4 files")
    (tmp_path / "b" / "frame_0001.obj").write_text("changed")
    assert not bench.same_outputs(tmp_path / "a", tmp_path / "b")[0]
    assert "stage" in bench._table({"a": [run], "b": [again]})
    assert subprocess.run([sys.executable, str(REPO_ROOT / "benchmarks" / "bench_transfer.py"), "--help"],
                          capture_output=True).returncode == 0  # fmt: skip


# --- the caches a second transfer reads -----------------------------------------------------------


def test_one_setting_moves_the_shape_codes_with_the_kits_cache(tmp_path, monkeypatch):
    from zptlib.core.body import cache_dir
    from zptlib.pipeline.character import shape_cache_dir
    from zptlib.pipeline.sources import pose_cache_dir

    monkeypatch.delenv("ZPT_CACHE", raising=False)
    monkeypatch.setenv("ZPT_CACHE_DIR", str(tmp_path / "kit"))
    assert shape_cache_dir() == tmp_path / "kit" / "shape_fits" and shape_cache_dir().parent == cache_dir()
    assert pose_cache_dir() == tmp_path / "kit" / "pose_codes"
    monkeypatch.delenv("ZPT_CACHE_DIR")
    monkeypatch.setenv("ZPT_CACHE", str(tmp_path / "old"))  # the shape cache's own variable moves both
    assert shape_cache_dir() == tmp_path / "old" / "shape_fits" and cache_dir() == tmp_path / "old"
    monkeypatch.setenv("ZPT_CACHE_DIR", str(tmp_path / "kit"))  # both set: $ZPT_CACHE keeps the shape codes
    assert shape_cache_dir() == tmp_path / "old" / "shape_fits"


@pytest.fixture
def models():
    from zptlib.pipeline.transfer import load_models

    return load_models()


def test_the_driving_avatars_fit_is_cached_on_disk_bit_for_bit(tmp_path, monkeypatch, models):
    from zptlib.pipeline import character, loading

    monkeypatch.setenv("ZPT_CACHE", str(tmp_path))
    monkeypatch.setattr(character, "_DRIVING_FITS", {})
    fresh = loading.driving_code(models, 0)  # the per-process fit the transfer used to redo
    first = character.driving_fit(models, 0)  # fitted, written
    assert len(list((tmp_path / "shape_fits").glob("*.pt"))) == 1
    monkeypatch.setattr(character, "_DRIVING_FITS", {})  # a new process
    read = character.driving_fit(models, 0)
    assert read is not first and character.driving_fit(models, 0) is read  # then once per process
    for fit in (first, read):
        assert torch.equal(fit.code, fresh.code) and fit.code.dtype == fresh.code.dtype
        assert (fit.local is None) == (fresh.local is None)
        assert fit.local is None or torch.equal(fit.local, fresh.local)
    assert character.driving_fit(models, 0, use_cache=False) is fresh  # no cache: as before


def test_a_clips_pose_codes_are_cached_on_disk_bit_for_bit(tmp_path, monkeypatch, models):
    from zptlib.pipeline import sources

    monkeypatch.setenv("ZPT_CACHE_DIR", str(tmp_path))
    kw = dict(frames=[0, 3], prior=models.prior)
    fitted = sources.resolve_human_pose("walk", cache=False, **kw)
    assert not (tmp_path / "pose_codes").exists()
    first = sources.resolve_human_pose("walk", **kw)
    (entry,) = (tmp_path / "pose_codes").glob("*.npz")
    read = sources.resolve_human_pose("walk", **kw)
    for src in (first, read):
        assert np.array_equal(src.codes, fitted.codes) and src.codes.dtype == fitted.codes.dtype
        assert src.fit_error == fitted.fit_error and np.array_equal(src.avatar_posed, fitted.avatar_posed)
    # Other frames, another seed or other fit steps: another entry, never the cached codes.
    sources.resolve_human_pose("walk", frames=[0, 4], prior=models.prior, iterations=5)
    assert len(list((tmp_path / "pose_codes").glob("*.npz"))) == 2
    # A corrupt entry is refitted, not trusted.
    entry.write_bytes(b"not an npz")
    again = sources.resolve_human_pose("walk", **kw)
    assert np.array_equal(again.codes, fitted.codes)
