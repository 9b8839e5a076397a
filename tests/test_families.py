"""Tests of data_gen/families.py: the registry of style families and mixed sets."""

from __future__ import annotations

import numpy as np
import pytest

from data_gen import families as F
from data_gen.measure import measure


def test_registry_and_counts():
    assert set(F.FAMILIES) >= {"classic", "chibi", "cartoon", "lowpoly", "robot", "mannequin", "costume"}
    assert F.TEST_ONLY_FAMILY in F.FAMILIES and F.TEST_ONLY_FAMILY not in F.families_of("train")
    assert set(F.families_of("test")) == set(F.FAMILIES)
    for split in F.SPLITS:
        for n in (0, 5, 24, 600):
            counts = F.family_counts(n, split)
            assert sum(counts.values()) == n and max(counts.values()) - min(counts.values()) <= 1
    assert min(F.family_counts(24, "test").values()) >= 3  # every family represented three times
    assert F.families_of("val") == F.families_of("train")  # validation: the training families
    for split in ("train", "val"):
        with pytest.raises(ValueError, match="test-only"):
            F.sample_family(F.TEST_ONLY_FAMILY, 1, 0, split)
    with pytest.raises(ValueError, match="unknown style family"):
        F.sample_family("octopus", 1, 0)
    with pytest.raises(ValueError, match="split"):
        F.families_of("dev")


@pytest.mark.slow
def test_a_small_mix_is_valid_seeded_and_varied():
    chars = F.sample_mix(7, seed=3, split="test")
    fams = [c.meta["style_family"] for c in chars]
    assert fams == list(F.families_of("test"))  # one of each, registry order
    again = F.sample_mix(7, seed=3, split="test")
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(chars, again))
    m = {c.meta["style_family"]: measure(c) for c in chars}
    for c in chars:
        assert np.bincount(c.part_labels(), minlength=17).min() > 0, c.meta["style_family"]
        assert abs(float(c.vertices[:, 1].min())) < 1e-4  # feet on the floor
    # The families differ where they should, measured on the meshes.
    assert m["chibi"].head_share >= 0.27 and m["chibi"].head_share > 1.5 * m["robot"].head_share
    assert m["lowpoly"].num_faces <= 2000 < m["classic"].num_faces
    assert m["robot"].num_components > 10 and m["mannequin"].num_components > 10
    assert m["costume"].num_components > 4  # the Anny body (skin, teeth, two eyes) plus costume pieces


@pytest.mark.slow
def test_families_test_set_layout(tmp_path):
    from zptlib.core.presets import data_preset

    counts = F.build_families_set(tmp_path, "fast", seed=6000, split="test")
    cfg = data_preset("fast")
    assert counts["characters"] == cfg.n_stylized_test and counts["families"] == len(F.FAMILIES)
    with np.load(tmp_path / "samples.npz") as z:
        names = [str(n) for n in z["names"]]
        assert z["occ_points"].shape == (cfg.n_stylized_test, cfg.n_occupancy, 3)
        assert z["surface_part"].max() < 17 and 0.02 < z["occ_inside"].mean() < 0.7
    assert len(set(names)) == len(names) and all(n.startswith("stylized-test-6000-") for n in names)
    assert sorted(p.stem for p in (tmp_path / "characters").glob("*.npz")) == sorted(names)


def test_validation_characters_come_from_the_training_tables():
    # Same seed, same character: "val" differs from "train" only by the seed its set uses.
    a, b = (F.sample_family("chibi", 1, seed=11, split=s)[0] for s in ("train", "val"))
    assert np.array_equal(a.vertices, b.vertices) and a.meta["style_family"] == b.meta["style_family"]
