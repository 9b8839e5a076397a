"""Tests of the quadruped sets of data_gen/build.py (``quadrupeds``, ``quadruped-val``, ``hippo-test``):
registration, counts, which animals they hold, and that zptlib.io.datasets reads them as quadrupeds.

Built into a temporary data root (``zptlib.io.datasets.DATA_ROOT`` patched), never into ``data/``.
"""

from __future__ import annotations

import numpy as np
import pytest

from data_gen import build
from data_gen import quadrupeds as quads
from zptlib.io import datasets
from zptlib.core.presets import data_preset
from zptlib.core.skeleton import QUADRUPED

QUAD_SETS = ("quadrupeds", "quadruped-val", "hippo-test")


def test_sets_are_registered_with_seeds_sources_and_preset_sizes():
    for name in QUAD_SETS:
        assert name in build.SETS and name in build.SET_SEEDS
        assert "data_gen/quadrupeds.py" in build.SETS[name].sources
    seeds = list(build.SET_SEEDS.values())
    assert len(set(seeds)) == len(seeds)  # no two sets share a random stream
    fast, full = data_preset("fast"), data_preset("full")
    assert full.n_quadrupeds == sum(quads.TRAINING_COUNTS.values()) == 34
    assert 6 <= fast.n_quadrupeds <= 10 and fast.n_hippo_test == 4 and full.n_hippo_test >= 8
    assert 0 < fast.n_quadruped_val <= full.n_quadruped_val


def test_family_counts_spread_like_the_training_shapes():
    w = quads.TRAINING_COUNTS
    assert build.quadruped_family_counts(34, w) == w  # the full set is training_shapes itself
    assert build.quadruped_family_counts(8, w) == dict.fromkeys(quads.FAMILIES, 2)
    for n in range(0, 40):
        c = build.quadruped_family_counts(n, w)
        assert sum(c.values()) == n and list(c) == list(quads.FAMILIES)
        # Never more than one off the exact share, and a bigger set never holds fewer of a family.
        assert all(abs(c[f] - n * w[f] / 34) < 1 for f in w)
        if n:
            prev = build.quadruped_family_counts(n - 1, w)
            assert all(c[f] >= prev[f] for f in w)
    with pytest.raises(ValueError, match="n must be"):
        build.quadruped_family_counts(-1, w)


@pytest.mark.slow
def test_training_and_val_animals_are_the_generators_items(tmp_path):
    seed = build.SET_SEEDS["quadrupeds"]
    train = build.quadruped_set_characters("quadrupeds", "fast", seed, n=4)
    # n = 4: the first animal of each family of training_shapes(seed), renamed, split "train".
    assert [c.meta["family"] for c in train] == list(quads.FAMILIES)
    assert [c.meta["seed"] for c in train] == [seed * 100_000] * 4
    assert [c.name for c in train] == [f"quadrupeds-{i:04d}-{f}" for i, f in enumerate(quads.FAMILIES)]
    ref = quads.sample_quadrupeds("cat", 1, seed)[0]
    assert train[0].meta["generator_name"] == ref.name
    np.testing.assert_array_equal(train[0].vertices, ref.vertices)
    val_seed = build.SET_SEEDS["quadruped-val"]
    val = build.quadruped_set_characters("quadruped-val", "fast", val_seed, n=4)
    assert [c.meta["family"] for c in val] == list(quads.FAMILIES)
    assert all(c.meta["split"] == "train" for c in train + val)
    # Another seed: none of the validation animals is a training animal of the full set.
    full_seeds = {(f, seed * 100_000 + i) for f, k in quads.TRAINING_COUNTS.items() for i in range(k)}
    assert not {(c.meta["family"], c.meta["seed"]) for c in val} & full_seeds
    assert all(c.skeleton is QUADRUPED for c in train + val)
    with pytest.raises(ValueError, match="not a quadruped set"):
        build.quadruped_set_characters("humans", "fast", 0, n=1)


@pytest.mark.slow
def test_hippo_test_builds_and_loads_as_quadrupeds(tmp_path, monkeypatch):
    monkeypatch.setattr(datasets, "DATA_ROOT", tmp_path)
    m = build.build("hippo-test", "fast", quiet=True)
    cfg = data_preset("fast")
    assert m["counts"]["characters"] == cfg.n_hippo_test and m["counts"]["skeleton"] == "quadruped"
    assert set(m["counts"]["per_family"]) == {"hippo"} and m["seed"] == build.SET_SEEDS["hippo-test"]
    assert (tmp_path / "fast" / "hippo-test" / "manifest.json").exists()
    chars, smp, manifest = datasets.load_character_set("hippo-test", "fast")
    assert manifest["source_hash"] == build.source_hash("hippo-test")
    assert len(chars) == cfg.n_hippo_test and all(c.skeleton is QUADRUPED for c in chars)
    assert all(c.meta["family"] == "hippo" and c.meta["split"] == "test" for c in chars)
    assert [c.name for c in chars] == [str(n) for n in smp["names"]]
    # The charset layout: samples of every animal, labels in the quadruped's 17 parts from its rig.
    n = len(chars)
    assert smp["occ_points"].shape == (n, cfg.n_occupancy, 3) and smp["surface_face"].shape == (
        n,
        cfg.n_surface,
    )
    assert 0.05 < smp["occ_inside"].mean() < 0.6
    assert smp["surface_part"].min() >= 0 and smp["surface_part"].max() < QUADRUPED.num_parts
    c = chars[0]
    faces = c.faces[smp["surface_face"][0]]
    labels = c.part_labels()
    # A surface sample's label is one of its triangle's corner labels (argmax weight per corner).
    assert np.mean([smp["surface_part"][0][i] in labels[faces[i]] for i in range(500)]) > 0.99
    # The hippos stay out of the training sets (their measurements lie outside every family's).
    assert all(c.meta["measurements"]["leg_ratio"] < quads.MEASURED["cow"]["leg_ratio"][0] for c in chars)
    # A second build is a cache hit.
    assert build.build("hippo-test", "fast", quiet=True) == m
