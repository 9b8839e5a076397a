import json
import time

import numpy as np

from data_gen import build
from zptlib.io import datasets
from zptlib.io.datasets import load_human_set
from zptlib.core.pose import within_limits
from zptlib.core.presets import data_preset


def test_humans_fast_build_manifest_and_cache_hit():
    m = build.build("humans", "fast", quiet=True)
    t = time.time()
    again = build.build("humans", "fast", quiet=True)
    assert time.time() - t < 5.0  # a cache hit takes seconds
    assert again == m
    cfg = data_preset("fast")
    assert m["counts"]["humans"] == cfg.n_humans and m["seed"] == build.SET_SEEDS["humans"]
    assert m["versions"]["anny"] and m["disk_bytes"] > 0
    d = datasets.set_dir("humans", "fast")
    assert json.loads((d / "manifest.json").read_text())["source_hash"] == build.source_hash("humans")


def test_loaded_set_is_consistent():
    hs = load_human_set("fast")
    cfg = data_preset("fast")
    assert len(hs.characters) == cfg.n_humans
    assert hs.poses.shape == (cfg.n_humans, cfg.poses_per_human, 21, 3)
    assert within_limits(hs.poses.reshape(-1, 21, 3)).all()
    s = hs.samples
    assert s["occ_points"].shape == (cfg.n_humans, cfg.n_occupancy, 3)
    assert 0.05 < s["occ_inside"].mean() < 0.6
    assert s["surface_part"].min() >= 0 and s["surface_part"].max() < 17
    # every human has its own poses
    assert not np.allclose(hs.poses[0], hs.poses[1])


def test_manifest_hash_ignores_timing():
    m = datasets.load_manifest("humans", "fast")
    m2 = dict(m, build_seconds=123.0, built_at="never")
    assert datasets.manifest_hash(m) == datasets.manifest_hash(m2)


def test_source_hash_is_per_set():
    # Editing one generator must not invalidate the others' caches.
    assert build.source_hash("humans") != build.source_hash(None)
    assert "data_gen/humans.py" in build.SETS["humans"].sources


def test_manifest_hash_ignores_workers_and_timing_counts():
    # A set built by any number of workers has one hash: the worker count and the wall times
    # (``counts`` keys with "seconds") are not content.
    m = datasets.load_manifest("humans", "fast")
    counts = dict(m["counts"], stylize_seconds_mean=0.1, synth_seconds_per_character=0.2)
    other = dict(m, workers=7, counts=dict(counts, stylize_seconds_mean=9.0, synth_seconds_per_character=3.0))
    assert datasets.manifest_hash(dict(m, workers=1, counts=counts)) == datasets.manifest_hash(other)
    assert datasets.manifest_hash(dict(m, counts=dict(m["counts"], humans=99))) != datasets.manifest_hash(m)


def test_workers_are_not_part_of_the_cache_key():
    m = build.build("humans", "fast", quiet=True)
    assert build.build("humans", "fast", quiet=True, workers=2) == m  # a cache hit, whatever N


def test_every_kit_module_a_set_builder_reads_is_in_its_sources():
    """A set is rebuilt when its sources change (``source_hash``): every zptlib module that a set's
    data_gen files import must be among them (the worker pool and the manifest reader excepted: they
    do not shape the content), or a change there would leave a stale set (real-val read
    ``zptlib/io/rig_motion.py`` unlisted)."""
    import ast

    from zptlib import REPO_ROOT

    infrastructure = {"zptlib/core/parallel.py", "zptlib/io/datasets.py"}
    for name, spec in build.SETS.items():
        files = set(build._CORE_SOURCES) | set(spec.sources)
        for dep in spec.needs:
            files |= set(build.SETS[dep].sources)
        missing = set()
        for rel in (f for f in files if f.startswith("data_gen/") and f.endswith(".py")):
            for node in ast.walk(ast.parse((REPO_ROOT / rel).read_text())):
                if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("zptlib"):
                    for mod in [node.module] + [f"{node.module}.{a.name}" for a in node.names]:
                        path = mod.replace(".", "/") + ".py"
                        if (REPO_ROOT / path).exists() and path not in files | infrastructure:
                            missing.add(path)
        assert not missing, f"{name}: {sorted(missing)}"
