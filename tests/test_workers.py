"""Data synthesis in worker processes: every set is the same, array for array, for 1 and 2 workers.

Small sets built through the generators into temporary folders, once in this process and once
with a pool of two workers (started once for the module, about 2 s per worker)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from data_gen import build
from data_gen import eval_pairs as E
from data_gen import motions as M
from data_gen.charset import save_character_set
from data_gen.clothing import sample_clothed
from data_gen.families import build_families_set
from data_gen.stylize import sample_stylized
from zptlib.io import datasets
from zptlib.core import parallel


@pytest.fixture(scope="module", autouse=True)
def _stop_workers():
    yield
    parallel.shutdown()


def assert_same_files(a: Path, b: Path) -> int:
    """Both folders hold the same files; every array of every .npz is equal (dtype, shape, values,
    the JSON meta strings verbatim); other files are equal byte for byte, but a manifest (it
    records the worker count and build time; compared apart). Returns the array count."""
    fa = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    fb = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert fa == fb and fa
    n = 0
    for rel in fa:
        if rel.name == "manifest.json":
            continue
        if rel.suffix != ".npz":
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
            continue
        with np.load(a / rel) as za, np.load(b / rel) as zb:
            assert za.files == zb.files, rel
            for k in za.files:
                x, y = za[k], zb[k]
                assert x.dtype == y.dtype and x.shape == y.shape, (rel, k)
                assert np.array_equal(x, y), (rel, k)
                n += 1
    return n


def _build_twice(tmp_path: Path, fn) -> tuple[Path, Path]:
    """Run ``fn(out_dir, workers)`` with 1 and 2 workers, into ``w1/`` and ``w2/``."""
    out = []
    for w in (1, 2):
        d = tmp_path / f"w{w}"
        d.mkdir()
        fn(d, w)
        out.append(d)
    return out[0], out[1]


@pytest.mark.slow
def test_human_set_same_for_any_workers(tmp_path, monkeypatch):
    # The whole path: build() of the fast human set (8 humans, their samples and poses) and its manifest.
    monkeypatch.setattr(datasets, "DATA_ROOT", tmp_path)
    manifests = {}
    for w in (1, 2):
        manifests[w] = build.build("humans", "fast", force=True, quiet=True, workers=w)
        (tmp_path / "fast" / "humans").rename(tmp_path / f"w{w}")
    assert assert_same_files(tmp_path / "w1", tmp_path / "w2") > 0
    m1, m2 = manifests[1], manifests[2]
    assert (m1["workers"], m2["workers"]) == (1, 2)
    assert datasets.manifest_hash(m1) == datasets.manifest_hash(m2)
    strip = ("workers", "build_seconds", "built_at")
    assert {k: v for k, v in m1.items() if k not in strip} == {k: v for k, v in m2.items() if k not in strip}


@pytest.mark.slow
def test_stylized_set_same_for_any_workers(tmp_path):
    counts = {}

    def run(d, w):
        counts[w] = build_families_set(d, "fast", build.SET_SEEDS["stylized-test"], "test", workers=w)

    assert assert_same_files(*_build_twice(tmp_path, run)) > 0
    assert counts[1] == counts[2]
    # No wall time inside the characters: their files do not change from build to build.
    with np.load(next((tmp_path / "w1" / "characters").glob("*.npz"))) as z:
        assert "seconds" not in str(z["meta"])


def test_stylized_train_family_same_for_any_workers():
    a, b = (sample_stylized("train", 3, seed=41, progress=False, workers=w) for w in (1, 2))
    for x, y in zip(a, b):
        assert x.name == y.name and json.dumps(x.meta) == json.dumps(y.meta)
        for k in ("vertices", "faces", "weights", "joints"):
            assert np.array_equal(getattr(x, k), getattr(y, k)), (x.name, k)


@pytest.mark.slow
def test_clothed_set_same_for_any_workers(tmp_path):
    def run(d, w):
        chars = sample_clothed(2, seed=3000, workers=w)
        save_character_set(d, chars, 1024, 2048, seed=3001, desc="clothed", workers=w)

    assert assert_same_files(*_build_twice(tmp_path, run)) > 0


def test_eval_pairs_same_for_any_workers(tmp_path, humans):
    clips = [M.test_motion(n) for n in ("walk", "jump")]
    selection = E.make_selection(clips, ("walk", "jump"), 2)

    def run(d, w):
        E.write_eval_set(d, "stand-in", humans[:3], selection, seed=5, workers=w)
        E.write_eval_set(d, "no-gt", humans[:2], selection, seed=6, budget_bytes=0, workers=w)

    assert assert_same_files(*_build_twice(tmp_path, run)) > 0


def _slow_square(x: int, delay: float) -> int:
    time.sleep(delay)
    return x * x


def _fail(x: int) -> int:
    if x == 2:
        raise RuntimeError(f"item {x} failed")
    return x


def test_starmap_keeps_the_order_of_the_items():
    # Early items take longest, so they finish last.
    args = [(i, 0.05 * (5 - i)) for i in range(6)]
    assert parallel.starmap(_slow_square, args, workers=2, progress=False) == [i * i for i in range(6)]
    gen = ((i, 0.0) for i in range(7))  # a generator, read lazily
    assert parallel.starmap(_slow_square, gen, workers=2, progress=False, total=7) == [
        i * i for i in range(7)
    ]
    assert parallel.starmap(_slow_square, args[:2], workers=1, progress=False) == [0, 1]
    assert parallel.starmap(_slow_square, [], workers=2, progress=False) == []


def test_starmap_raises_the_error_of_a_worker():
    with pytest.raises(RuntimeError, match="item 2 failed"):
        parallel.starmap(_fail, [(i,) for i in range(5)], workers=2, progress=False)
    assert parallel.starmap(_fail, [(0,), (1,)], workers=2, progress=False) == [0, 1]  # pool still usable


@pytest.mark.parametrize("bad", [0, -1, -4])
def test_workers_must_be_positive_on_the_command_line(bad, capsys):
    with pytest.raises(SystemExit) as e:
        build.main(["humans", "--preset", "fast", "--workers", str(bad)])
    assert e.value.code == 2
    assert (
        f"--workers must be a positive integer (1 = no worker processes), got {bad}"
        in capsys.readouterr().err
    )


@pytest.mark.parametrize("bad", [0, -2, 1.5, "2", True, None])
def test_workers_must_be_positive_in_python(bad):
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        parallel.check_workers(bad)
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        build.build("humans", "fast", workers=bad)
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        parallel.starmap(_fail, [(0,)], workers=bad)
