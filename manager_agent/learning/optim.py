"""Gradient steps for the SAC update: torch's optimizer calls, bit for bit, with less Python.

The SAC nets are tiny (hidden 64, batch 64), so an update is mostly the fixed cost of each
torch call; the generic optimizer and clipping paths (hooks, profiling, dynamo guards,
grouping by device and type) cost as much as the arithmetic. Each function here runs the
kernels its torch counterpart ends in, with the same arguments, so a training gives the same
bytes (tests/manager/test_manager_sac_losses.py checks each against torch's own; the
benchmark ``hybrid-bench sac_training --against TREE`` checks a whole training).
"""

from __future__ import annotations

import torch


def gradient_step(
    opt: torch.optim.Optimizer, loss: torch.Tensor, params: list[torch.Tensor], clip: float
) -> None:
    """One step of ``opt`` on ``loss``: the gradients of ``params`` (the optimizer's) set
    afresh, clipped to the norm ``clip`` (0: not clipped), then the Adam step."""
    for p in params:  # opt.zero_grad(set_to_none=True), without its per-call overhead
        p.grad = None
    loss.backward()
    if clip > 0:
        clip_grad_norm(params, clip)
    adam_step(opt)


@torch.no_grad()
def adam_step(opt: torch.optim.Optimizer) -> None:
    """``opt.step()`` of these fused Adams, bit for bit: the two kernels it ends in (every
    state's step += 1, then the fused update), without the Python around them (hooks,
    profiling, dynamo guards, grouping, lazy state): ~0.4 ms per call, 3 calls an update.
    The first step (which creates the state) and any other kind of Adam are opt.step()."""
    (group,) = opt.param_groups
    params = [p for p in group["params"] if p.grad is not None]
    states = [opt.state.get(p) for p in params]
    plain = not (group["amsgrad"] or group["maximize"] or group["decoupled_weight_decay"])
    if not (params and all(states) and group["fused"] and plain and not group["capturable"]):
        opt.step()
        return
    steps = [st["step"] for st in states]
    torch._foreach_add_(steps, 1)
    beta1, beta2 = group["betas"]
    torch._fused_adam_(
        params,
        [p.grad for p in params],
        [st["exp_avg"] for st in states],
        [st["exp_avg_sq"] for st in states],
        [],
        steps,
        amsgrad=False,
        lr=group["lr"],
        beta1=beta1,
        beta2=beta2,
        weight_decay=group["weight_decay"],
        eps=group["eps"],
        maximize=False,
        grad_scale=None,
        found_inf=None,
    )


@torch.no_grad()
def clip_grad_norm(params: list[torch.Tensor], max_norm: float) -> None:
    """``nn.utils.clip_grad_norm_(params, max_norm)`` bit for bit (the same norm of the
    per-tensor norms, the same factor min(max_norm / (norm + 1e-6), 1)), without its
    multiplication by exactly 1 when the norm is within ``max_norm`` (most steps) and
    without its generic grouping by device and type (all here are CPU float32)."""
    grads = [p.grad for p in params if p.grad is not None]
    total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
    factor = torch.clamp(max_norm / (total + 1e-6), max=1.0)
    if factor.item() != 1.0:  # NaN too: then, as in torch, every gradient becomes NaN
        torch._foreach_mul_(grads, factor)
