"""Start-up speed (issue (P)): the command line's parser builds without torch, the average human is
cached on disk (keyed, atomic, rebuilt when stale or corrupt, never required), checkpoints are read
once per process."""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from zptlib import REPO_ROOT
from zptlib.core import body
from zptlib.core.character import Character

# Run in a fresh interpreter: this test session has long imported torch. Every way of asking for help
# or making an argument error, then the modules that were imported.
_PROBE = """
import json, sys
from zptlib.pipeline import cli

cli.build_parser()
calls = [[], ["--help"], ["transfer", "--help"], ["rig", "--help"], ["motions", "--help"], ["transfer"],
         ["transfer", "x.obj", "--motion", "walk", "--out", "o", "--method", "bad"], ["rig", "x.obj"], ["nope"]]
for argv in calls:
    try:
        cli.main(argv)
    except SystemExit:
        pass
print(json.dumps(sorted(sys.modules)))
"""

#: What the parser may not pull in: the heavy libraries and the kit's layers below the command line.
_HEAVY = ("torch", "numpy", "scipy", "anny", "warp", "trimesh", "pyvista", "tqdm")
_KIT_ALLOWED = {"zptlib", "zptlib.pipeline", "zptlib.pipeline.cli"}


def test_help_and_argument_errors_import_no_torch():
    run = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, cwd=REPO_ROOT)
    assert run.returncode == 0, run.stderr
    assert "usage: zpt" in run.stdout + run.stderr
    modules = json.loads(run.stdout.strip().splitlines()[-1])
    heavy = sorted({m.split(".")[0] for m in modules} & set(_HEAVY))
    assert not heavy, f"building the parser or --help imported {heavy}: import them in the command functions"
    kit = sorted(m for m in modules if m.split(".")[0] == "zptlib" and m not in _KIT_ALLOWED)
    assert not kit, f"building the parser imported the kit's modules {kit}"


def test_the_parsers_choices_are_the_pipelines():
    from zptlib.pipeline import cli, config

    assert cli.METHOD_CHOICES == tuple(config.METHODS)
    assert cli.SKELETON_CHOICES == config.SKELETONS


# --- the average human's disk cache ---------------------------------------------------------------


