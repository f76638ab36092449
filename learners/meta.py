"""Functional inner steps and second- / first-order meta-gradients for any ``loss(params, batch)``.

DeMP (paper, "Episode-Level Adaptation" and "Meta-Level Update"):

* episode level: ``θ(k+1) = θ(k) − α ∇_θ L(k)(θ(k))`` (plain gradient descent), computed
  functionally with ``create_graph=True``, so θ(k+1) is a differentiable function of θ(0);
* meta level: ``θ(0) ← θ(0) − β ∇_{θ(0)} L(M)(θ(M)(θ(0)))``, the gradient flowing back through all
  M episode-level updates (second order: it contains the Hessian-vector products of the L(k)).

The first-order variant detaches every inner gradient, so ``∂θ(M)/∂θ(0) = I`` and the meta-gradient
is ``∇L(M)`` evaluated at θ(M) (the Hessian terms dropped).

``params`` are dicts ``name -> Tensor`` as for ``torch.func.functional_call``; no parameter is
updated in place.
"""

from __future__ import annotations

from typing import Callable, Sequence

import torch

from .sac import check_finite

__all__ = ["inner_step", "adapt", "meta_objective", "meta_gradient", "flatten", "alignment", "leaf_copy"]

Params = dict[str, torch.Tensor]
LossFn = Callable[[Params, object], torch.Tensor]


def leaf_copy(params: Params, requires_grad: bool = True) -> Params:
    """Detached copies of ``params`` as new leaf tensors (θ(0) of a block)."""
    return {k: v.detach().clone().requires_grad_(requires_grad) for k, v in params.items()}


def inner_step(params: Params, loss_fn: LossFn, batch, lr: float, first_order: bool = False) -> Params:
    """``θ' = θ − lr ∇_θ loss(θ, batch)``, functionally.

    With ``first_order=False`` the gradient is taken with ``create_graph=True``: θ' stays a
    differentiable function of whatever θ depends on (second-order meta-gradients).  With
    ``first_order=True`` the gradient is a constant and θ' depends on θ through the identity only.

    Raises
    ------
    TrainingError
        The loss is NaN or infinite.
    """
    names = list(params)
    loss = check_finite(loss_fn(params, batch), "episode-level actor loss")
    grads = torch.autograd.grad(loss, [params[k] for k in names], create_graph=not first_order, allow_unused=True)
    out = {}
    for k, g in zip(names, grads):
        if g is None:
            out[k] = params[k]
            continue
        out[k] = params[k] - lr * (g.detach() if first_order else g)
    return out


def adapt(params: Params, loss_fn: LossFn, batch, lr: float, steps: int = 1, first_order: bool = False) -> Params:
    """``steps`` :func:`inner_step` s on one batch (one episode-level adaptation)."""
    for _ in range(int(steps)):
        params = inner_step(params, loss_fn, batch, lr, first_order)
    return params


def meta_objective(theta0: Params, loss_fn: LossFn, batches: Sequence, meta_batch, lr: float, steps: int = 1,
                   first_order: bool = False) -> tuple[torch.Tensor, Params]:
    """``L(M)(θ(M)(θ(0)))``: adapt θ(0) once per batch in ``batches`` (episode k's data), then the loss
    on ``meta_batch`` at θ(M).  Returns ``(loss, θ(M))``."""
    p = theta0
    for b in batches:
        p = adapt(p, loss_fn, b, lr, steps, first_order)
    return check_finite(loss_fn(p, meta_batch), "meta-level actor loss"), p


def meta_gradient(theta0: Params, loss_fn: LossFn, batches: Sequence, meta_batch, lr: float, steps: int = 1,
                  first_order: bool = False) -> Params:
    """``∇_{θ(0)} L(M)(θ(M)(θ(0)))`` (second order), or its first-order approximation.

    ``theta0`` must be leaf tensors with ``requires_grad=True`` (:func:`leaf_copy`).
    """
    loss, _ = meta_objective(theta0, loss_fn, batches, meta_batch, lr, steps, first_order)
    names = list(theta0)
    grads = torch.autograd.grad(loss, [theta0[k] for k in names], allow_unused=True)
    return {k: (torch.zeros_like(theta0[k]) if g is None else g) for k, g in zip(names, grads)}


def flatten(params: Params) -> torch.Tensor:
    """All tensors of ``params`` as one 1-D vector (in dict order)."""
    return torch.cat([v.reshape(-1) for v in params.values()])


def alignment(a: Params, b: Params) -> tuple[float, float]:
    """``(cos(a, b), ‖a‖ / ‖b‖)`` of two gradients (NaN when a norm is 0)."""
    va, vb = flatten(a).detach().double(), flatten(b).detach().double()
    na, nb = float(va.norm()), float(vb.norm())
    if na == 0 or nb == 0:
        return float("nan"), float("nan")
    return float(va @ vb) / (na * nb), na / nb
