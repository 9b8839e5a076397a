"""zptlib.fitting.adam against torch.optim.Adam: the same iterates, bit for bit, on the CPU."""

from __future__ import annotations

import pytest
import torch

from zptlib.fitting.adam import Adam


def _problem(seed: int):
    g = torch.Generator().manual_seed(seed)
    a = torch.randn(7, 5, generator=g).requires_grad_(True)
    b = torch.randn(3, generator=g).requires_grad_(True)
    c = torch.randn(4, 2, generator=g).requires_grad_(True)  # in no loss at first: no gradient
    target = torch.randn(7, 5, generator=g)
    return [a, b, c], target


def _loss(params, target, k: int):
    a, b, c = params
    loss = ((a * b.sum() - target) ** 2).mean() + (a.tanh() * 0.3).sum() * b[0]
    if k >= 3:  # c joins the loss later: its moments start then
        loss = loss + (c**3).sum()
    return loss


def _run(make_opt, seed: int = 0, steps: int = 25):
    params, target = _problem(seed)
    opt = make_opt([{"params": params[:2], "lr": 3e-2}, {"params": params[2:], "lr": 1e-2}])
    for k in range(steps):
        opt.zero_grad(set_to_none=True)
        _loss(params, target, k).backward()
        opt.step()
    return [p.detach().clone() for p in params]


@pytest.mark.parametrize("foreach", [True, False])
def test_the_iterates_are_torch_adams_bit_for_bit(foreach):
    ours = _run(Adam)
    theirs = _run(lambda groups: torch.optim.Adam(groups, foreach=foreach))
    for a, b in zip(ours, theirs):
        assert torch.equal(a, b)


def test_a_parameter_without_a_gradient_is_left_alone():
    p = torch.ones(3, requires_grad=True)
    q = torch.ones(2, requires_grad=True)
    opt = Adam([{"params": [p, q], "lr": 0.1}])
    (p**2).sum().backward()
    opt.step()
    assert torch.equal(q.detach(), torch.ones(2)) and not torch.equal(p.detach(), torch.ones(3))
    opt.zero_grad()
    assert p.grad is None
    with pytest.raises(TypeError, match="tensor"):
        Adam([{"params": [1.0]}])
