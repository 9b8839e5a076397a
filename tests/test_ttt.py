"""Tests of zptlib/fitting/ttt.py: each loss against a known answer, the pair sampler, and the procedure."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.pose_helpers import TINY_MODEL, box_character, tiny_prior
from zptlib.core import lbs
from zptlib.core import mesh as meshlib
from zptlib.models.deform_mesh import deform
from zptlib.models.fitted_character import FittedCharacter
from zptlib.models.pose_deform import PoseDeformation
from zptlib.fitting.ttt import (
    DrivingPair,
    TTTConfig,
    adapt,
    edge_loss,
    prepare,
    same_part_pairs,
    tuned_parameters,
    volume_loss,
)


def _rotation(seed=0):
    g = torch.Generator().manual_seed(seed)
    q = torch.linalg.qr(torch.randn(3, 3, generator=g))[0]
    return q * torch.sign(torch.det(q))


def test_rigid_motion_gives_zero_volume_and_edge_loss():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(50, 3, generator=g)
    R, t = _rotation(), torch.tensor([0.3, -1.0, 2.0])
    moved = x @ R.T + t
    dx = moved - x
    assert volume_loss(x[:25], x[25:], dx[:25], dx[25:]) < 1e-10
    edges = torch.tensor([[0, 1], [1, 2], [2, 3], [10, 40]])
    assert edge_loss(x, moved, edges) < 1e-10
    assert edge_loss(x, moved[None].expand(3, -1, -1), edges) < 1e-10  # batched poses


def test_uniform_scale_gives_the_computed_values():
    g = torch.Generator().manual_seed(1)
    x = torch.randn(40, 3, generator=g)
    s = 2.0
    dx = (s - 1.0) * x
    xi, xj, di, dj = x[:20], x[20:], dx[:20], dx[20:]
    want = ((s - 1.0) ** 2) * ((xi - xj).norm(dim=-1) ** 2).mean()
    assert volume_loss(xi, xj, di, dj) == pytest.approx(float(want), rel=1e-5)
    edges = torch.tensor([[0, 1], [2, 3], [4, 5]])
    assert edge_loss(x, s * x, edges) == pytest.approx(1.0, rel=1e-5)  # (2 - 1)^2
    # Slow reference for the volume loss: the paper's double sum, one pair at a time, as a mean.
    ref = np.mean([(np.linalg.norm(a - b) - np.linalg.norm(a + da - b - db)) ** 2
                   for a, b, da, db in zip(xi.numpy(), xj.numpy(), di.numpy(), dj.numpy())])  # fmt: skip
    assert volume_loss(xi, xj, di, dj) == pytest.approx(ref, rel=1e-5)
    with pytest.raises(ValueError):
        volume_loss(xi, xj[:5], di, dj)
    with pytest.raises(ValueError):
        edge_loss(x, x, torch.tensor([0, 1, 2]))


def test_same_part_pairs_stay_in_their_part():
    labels = np.array([0] * 30 + [1] * 5 + [2] * 1 + [3] * 64)
    g = torch.Generator().manual_seed(0)
    p = same_part_pairs(labels, 5000, g)
    assert p.shape == (5000, 2)
    assert (labels[p[:, 0]] == labels[p[:, 1]]).all() and (p[:, 0] != p[:, 1]).all()
    assert 2 not in set(labels[p[:, 0]])  # a one-sample part has no pair
    share = np.bincount(labels[p[:, 0]], minlength=4) / 5000
    np.testing.assert_allclose(share[[0, 1, 3]], np.array([30, 5, 64]) / 99, atol=0.03)
    again = same_part_pairs(labels, 5000, torch.Generator().manual_seed(0))
    assert torch.equal(p, again)
    with pytest.raises(ValueError):
        same_part_pairs(np.arange(5), 10, g)


@pytest.fixture(scope="module")
def setup():
    torch.manual_seed(0)
    model = PoseDeformation(TINY_MODEL, tiny_prior())
    # Give M something to correct: random output layers instead of the zero initialisation.
    with torch.no_grad():
        for p in model.trainable_parameters():
            p.add_(0.05 * torch.randn(p.shape))
    ch = box_character("box", 1.5, 0)
    src = box_character("src", 1.7, 1)
    g = torch.Generator().manual_seed(0)
    codes = torch.randn(2, 32, generator=g)
    code = torch.randn(TINY_MODEL.code_dim, generator=g)
    # The driving target: the source's own rig posed by random poses.
    from zptlib.core.pose import pose_character

    poses = np.random.default_rng(0).normal(0.0, 0.2, (2, 21, 3)).astype(np.float32)
    posed = pose_character(src, poses).vertices.numpy()
    driving = DrivingPair(src.vertices, posed, torch.zeros(TINY_MODEL.code_dim))
    labels = src.skeleton.part_labels_from_weights(ch.weights)
    return model, ch, code, codes, labels, driving


def test_ttt_lowers_its_loss_and_never_touches_the_checkpoint(setup):
    model, ch, code, codes, labels, driving = setup
    before = {k: v.clone() for k, v in model.state_dict().items()}
    cfg = TTTConfig(
        iterations=15, lr=5e-3, volume_pairs=256, surface_points=1024, edges=512, driving_points=256
    )
    res = adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=cfg)
    for k, v in model.state_dict().items():
        assert torch.equal(v, before[k]), f"{k} changed"
    h = res.history
    assert len(h["total"]) == 15 and all(np.isfinite(h[k]).all() for k in h)
    assert np.mean(h["total"][-3:]) < np.mean(h["total"][:3])
    # The adapted module deforms the mesh differently, and reproducibly for the same seed.
    fitted = FittedCharacter(ch.vertices, ch.faces, code, labels)
    a = deform(res.model, fitted, codes)
    b = deform(adapt(model, fitted, codes, driving, config=cfg).model, fitted, codes)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - deform(model, fitted, codes)).max() > 1e-4


def test_without_volume_the_volume_term_is_off(setup):
    model, ch, code, codes, labels, driving = setup
    cfg = TTTConfig(iterations=3, use_volume=False, surface_points=512, edges=256, driving_points=128)
    res = adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=cfg)
    assert np.isnan(res.history["volume"]).all() and np.isfinite(res.history["edge"]).all()
    with pytest.raises(ValueError, match="poses"):
        bad = DrivingPair(driving.rest, driving.posed[:1], driving.code)
        adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, bad, config=cfg)
    with pytest.raises(ValueError, match="parts must have shape"):
        adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels[:-1]), codes, driving, config=cfg)
    with pytest.raises(ValueError, match="needs the character's parts"):
        adapt(model, FittedCharacter(ch.vertices, ch.faces, code), codes, driving, config=cfg)
    with pytest.raises(ValueError, match="needs the character's faces"):
        adapt(model, FittedCharacter(ch.vertices, None, code, labels), codes, driving, config=cfg)
    with pytest.raises(ValueError):
        TTTConfig(iterations=-1)
    assert meshlib.height(ch.vertices) > 0


def _small(**kw):
    base = dict(iterations=4, volume_pairs=128, surface_points=512, edges=256, driving_points=128)
    return TTTConfig(**{**base, **kw})


def test_tuned_parameters_are_what_each_mode_says(setup):
    model = setup[0]
    names = {id(p): n for n, p in model.named_parameters()}
    tr = {names[id(p)].split(".")[0] for p in tuned_parameters(model, "transforms")}
    assert tr == {"transform_net", "pivot"}
    pose = {names[id(p)] for p in tuned_parameters(model, "pose")}
    assert not any(n.startswith(("assign", "residual.point", "pose_prior")) for n in pose)
    assert any(n.startswith("residual.rest") for n in pose) and any(
        n.startswith("residual.pair") for n in pose
    )
    assert len(tuned_parameters(model, "all")) == len(model.trainable_parameters())
    with pytest.raises(ValueError, match="tune"):
        TTTConfig(tune="heads")


@pytest.mark.parametrize("tune", ["transforms", "pose"])
def test_frozen_modes_change_only_their_parameters(setup, tune):
    model, ch, code, codes, labels, driving = setup
    res = adapt(
        model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=_small(tune=tune)
    )
    tuned = {n for n, p in model.named_parameters() if any(p is q for q in tuned_parameters(model, tune))}
    after = dict(res.model.named_parameters())
    changed = {n for n, p in model.named_parameters() if not torch.equal(p, after[n])}
    assert changed and changed <= tuned
    # The copy is trainable again as a whole, like the checkpoint's module.
    assert len(res.model.trainable_parameters()) == len(model.trainable_parameters())


def test_first_step_loss_is_the_same_in_every_mode_and_matches_a_plain_forward(setup):
    """Step 0 sees the same samples and the same weights in every mode: the cached point terms of
    the frozen modes must give the loss the full recomputation gives; and with only L_dr on every
    source vertex the loss is a plain forward of M (the slow reference)."""
    model, ch, code, codes, labels, driving = setup
    first = [adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=_small(tune=t, iterations=1))
             .history["total"][0] for t in ("all", "pose", "transforms")]  # fmt: skip
    np.testing.assert_allclose(first, first[0], rtol=1e-5)
    n_src = len(driving.rest)
    cfg = _small(iterations=1, w_volume=0.0, w_edge=0.0, driving_points=n_src)
    got = adapt(
        model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=cfg
    ).history["driving"][0]
    from zptlib.models.shape import normalize_points

    hs = meshlib.height(driving.rest)
    x = normalize_points(torch.as_tensor(driving.rest, dtype=torch.float32), hs)[None].expand(2, -1, -1)
    with torch.no_grad():
        d = model(x, driving.code.reshape(1, -1).expand(2, -1), codes)
    want = ((d - torch.as_tensor((driving.posed - driving.rest[None]) / hs)) ** 2).sum(-1).mean()
    assert got == pytest.approx(float(want), rel=1e-5)


def test_a_prepared_setup_gives_the_same_result_and_is_checked(setup):
    model, ch, code, codes, labels, driving = setup
    cfg = _small(tune="pose")
    st = prepare(model, FittedCharacter(ch.vertices, ch.faces, code, labels), driving, config=cfg)
    assert st.surface_samples == 512 and len(st.character.x) == 512 + len(ch.vertices)
    a = adapt(
        model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=cfg, setup=st
    )
    b = adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=cfg)
    assert a.history == b.history
    fitted = FittedCharacter(ch.vertices, ch.faces, code, labels)
    np.testing.assert_array_equal(deform(a.model, fitted, codes), deform(b.model, fitted, codes))
    with pytest.raises(ValueError, match="another model or config"):
        adapt(
            model,
            FittedCharacter(ch.vertices, ch.faces, code, labels),
            codes,
            driving,
            config=_small(tune="all"),
            setup=st,
        )


def test_batched_mode_and_zero_iterations(setup):
    model, ch, code, codes, labels, driving = setup
    res = adapt(
        model,
        FittedCharacter(ch.vertices, ch.faces, code, labels),
        codes,
        driving,
        config=_small(iterations=0),
    )
    fitted = FittedCharacter(ch.vertices, ch.faces, code, labels)
    np.testing.assert_array_equal(deform(res.model, fitted, codes), deform(model, fitted, codes))
    # One pose alone against the same pose inside a batch of two: both adapt, and differently
    # (the batch averages its poses' losses).
    one = DrivingPair(driving.rest, driving.posed[:1], driving.code)
    r1 = adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes[:1], one, config=_small())
    r2 = adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=_small())
    assert np.mean(r1.history["total"][-2:]) < r1.history["total"][0]
    d1, d2 = deform(r1.model, fitted, codes[0]), deform(r2.model, fitted, codes[0])
    assert np.abs(d1 - d2).max() > 1e-6


def test_pose_codes_are_kept_when_off_and_fitted_by_the_driving_term_alone(setup):
    model, ch, code, codes, labels, driving = setup
    res = adapt(
        model,
        FittedCharacter(ch.vertices, ch.faces, code, labels),
        codes,
        driving,
        config=_small(pose_code_lr=0.0),
    )
    torch.testing.assert_close(res.pose_codes, codes, rtol=0, atol=0)  # off (the paper): the given codes
    on = adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=_small())
    assert (on.pose_codes - codes).abs().max() > 1e-4  # on by default
    # Codes only (no weight moves): the driving loss falls, the module is the checkpoint's, and
    # the codes moved; the character's terms do not reach them (their gradient is cut).
    cfg = _small(lr=0.0, pose_code_lr=5e-2, iterations=12, w_volume=0.0, w_edge=0.0)
    r = adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=cfg)
    assert r.history["driving"][-1] < r.history["driving"][0]
    for (k, a), b in zip(model.state_dict().items(), r.model.state_dict().values()):
        assert torch.equal(a, b), f"{k} changed at lr 0"
    assert (r.pose_codes - codes).abs().max() > 1e-3
    assert r.pose_codes.shape == codes.shape and not r.pose_codes.requires_grad
    only_char = _small(lr=0.0, pose_code_lr=5e-2, iterations=5, w_driving=0.0)
    r = adapt(model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=only_char)
    torch.testing.assert_close(r.pose_codes, codes, rtol=0, atol=0)
    with pytest.raises(ValueError, match="pose_code_lr"):
        TTTConfig(pose_code_lr=-1.0)


def test_ttt_of_a_kinematic_module_keeps_its_joints_and_tunes_its_weights(setup):
    from dataclasses import replace

    from zptlib.models.joints import point_masses
    from zptlib.core.skeleton import HUMAN
    from zptlib.fitting.ttt import prepare

    _, ch, code, codes, labels, driving = setup
    torch.manual_seed(0)
    cfg = replace(TINY_MODEL, kinematic=True, num_parts=HUMAN.num_joints, residual=False)
    model = PoseDeformation(cfg, tiny_prior())
    with torch.no_grad():
        for p in model.trainable_parameters():
            p.add_(0.05 * torch.randn(p.shape))
        model.joint_regressor[-1] = torch.linspace(-0.3, 0.3, 3 * HUMAN.num_joints, dtype=torch.float64)
    for tune in ("transforms", "pose"):
        with pytest.raises(ValueError, match="nothing to tune"):
            tuned_parameters(model, tune)
    conf = _small()
    s = prepare(model, FittedCharacter(ch.vertices, ch.faces, code, labels), driving, config=conf)
    x = s.character.x[s.surface_samples :]
    assert torch.allclose(
        s.character.joints, model.estimate_joints(x, point_masses(ch.vertices, ch.faces), code)
    )
    before = {k: v.clone() for k, v in model.state_dict().items()}
    res = adapt(
        model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes, driving, config=conf, setup=s
    )
    assert np.isfinite(res.history["total"]).all() and min(res.history["total"]) <= res.history["total"][0]
    assert all(torch.equal(v, before[k]) for k, v in model.state_dict().items())
    assert not torch.equal(res.model.assign.point.weight, model.assign.point.weight)
    out = deform(res.model, FittedCharacter(ch.vertices, ch.faces, code, labels), res.pose_codes)
    assert out.shape == (2, *ch.vertices.shape) and np.isfinite(out).all()
    # The source's own rotations: the codes are no longer tuned (they would move nothing), and
    # the decoded rotations given as poses are the codes' own run.
    with torch.no_grad():
        decoded = lbs.matrix_to_axis_angle(model.pose_prior.decode_rotmats(codes)).numpy()
    given = adapt(
        model,
        FittedCharacter(ch.vertices, ch.faces, code, labels),
        codes,
        driving,
        config=conf,
        setup=s,
        poses=decoded,
    )
    torch.testing.assert_close(given.pose_codes, codes, rtol=0, atol=0)
    fixed = adapt(
        model,
        FittedCharacter(ch.vertices, ch.faces, code, labels),
        codes,
        driving,
        config=replace(conf, pose_code_lr=0.0),
    )
    assert given.history["total"] == pytest.approx(fixed.history["total"], rel=1e-4)


def test_pose_with_ttt_is_the_batched_loop_of_adapt_then_deform(setup):
    """The one TTT-then-deform helper against the loop written out (a run per batch of poses from the
    checkpoint, each run's module deforming its poses), without TTT against deform itself, and the
    output mesh (a full mesh beside the sampled copy) deformed instead of the sampled one."""
    from zptlib.fitting.ttt import PoseBatching, pose_with_ttt

    model, ch, code, codes, labels, driving = setup
    fitted = FittedCharacter(ch.vertices, ch.faces, code, labels, height=float(ch.height))
    cfg = _small()
    got = pose_with_ttt(model, fitted, codes, driving, config=cfg, batching=PoseBatching(batch=1))
    ref = []
    for i in range(len(codes)):
        one = DrivingPair(driving.rest, driving.posed[i : i + 1], driving.code)
        run = adapt(
            model, FittedCharacter(ch.vertices, ch.faces, code, labels), codes[i : i + 1], one, config=cfg
        )
        ref.append(deform(run.model, fitted, run.pose_codes))
    np.testing.assert_allclose(got.vertices, np.concatenate(ref), atol=1e-6)
    assert len(got.histories) == 2 and got.ttt_seconds > 0
    # Without TTT: the module as it is.
    plain = pose_with_ttt(model, fitted, codes, None, config=None)
    np.testing.assert_allclose(plain.vertices, deform(model, fitted, codes), atol=1e-6)
    assert plain.histories == []
    # The output mesh: every vertex shifted, deformed by the same module (the offsets follow the points).
    shifted = ch.vertices + np.array([0.0, 0.0, 0.01], dtype=np.float32)
    out = FittedCharacter(ch.vertices, ch.faces, code, labels, height=float(ch.height),
                          output=(shifted, ch.faces, labels))  # fmt: skip
    moved = pose_with_ttt(model, out, codes, None, config=None).vertices
    shifted_fit = FittedCharacter(shifted, ch.faces, code, labels, height=float(ch.height))
    np.testing.assert_allclose(moved, deform(model, shifted_fit, codes), atol=1e-6)
    with pytest.raises(ValueError, match="driving"):
        pose_with_ttt(model, fitted, codes, None, config=cfg)


def test_ttt_takes_torch_adams_steps_bit_for_bit(setup, monkeypatch):
    # zptlib.fitting.adam replaces torch.optim.Adam only to skip its step wrapper's import: the same
    # module comes out, with the pose codes tuned too (a second parameter group).
    import zptlib.fitting.ttt as ttt_module

    model, ch, code, codes, labels, driving = setup
    cfg = TTTConfig(iterations=6, lr=5e-3, volume_pairs=128, surface_points=512, edges=256, driving_points=128,
                    pose_code_lr=1e-2)  # fmt: skip
    fitted = FittedCharacter(ch.vertices, ch.faces, code, labels)
    ours = adapt(model, fitted, codes, driving, config=cfg)
    monkeypatch.setattr(ttt_module, "Adam", lambda groups: torch.optim.Adam(groups, foreach=True))
    theirs = adapt(model, fitted, codes, driving, config=cfg)
    for (k, a), b in zip(ours.model.state_dict().items(), theirs.model.state_dict().values()):
        assert torch.equal(a, b), k
    assert torch.equal(ours.pose_codes, theirs.pose_codes) and ours.history == theirs.history
