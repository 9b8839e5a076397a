"""Tests of zptlib/models/shape.py: losses against slow references, the modules, the committed checkpoints."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from zptlib import REPO_ROOT
from zptlib.models.shape import (
    COMMITTED_CHECKPOINTS,
    ShapeConfig,
    code_regularization,
    denormalize_points,
    fourier_features,
    inverse_loss,
    load_shape_model,
    local_regularization,
    normalize_points,
    occupancy_loss,
    part_loss,
)
from zptlib.core.skeleton import HUMAN

from tests.shape_helpers import TINY, box_mesh as _box_mesh, tiny_model as _tiny_model


# ---------------------------------------------------------------------------------- losses


def test_occupancy_loss_matches_slow_reference():
    g = torch.Generator().manual_seed(1)
    logits = torch.randn(4, 50, generator=g, dtype=torch.float64)
    inside = torch.rand(4, 50, generator=g) > 0.5
    ref = 0.0
    for lg, o in zip(logits.flatten().tolist(), inside.flatten().tolist()):
        p = 1 / (1 + math.exp(-lg))
        ref -= o * math.log(p) + (1 - o) * math.log(1 - p)
    assert occupancy_loss(logits, inside).item() == pytest.approx(ref / logits.numel(), rel=1e-9)


def test_part_loss_matches_slow_reference_and_mask():
    g = torch.Generator().manual_seed(2)
    logits = torch.randn(3, 20, HUMAN.num_parts, generator=g, dtype=torch.float64)
    labels = torch.randint(HUMAN.num_parts, (3, 20), generator=g)
    mask = torch.rand(3, 20, generator=g) > 0.3
    terms = []
    for b in range(3):
        for n in range(20):
            row = logits[b, n].tolist()
            lse = math.log(sum(math.exp(v) for v in row))
            terms.append((-(row[int(labels[b, n])] - lse), bool(mask[b, n])))
    assert part_loss(logits, labels).item() == pytest.approx(np.mean([t for t, _ in terms]), rel=1e-9)
    assert part_loss(logits, labels, mask).item() == pytest.approx(
        np.mean([t for t, m in terms if m]), rel=1e-9
    )
    assert part_loss(logits, labels, torch.zeros_like(mask)).item() == 0.0


def test_inverse_loss_and_code_regularization_match_references():
    g = torch.Generator().manual_seed(3)
    a, b = (
        torch.randn(2, 7, 3, generator=g, dtype=torch.float64),
        torch.randn(2, 7, 3, generator=g, dtype=torch.float64),
    )
    ref = np.mean([np.sum((a[i, j].numpy() - b[i, j].numpy()) ** 2) for i in range(2) for j in range(7)])
    assert inverse_loss(a, b).item() == pytest.approx(ref, rel=1e-12)
    c = torch.randn(5, 8, generator=g, dtype=torch.float64)
    assert code_regularization(c, 2.0).item() == pytest.approx(
        np.mean([float(r @ r) for r in c]) / 4, rel=1e-12
    )
    assert code_regularization(torch.zeros(8)).item() == 0.0


def test_loss_shape_mismatch_raises():
    with pytest.raises(ValueError):
        occupancy_loss(torch.zeros(3), torch.zeros(4))
    with pytest.raises(ValueError):
        part_loss(torch.zeros(3, HUMAN.num_parts), torch.zeros(4, dtype=torch.long))
    with pytest.raises(ValueError):
        inverse_loss(torch.zeros(3, 3), torch.zeros(3, 2))
    with pytest.raises(ValueError):
        code_regularization(torch.zeros(3), sigma=0)


def test_local_regularization_matches_slow_reference():
    g = torch.Generator().manual_seed(3)
    z = torch.randn(2, 3, 4, 4, 4, generator=g, dtype=torch.float64)
    ref = sum(
        float((z[b, :, i, j, k] ** 2).sum())
        for b in range(2)
        for i in range(4)
        for j in range(4)
        for k in range(4)
    )
    assert local_regularization(z, sigma=2.0).item() == pytest.approx(ref / (2 * 64) / 4.0, rel=1e-9)
    assert local_regularization(z[0]).item() == pytest.approx(float((z[0] ** 2).sum(0).mean()), rel=1e-9)


# ---------------------------------------------------------------------------------- modules


def test_local_grid_read_matches_trilinear_reference():
    m = _tiny_model(local_resolution=3)
    dec = m.decoder
    z = torch.randn(1, 2, 3, 3, 3, generator=torch.Generator().manual_seed(0))
    b = dec.encoding.bounds
    x = (torch.rand(1, 6, 3, generator=torch.Generator().manual_seed(1)) * 2 - 1) * b  # inside the box
    got = dec.sample_local(x, z)[0]
    u = ((x[0] / b + 1) / 2 * 2).numpy()  # cell coordinates in [0, 2] (align_corners: corners on cells)
    for n in range(6):
        i0 = np.minimum(np.floor(u[n]).astype(int), 1)
        t = u[n] - i0
        ref = torch.zeros(2)
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    w = (t[0] if dx else 1 - t[0]) * (t[1] if dy else 1 - t[1]) * (t[2] if dz else 1 - t[2])
                    # grid_sample indexes (x, y, z) as (W, H, D): the last three dims in reverse.
                    ref += w * z[0, :, i0[2] + dz, i0[1] + dy, i0[0] + dx]
        assert torch.allclose(got[n], ref, atol=1e-5)
    far = torch.full((1, 2, 3), 5.0)  # outside the box: the prior mean, zero
    assert torch.equal(dec.sample_local(far, z), torch.zeros(1, 2, 2))
    with pytest.raises(ValueError):
        dec.sample_local(x, torch.zeros(1, 2, 4, 4, 4))


def test_embedding_from_a_precomputed_point_term_matches_the_first_layer_on_the_concatenation():
    m = _tiny_model(local_resolution=3)
    dec = m.decoder
    gen = torch.Generator().manual_seed(2)
    x = torch.rand(2, 9, 3, generator=gen) - 0.5
    codes, z = torch.randn(2, TINY.code_dim, generator=gen), torch.randn(2, 2, 3, 3, 3, generator=gen)
    # The slow reference: F's first layer as one Linear on [gamma(x), z(x)], as the paper writes it.
    feats = torch.cat([dec.encoding(x), dec.sample_local(x, z)], dim=-1)
    ref = dec.f_rest(dec.f_point(feats) + dec.f_code(codes)[:, None, :])
    assert torch.allclose(dec.embed(x, codes, z), ref, atol=1e-6)
    pre = dec.point_term(x)
    assert pre.shape == (2, 9, dec.f_point.out_features)
    got = dec(x, codes, z, point_term=pre)
    assert torch.allclose(got.embedding, ref, atol=1e-6)
    assert torch.allclose(got.occupancy_logits, dec(x, codes, z).occupancy_logits, atol=1e-6)


def test_forward_shapes_and_inverse_switch():
    m = _tiny_model()
    x = torch.rand(2, 11, 3) - 0.5
    out = m(x, torch.tensor([0, 2]))
    assert out.embedding.shape == (2, 11, TINY.embed_dim)
    assert out.occupancy_logits.shape == (2, 11)
    assert out.part_logits.shape == (2, 11, HUMAN.num_parts)
    assert out.inverse.shape == (2, 11, 3)
    m0 = _tiny_model(use_inverse=False)
    assert m0.decoder.inv_head is None
    assert m0(x, torch.tensor([0, 1])).inverse is None
    # "w/o inv" drops exactly Q's parameters.
    n_q = sum(p.numel() for p in m.decoder.inv_head.parameters())
    assert sum(p.numel() for p in m.parameters()) - sum(p.numel() for p in m0.parameters()) == n_q


def test_code_table_init_is_small_and_seeded():
    a, b = _tiny_model(n=50, seed=4), _tiny_model(n=50, seed=4)
    assert torch.equal(a.codes.weight, b.codes.weight)
    assert a.codes.weight.std().item() == pytest.approx(TINY.code_init_std, rel=0.3)
    assert a.mean_code().shape == (TINY.code_dim,)


def test_code_regularization_pulls_codes_to_zero():
    c = torch.full((4, 8), 3.0, requires_grad=True)
    opt = torch.optim.SGD([c], lr=0.1)
    for _ in range(200):
        opt.zero_grad()
        code_regularization(c).backward()
        opt.step()
    assert c.abs().max().item() < 0.1


def test_fourier_features_and_normalisation():
    x = torch.rand(5, 3)
    f = fourier_features(x, 3)
    assert f.shape == (5, 3 + 18)
    assert torch.equal(f[:, :3], x)
    assert torch.allclose(f[:, 3], torch.sin(torch.pi * x[:, 0]))
    v, _ = _box_mesh(1.6)
    n = normalize_points(v, 1.6)
    assert n[:, 1].min() == pytest.approx(-0.5) and n[:, 1].max() == pytest.approx(0.5)
    assert np.allclose(denormalize_points(n, 1.6), v)


def test_bad_input_raises_value_error():
    m = _tiny_model()
    with pytest.raises(ValueError):
        m.decoder(torch.zeros(2, 5, 2), torch.zeros(2, TINY.code_dim))
    with pytest.raises(ValueError):
        m.decoder(torch.zeros(2, 5, 3), torch.zeros(3, TINY.code_dim))
    with pytest.raises(ValueError):
        ShapeConfig(hidden=0)
    with pytest.raises(FileNotFoundError):
        load_shape_model(REPO_ROOT / "checkpoints" / "does_not_exist.pt")


# ---------------------------------------------------------------------------------- inference


# ---------------------------------------------------------------------------------- checkpoints / baseline


@pytest.mark.parametrize("short, name", list(COMMITTED_CHECKPOINTS.items()))
def test_committed_checkpoint_loads(short, name):
    path = REPO_ROOT / "checkpoints" / name
    assert path.exists(), f"committed checkpoint {name} is missing"
    model, ckpt = load_shape_model(path)
    with_inverse = short != "w/o inv"
    assert model.config.use_inverse == with_inverse
    assert (model.decoder.inv_head is None) == (not with_inverse)
    # The paper's recipe supervises P on the humans only; the committed one and its ablation on all.
    assert ckpt["config"]["train"]["part_supervision"] == ("humans" if short == "humans-only P" else "all")
    assert set(ckpt["config"]) == {"train", "model"}
    assert {"humans", "stylized-train"} <= set(ckpt["data_manifest_hash"])
    assert all(isinstance(h, str) and len(h) == 16 for h in ckpt["data_manifest_hash"].values())
    assert {"occ", "part", "code", "total"} <= set(ckpt["final_losses"])
    assert ("inverse" in ckpt["final_losses"]) == with_inverse
    assert all(np.isfinite(v) for v in ckpt["final_losses"].values())
    # The command as it was run: committed checkpoints predate the layered package (zptlib.train_shape).
    assert ckpt["command"].startswith(("python -m zptlib.train.train_shape", "python -m zptlib.train_shape"))
    assert len(ckpt["history"]["step"]) == len(ckpt["history"]["occ"]) > 1
    assert model.codes.weight.shape[0] == len(ckpt["names"]) == len(ckpt["is_human"])
    if model.config.local_resolution:  # the humans' local grids only, and the mean grid
        n_base = sum(1 for n, h in zip(ckpt["names"], ckpt["is_human"]) if h and "~warp" not in n)
        assert model.local_codes.weight.shape[0] == n_base > 0
        assert torch.isfinite(model.local_mean).all() and model.local_mean.abs().sum() > 0


def test_part_head_variant_loads_its_base_with_its_own_head_and_fuse_weight(tmp_path, monkeypatch):
    """A part-head variant holds only ``P``: loaded, it is its base module with that head (every
    other tensor the base's) and its own fusion weight; a base whose trunk changed is refused."""
    from zptlib.io import checkpoint as ckpt_io
    from zptlib.models.shape import model_config_dict as _model_config_dict
    from zptlib.models.shape import part_head_variant, trunk_key

    base = _tiny_model(n=3, seed=0)
    ck = {"kind": "shape", "config": {"model": _model_config_dict(base.config), "train": {}},
          "state_dict": base.state_dict(), "names": base.names, "data_manifest_hash": {}, "command": "x",
          "final_losses": {}, "part_fuse_weight": 0.25}  # fmt: skip
    ckpt_io.write_checkpoint(tmp_path / "base.pt", ck)
    other = _tiny_model(n=3, seed=5)  # another head (and trunk): only its head is kept
    variant = part_head_variant(tmp_path / "base.pt", base, {**ck, "part_fuse_weight": 0.5})
    with torch.no_grad():
        for k, v in base.decoder.part_head.state_dict().items():
            variant["state_dict"][f"decoder.part_head.{k}"].copy_(other.decoder.part_head.state_dict()[k])
    assert all(k.startswith("decoder.part_head.") for k in variant["state_dict"])
    ckpt_io.write_checkpoint(tmp_path / "variant.pt", variant)
    m, loaded = load_shape_model(tmp_path / "variant.pt")
    b, _ = load_shape_model(tmp_path / "base.pt")
    assert b.part_fuse_weight == 0.25 and m.part_fuse_weight == 0.5
    for k, v in m.state_dict().items():
        want = other.state_dict()[k] if k.startswith("decoder.part_head.") else b.state_dict()[k]
        assert torch.equal(v, want), k
    assert trunk_key(m) == trunk_key(b) and loaded["part_head_of"] and loaded["command"] == "x"
    # The base re-trained (another trunk): the variant no longer fits it.
    ckpt_io.write_checkpoint(tmp_path / "base.pt", {**ck, "state_dict": other.state_dict()})
    with pytest.raises(ValueError, match="other embeddings"):
        load_shape_model(tmp_path / "variant.pt")
