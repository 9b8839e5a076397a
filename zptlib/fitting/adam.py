"""Adam for the per-call optimisations of the pipeline, without ``torch.optim``'s step wrapper.

``torch.optim.Optimizer.step`` runs ``import torch._dynamo`` inside its wrapper on the first step of a
process, 1.8 s on this machine (``python -X importtime -m zptlib transfer ...``), which a warm
``zpt transfer`` pays for its test-time training alone (issue (P)). :class:`Adam` is the same update,
operation by operation, as ``torch.optim.Adam`` with ``amsgrad``, ``weight_decay`` and ``maximize`` off
(Kingma & Ba, Alg. 1, in PyTorch's order)::

    m <- lerp(m, g, 1 - b1)            v <- b2 v + (1 - b2) g^2
    p <- p - lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)

so its iterates are bit for bit ``torch.optim.Adam``'s on the CPU (``tests/test_adam.py`` checks it
against both of its implementations, ``foreach`` on and off).
"""

from __future__ import annotations

import torch

__all__ = ["Adam"]


class Adam:
    """``torch.optim.Adam(groups)`` (``amsgrad``, ``weight_decay``, ``maximize`` off) for CPU tensors.

    Parameters
    ----------
    groups : parameter groups, ``[{"params": [tensor, ...], "lr": float}, ...]`` (``lr`` default ``1e-3``).
    betas, eps : as ``torch.optim.Adam``'s.

    A parameter without a gradient at a step is skipped, as ``torch.optim.Adam`` skips it; its moments
    start at the first step that has one.
    """

    def __init__(self, groups, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        self.param_groups = [{"params": list(g["params"]), "lr": float(g.get("lr", 1e-3))} for g in groups]
        if not all(isinstance(p, torch.Tensor) for g in self.param_groups for p in g["params"]):
            raise TypeError("every parameter must be a tensor")
        self.betas, self.eps = (float(betas[0]), float(betas[1])), float(eps)
        self.state: dict[int, dict] = {}

    def zero_grad(self, set_to_none: bool = True) -> None:
        for g in self.param_groups:
            for p in g["params"]:
                if p.grad is None:
                    continue
                if set_to_none:
                    p.grad = None
                else:
                    p.grad.detach_().zero_()

    @torch.no_grad()
    def step(self) -> None:
        b1, b2 = self.betas
        for g in self.param_groups:
            lr = g["lr"]
            for p in g["params"]:
                if p.grad is None:
                    continue
                st = self.state.get(id(p))
                if st is None:
                    st = self.state[id(p)] = {
                        "step": 0,
                        "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                        "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                    }
                st["step"] += 1
                t, grad, m, v = st["step"], p.grad, st["exp_avg"], st["exp_avg_sq"]
                m.lerp_(grad, 1 - b1)
                v.mul_(b2).addcmul_(grad, grad, value=1 - b2)
                step_size = (lr / (1 - b1**t)) * -1
                denom = v.sqrt().div_((1 - b2**t) ** 0.5).add_(self.eps)
                p.addcdiv_(m, denom, value=step_size)
