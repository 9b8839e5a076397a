"""Tests of zptlib/train/train_parts.py: the part head's fine-tune on fitted codes' embeddings."""

from __future__ import annotations

import pytest
import torch
from tests.pose_helpers import box_character
from tests.shape_helpers import tiny_model

from zptlib.fitting.shape_fit import fit_key
from zptlib.train.train_parts import (
    PartEmbeddings,
    finetune_part_head,
    head_accuracy,
    part_embeddings,
    warped_characters,
)


def _data(sm, points=64):
    chars = [box_character(f"box-{i}", 1.3 + 0.2 * i, i) for i in range(3)]
    codes = torch.randn(3, sm.config.code_dim, generator=torch.Generator().manual_seed(1)) * 0.1
    return chars, part_embeddings(sm, chars, codes, None, points=points, seed=0)


def test_embeddings_are_the_decoders_reads_of_the_vertices_with_their_rig_labels():
    sm = tiny_model(n=3)
    chars, d = _data(sm)
    assert d.embeddings.shape == (3, 64, sm.config.embed_dim) and d.labels.shape == (3, 64)
    assert d.names == ["box-0", "box-1", "box-2"]
    # Every label is the rig's label of some vertex of the character, and the draw is seeded.
    for c, lab in zip(chars, d.labels):
        assert set(lab.tolist()) <= set(c.part_labels().tolist())
    again = part_embeddings(
        sm, chars, torch.stack([torch.zeros(sm.config.code_dim)] * 3), None, points=64, seed=0
    )
    assert torch.equal(again.labels, d.labels)
    with pytest.raises(ValueError, match="one code"):
        part_embeddings(sm, chars, torch.zeros(2, sm.config.code_dim), None)
    with pytest.raises(ValueError, match="points"):
        part_embeddings(sm, chars, torch.zeros(3, sm.config.code_dim), None, points=0)


def test_finetune_learns_the_labels_changes_only_the_part_head_and_keeps_the_fit_key():
    sm = tiny_model(n=3)
    _, d = _data(sm, points=256)
    before = {k: v.clone() for k, v in sm.state_dict().items()}
    key = fit_key(sm)
    acc0 = head_accuracy(sm, d)
    losses = finetune_part_head(sm, d, 300, batch=256, lr=1e-2, seed=0)
    assert len(losses) == 300 and sum(losses[-20:]) < 0.9 * sum(losses[:20])
    assert head_accuracy(sm, d) > acc0
    changed = {k for k, v in sm.state_dict().items() if not torch.equal(v, before[k])}
    assert changed and all(k.startswith("decoder.part_head.") for k in changed)
    assert fit_key(sm) == key  # the fits of the module stay valid
    # Same seed, same head.
    sm2 = tiny_model(n=3)
    finetune_part_head(sm2, d, 300, batch=256, lr=1e-2, seed=0)
    assert all(torch.equal(a, b) for a, b in zip(sm.state_dict().values(), sm2.state_dict().values()))


def test_fit_key_follows_what_the_fit_reads():
    a, b = tiny_model(n=3, seed=0), tiny_model(n=3, seed=1)
    assert fit_key(a) == fit_key(tiny_model(n=3, seed=0)) and fit_key(a) != fit_key(b)
    with torch.no_grad():
        a.decoder.inv_head[0].weight.add_(1.0)
    assert fit_key(a) == fit_key(tiny_model(n=3, seed=0))


def test_finetune_refuses_bad_settings():
    sm = tiny_model(n=3)
    d = PartEmbeddings(torch.zeros(1, 4, sm.config.embed_dim), torch.zeros(1, 4, dtype=torch.long))
    with pytest.raises(ValueError):
        finetune_part_head(sm, d, -1)
    with pytest.raises(ValueError):
        finetune_part_head(sm, d, 1, batch=0)


def test_warped_copies_keep_labels_faces_floor_and_height_band_order():
    """Each character, then its warped copies: the same faces and labels, on the floor, every
    vertex moved inside its own height band (the warp keeps the order of heights); the warps are
    seeded per (seed, character, copy), so adding a character leaves the others' copies alone."""
    import numpy as np

    chars = [box_character(f"box-{i}", 1.3 + 0.2 * i, i) for i in range(2)]
    out = warped_characters(chars, 3, seed=5)
    assert [c.name for c in out] == ["box-0", "box-0~warp0", "box-0~warp1", "box-0~warp2",
                                     "box-1", "box-1~warp0", "box-1~warp1", "box-1~warp2"]  # fmt: skip
    for c in out:
        src = chars[int(c.name[4])]
        assert np.array_equal(c.faces, src.faces) and np.array_equal(c.labels, src.part_labels())
        assert abs(float(c.vertices[:, 1].min())) < 1e-6
        y0 = np.asarray(src.vertices)[:, 1]
        order = np.argsort(y0, kind="stable")
        assert np.all(np.diff(c.vertices[order, 1]) >= -1e-5)  # heights keep their order
    assert np.allclose(out[0].vertices, chars[0].vertices)  # the original is kept as it is
    assert not np.allclose(out[1].vertices, out[2].vertices)  # copies differ
    again = warped_characters(chars[:1], 3, seed=5)
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(again, out[:4]))
    with pytest.raises(ValueError, match="copies"):
        warped_characters(chars, -1)