def _small_character(shift: float = 0.0) -> Character:
    """A box on the human rig, bound to the pelvis: what the cache mechanics are tested on (an Anny
    build takes seconds)."""
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=np.float32) + shift
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                  [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # fmt: skip
    w = np.zeros((8, 21), np.float32)
    w[:, 0] = 1.0
    return Character(v, f, w, np.zeros((21, 3), np.float32), "average-human", {"phenotype": {"age": 2 / 3}})


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache directory, a counting stand-in for the Anny build and no average human in memory
    (also afterwards, so later tests get the real one)."""
    monkeypatch.setenv("ZPT_CACHE_DIR", str(tmp_path / "cache"))
    builds = []

    def build():
        builds.append(1)
        return _small_character(len(builds) / 10)

    monkeypatch.setattr(body, "_build_average_human", build)
    body._average_human.cache_clear()
    yield builds
    body._average_human.cache_clear()


def _fresh_process_read():
    """``average_human()`` as a new process sees it: nothing in memory, the disk cache only."""
    body._average_human.cache_clear()
    return body.average_human()


def _assert_identical(a: Character, b: Character) -> None:
    for k in ("vertices", "faces", "weights", "joints"):
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), k
    assert (a.name, a.meta, a.skeleton.name) == (b.name, b.meta, b.skeleton.name)


def test_cache_dir_order(monkeypatch, tmp_path):
    for var in ("ZPT_CACHE_DIR", "ZPT_CACHE", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert body.cache_dir() == tmp_path / "home" / ".cache" / "zpt-kit"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert body.cache_dir() == tmp_path / "xdg" / "zpt-kit"
    monkeypatch.setenv("ZPT_CACHE", str(tmp_path / "kit"))
    assert body.cache_dir() == tmp_path / "kit"
    monkeypatch.setenv("ZPT_CACHE_DIR", str(tmp_path / "dir"))
    assert body.cache_dir() == tmp_path / "dir"


def test_the_second_process_reads_what_the_first_built(cache, tmp_path):
    first = body.average_human()
    path = body.average_human_cache_path()
    assert path.parent == tmp_path / "cache" / "bodies" and path.is_file() and len(cache) == 1
    assert not [p for p in path.parent.iterdir() if p != path], "a temporary file was left behind"
    second = _fresh_process_read()
    assert len(cache) == 1, "a cache hit rebuilt the body"
    _assert_identical(first, second)
    assert body.average_human() is not body.average_human(), "each call returns a copy"


@pytest.mark.parametrize("change", ["anny", "params", "format", "code"])
def test_a_changed_key_rebuilds(cache, monkeypatch, change):
    body.average_human()
    old = body.average_human_cache_path()
    if change == "anny":
        real = body._package_version
        monkeypatch.setattr(body, "_package_version", lambda p: "99.0" if p == "anny" else real(p))
    elif change == "params":
        monkeypatch.setattr(
            body, "AVERAGE_HUMAN_PHENOTYPES", {**body.AVERAGE_HUMAN_PHENOTYPES, "height": 0.4}
        )
    elif change == "format":
        monkeypatch.setattr(body, "CACHE_FORMAT", body.CACHE_FORMAT + 1)
    else:  # an edit of the conversion code: the key hashes the build modules' source
        monkeypatch.setattr(body, "_BUILD_MODULES", (*body._BUILD_MODULES, "presets"))
    new = body.average_human_cache_path()
    assert new != old
    rebuilt = _fresh_process_read()
    assert len(cache) == 2 and new.is_file()
    _assert_identical(rebuilt, _small_character(0.2))


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty", "foreign key"])
def test_a_corrupted_cache_file_is_rebuilt_with_a_note(cache, caplog, damage):
    body.average_human()
    path = body.average_human_cache_path()
    data = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"not an npz file")
    elif damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        path.write_bytes(b"")
    else:  # a valid file of another key copied over this one
        with np.load(path) as z:
            arrays = dict(z)
        arrays["key"] = np.array("average_human-0")
        with path.open("wb") as f:
            np.savez(f, **arrays)
    with caplog.at_level(logging.WARNING, logger="zptlib.core.body"):
        rebuilt = _fresh_process_read()
    assert len(cache) == 2, "the damaged file was trusted"
    assert "unreadable body cache" in caplog.text
    _assert_identical(rebuilt, _small_character(0.2))
    _assert_identical(_fresh_process_read(), rebuilt)  # and the rebuilt file is good again
    assert len(cache) == 2


def test_an_unwritable_cache_dir_falls_back_to_building(tmp_path, monkeypatch, cache, caplog):
    # A regular file where the directory should be: unwritable even for root, who ignores modes.
    (tmp_path / "blocked").write_text("")
    monkeypatch.setenv("ZPT_CACHE_DIR", str(tmp_path / "blocked" / "cache"))
    with caplog.at_level(logging.WARNING, logger="zptlib.core.body"):
        a = body.average_human()
    assert "cannot write the body cache" in caplog.text
    _assert_identical(a, _small_character(0.1))
    _fresh_process_read()
    assert len(cache) == 2, "nothing could be cached, so the next process builds again"


@pytest.mark.slow
def test_the_cached_average_human_is_bit_identical_to_a_fresh_build(tmp_path, monkeypatch):
    """The real Anny body: built and cached by another process, read here, equal to a build here."""
    env = {**os.environ, "ZPT_CACHE_DIR": str(tmp_path / "cache"), "WARP_LOG_LEVEL": "error"}
    code = "from zptlib.core import body; body.average_human(); print(body.average_human_cache_path())"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=REPO_ROOT)
    assert run.returncode == 0, run.stderr
    monkeypatch.setenv("ZPT_CACHE_DIR", str(tmp_path / "cache"))
    assert str(body.average_human_cache_path()) == run.stdout.strip().splitlines()[-1]
    fresh = body._build_average_human()

    def no_build():
        raise AssertionError("the cache was not read")

    monkeypatch.setattr(body, "_build_average_human", no_build)
    try:
        cached = _fresh_process_read()
    finally:
        body._average_human.cache_clear()
    _assert_identical(cached, fresh)


# --- checkpoints -------------------------------------------------------------------------------------


def test_a_checkpoint_is_read_once_per_process_and_again_when_rewritten(tmp_path, monkeypatch):
    from zptlib.models.pose_deform import COMMITTED_CHECKPOINT
    from zptlib.pipeline import loading
    from zptlib.pipeline.skeletons import load_models

    monkeypatch.setattr(loading, "_LOADED", {})
    load_models.cache_clear()  # its entries hold Models from before the swap above
    a = loading.load_human_models()
    committed = REPO_ROOT / "checkpoints" / COMMITTED_CHECKPOINT
    monkeypatch.chdir(REPO_ROOT)
    same = [loading.load_human_models(method="ours"), loading.load_human_models(str(committed)),
            loading.load_human_models(f"checkpoints/../checkpoints/{COMMITTED_CHECKPOINT}"),
            loading.load_human_models(method="skinning"), load_models(), load_models(None, "ours", "human"),
            load_models(method="ours", skeleton="human")]  # fmt: skip
    assert all(m is a for m in same), "one checkpoint file was read more than once"
    copy = tmp_path / "pose.pt"
    shutil.copy2(committed, copy)
    b = loading.load_human_models(str(copy))
    assert b is not a and loading.load_human_models(str(copy)) is b
    st = copy.stat()
    os.utime(copy, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # rewritten in place
    c = loading.load_human_models(str(copy))
    assert c is not b and loading.load_human_models(str(copy)) is c
    assert loading.load_human_models() is a


def test_the_quadruped_checkpoint_is_read_once(monkeypatch):
    from zptlib.pipeline import loading

    monkeypatch.setattr(loading, "_LOADED", {})
    a = loading.load_quadruped_models()
    assert loading.load_quadruped_models(method="skinning") is a and a.skeleton == "quadruped"
