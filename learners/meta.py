"""Functional inner steps and second- / first-order meta-gradients for any ``loss(params, batch)``.

DeMP (paper, "Episode-Level Adaptation" and "Meta-Level Update"):

* episode level: ``θ(k+1) = θ(k) − α ∇_θ L(k)(θ(k))`` (plain gradient descent, the paper's equation),
  computed functionally with ``create_graph=True``, so θ(k+1) is a differentiable function of θ(0);
* meta level: ``θ(0) ← θ(0) − β ∇_{θ(0)} L(M)(θ(M)(θ(0)))``, the gradient flowing back through all
  M episode-level updates (second order: it contains the Hessian-vector products of the L(k)).

The first-order variant detaches every inner gradient, so ``∂θ(M)/∂θ(0) = I`` and the meta-gradient
is ``∇L(M)`` evaluated at θ(M) (the Hessian terms dropped).

The inner steps are taken by a *functional optimiser* (:class:`FunctionalSGD`, the paper's plain step,
or :class:`FunctionalAdam`), whose state is a dict of tensors passed along with the parameters: with
``first_order=False`` an Adam step is differentiable too (its moment estimates depend on θ(0) through
the gradients), so one :func:`meta_gradient` serves both inner optimisers.  The same optimisers take
the naive adapter's episode-level steps (detached), so there is one implementation of an actor step.

``params`` are dicts ``name -> Tensor`` as for ``torch.func.functional_call``; no parameter is
updated in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import torch

from .sac import check_finite

__all__ = ["FunctionalSGD", "FunctionalAdam", "make_optimizer", "OPTIMIZERS", "inner_step", "adapt", "adapt_sequence",
           "meta_objective", "meta_gradient", "MetaGradient", "meta_gradient_report", "flatten", "alignment", "leaf_copy",
           "detach_state"]

Params = dict[str, torch.Tensor]
LossFn = Callable[[Params, object], torch.Tensor]
OptState = dict[str, object]

#: Names of the functional optimisers (``LearnerConfig.actor_optimizer``).
OPTIMIZERS = ("sgd", "adam")


def leaf_copy(params: Params, requires_grad: bool = True) -> Params:
    """Detached copies of ``params`` as new leaf tensors (θ(0) of a block)."""
    return {k: v.detach().clone().requires_grad_(requires_grad) for k, v in params.items()}


@dataclass(frozen=True)
class FunctionalSGD:
    """Plain gradient descent ``θ' = θ − lr g`` (the paper's episode-level equation); no state."""

    lr: float

    def init(self, params: Params) -> OptState:
        return {}

    def step(self, params: Params, grads: dict[str, torch.Tensor | None], state: OptState) -> tuple[Params, OptState]:
        return {k: (v if grads[k] is None else v - self.lr * grads[k]) for k, v in params.items()}, state


@dataclass(frozen=True)
class FunctionalAdam:
    """Adam (Kingma & Ba 2015) as a pure function of ``(params, grads, state)``.

    ``m ← β₁ m + (1 − β₁) g``, ``v ← β₂ v + (1 − β₂) g²``, ``θ' = θ − lr m̂ / (√(v̂ + δ) + ε)`` with the
    bias corrections ``m̂ = m / (1 − β₁ᵗ)``, ``v̂ = v / (1 − β₂ᵗ)``.  The one departure from
    ``torch.optim.Adam`` is ``δ = 1e-30`` under the root: it keeps the step differentiable where
    ``v̂ = 0`` (a parameter whose gradient is exactly 0; the derivative of √ is infinite there) and
    changes the step by less than 1e-15 relative elsewhere.  With detached gradients the steps equal
    ``torch.optim.Adam``'s (a test checks it); with ``create_graph=True`` gradients they are
    differentiable, so a meta-gradient can flow through an Adam inner loop.
    """

    lr: float
    betas: tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    delta: float = 1e-30

    def init(self, params: Params) -> OptState:
        return {"t": 0, "m": {k: torch.zeros_like(v.detach()) for k, v in params.items()},
                "v": {k: torch.zeros_like(v.detach()) for k, v in params.items()}}

    def step(self, params: Params, grads: dict[str, torch.Tensor | None], state: OptState) -> tuple[Params, OptState]:
        if not any(g is not None and g.requires_grad for g in grads.values()):
            return self._step_detached(params, grads, state)
        b1, b2 = self.betas
        t = int(state["t"]) + 1
        c1, c2 = 1.0 - b1 ** t, 1.0 - b2 ** t
        out, m_new, v_new = {}, {}, {}
        for k, p in params.items():
            g = grads[k]
            m, v = state["m"][k], state["v"][k]
            if g is None:
                out[k], m_new[k], v_new[k] = p, m, v
                continue
            m = b1 * m + (1.0 - b1) * g
            v = b2 * v + (1.0 - b2) * g * g
            out[k] = p - self.lr * (m / c1) / (torch.sqrt(v / c2 + self.delta) + self.eps)
            m_new[k], v_new[k] = m, v
        return out, {"t": t, "m": m_new, "v": v_new}

    def _step_detached(self, params: Params, grads: dict, state: OptState) -> tuple[Params, OptState]:
        """The same step without a graph (constant gradients: the naive adapter's and the walks' steps),
        in a few fused ``torch._foreach`` kernels.  The result is ``θ − Δ`` with ``Δ`` constant, so θ' still
        depends on θ through the identity (a first-order meta-gradient flows through it)."""
        b1, b2 = self.betas
        t = int(state["t"]) + 1
        c1, c2 = 1.0 - b1 ** t, 1.0 - b2 ** t
        keys = [k for k in params if grads[k] is not None]
        with torch.no_grad():
            m = [state["m"][k].clone() for k in keys]
            v = [state["v"][k].clone() for k in keys]
            g = [grads[k] for k in keys]
            torch._foreach_mul_(m, b1)
            torch._foreach_add_(m, g, alpha=1.0 - b1)
            torch._foreach_mul_(v, b2)
            torch._foreach_addcmul_(v, g, g, value=1.0 - b2)
            denom = torch._foreach_div(v, c2)
            torch._foreach_add_(denom, self.delta)
            torch._foreach_sqrt_(denom)
            torch._foreach_add_(denom, self.eps)
            delta = torch._foreach_div(m, denom)
            torch._foreach_mul_(delta, self.lr / c1)
        out = dict(params)
        m_new, v_new = dict(state["m"]), dict(state["v"])
        for i, k in enumerate(keys):
            out[k] = params[k] - delta[i]
            m_new[k], v_new[k] = m[i], v[i]
        return out, {"t": t, "m": m_new, "v": v_new}


def make_optimizer(name: str, lr: float):
    """The functional optimiser ``name`` (:data:`OPTIMIZERS`) with learning rate ``lr``."""
    if name == "sgd":
        return FunctionalSGD(float(lr))
    if name == "adam":
        return FunctionalAdam(float(lr))
    raise ValueError(f"unknown optimiser {name!r}; use one of {', '.join(OPTIMIZERS)}")


def detach_state(state: OptState) -> OptState:
    """An optimiser state with every tensor detached (cut from any meta-graph)."""
    return {k: ({n: t.detach() for n, t in v.items()} if isinstance(v, dict) else v) for k, v in state.items()}


def _grads(params: Params, loss_fn: LossFn, batch, first_order: bool, what: str):
    names = list(params)
    loss = check_finite(loss_fn(params, batch), what)
    gs = torch.autograd.grad(loss, [params[k] for k in names], create_graph=not first_order, allow_unused=True)
    return {k: (None if g is None else (g.detach() if first_order else g)) for k, g in zip(names, gs)}, loss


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
    grads, _ = _grads(params, loss_fn, batch, first_order, "episode-level actor loss")
    return FunctionalSGD(lr).step(params, grads, {})[0]


def adapt_sequence(params: Params, loss_fn: LossFn, batches: Sequence, optimizer, state: OptState | None = None,
                   first_order: bool = False) -> tuple[Params, OptState, list[float]]:
    """One functional ``optimizer`` step per batch of ``batches``, in order.

    Parameters
    ----------
    params : dict of Tensor
    loss_fn : callable ``loss(params, batch) -> scalar``
    batches : sequence
        The data of each step (e.g. the same episode batch repeated, or fresh replay batches).
    optimizer : FunctionalSGD or FunctionalAdam
    state : dict, optional
        The optimiser's state (default: a fresh ``optimizer.init(params)``).
    first_order : bool
        Detach every gradient (no second-order graph).

    Returns
    -------
    (params, state, losses)
        The adapted parameters, the optimiser state after the last step, and the loss before each step.
    """
    state = optimizer.init(params) if state is None else state
    losses = []
    for b in batches:
        grads, loss = _grads(params, loss_fn, b, first_order, "episode-level actor loss")
        params, state = optimizer.step(params, grads, state)
        losses.append(float(loss.detach()))
    return params, state, losses


def adapt(params: Params, loss_fn: LossFn, batch, lr: float, steps: int = 1, first_order: bool = False) -> Params:
    """``steps`` plain :func:`inner_step` s on one batch (one episode-level adaptation of the paper)."""
    for _ in range(int(steps)):
        params = inner_step(params, loss_fn, batch, lr, first_order)
    return params


def _chain(batches: Sequence, steps: int) -> list:
    return [b for b in batches for _ in range(int(steps))]


def meta_objective(theta0: Params, loss_fn: LossFn, batches: Sequence, meta_batch, lr: float = 0.0, steps: int = 1,
                   first_order: bool = False, optimizer=None) -> tuple[torch.Tensor, Params]:
    """``L(M)(θ(M)(θ(0)))``: adapt θ(0) ``steps`` times on each batch of ``batches`` in turn (episode k's
    data), with ``optimizer`` (default plain SGD at ``lr``) from a fresh state, then the loss on
    ``meta_batch`` at θ(M).  Returns ``(loss, θ(M))``."""
    opt = FunctionalSGD(lr) if optimizer is None else optimizer
    p, _, _ = adapt_sequence(theta0, loss_fn, _chain(batches, steps), opt, None, first_order)
    return check_finite(loss_fn(p, meta_batch), "meta-level actor loss"), p


def meta_gradient(theta0: Params, loss_fn: LossFn, batches: Sequence, meta_batch, lr: float = 0.0, steps: int = 1,
                  first_order: bool = False, optimizer=None) -> Params:
    """``∇_{θ(0)} L(M)(θ(M)(θ(0)))`` (second order), or its first-order approximation.

    ``theta0`` must be leaf tensors with ``requires_grad=True`` (:func:`leaf_copy`).  The inner
    optimiser is plain SGD at ``lr`` unless ``optimizer`` is given (e.g. :class:`FunctionalAdam`).
    """
    return meta_gradient_report(theta0, loss_fn, batches, meta_batch, lr, steps, first_order, optimizer).grad


@dataclass
class MetaGradient:
    """A meta-gradient and what was measured with it.

    Attributes
    ----------
    grad : dict of Tensor
        ``∇_{θ(0)} L(M)`` (second order, or first order when asked).
    loss : float
        ``L(M)(θ(M))``.
    theta_m : dict of Tensor
        θ(M), detached.
    first_order_grad : dict of Tensor or None
        ``∇L(M)`` at θ(M) (the first-order meta-gradient), measured beside a second-order one.
    """

    grad: Params
    loss: float
    theta_m: Params
    first_order_grad: Params | None = None

    @property
    def norm(self) -> float:
        return float(flatten(self.grad).norm())


def meta_gradient_report(theta0: Params, loss_fn: LossFn, batches: Sequence, meta_batch, lr: float = 0.0,
                         steps: int = 1, first_order: bool = False, optimizer=None,
                         with_first_order: bool = False) -> MetaGradient:
    """:func:`meta_gradient` with the meta-loss, θ(M) and (``with_first_order``, second order only)
    the first-order meta-gradient ``∇L(M)(θ(M))`` from the same backward pass.

    Raises
    ------
    TrainingError
        A NaN or infinite loss or meta-gradient.
    """
    loss, theta_m = meta_objective(theta0, loss_fn, batches, meta_batch, lr, steps, first_order, optimizer)
    names = list(theta0)
    both = with_first_order and not first_order
    inputs = [theta0[k] for k in names] + ([theta_m[k] for k in names] if both else [])
    grads = torch.autograd.grad(loss, inputs, allow_unused=True)
    g0 = {k: (torch.zeros_like(theta0[k]) if g is None else g) for k, g in zip(names, grads[:len(names)])}
    for g in g0.values():
        check_finite(g, "meta-gradient")
    fo = None
    if both:
        fo = {k: (torch.zeros_like(theta0[k]) if g is None else g) for k, g in zip(names, grads[len(names):])}
    return MetaGradient(g0, float(loss.detach()), {k: v.detach() for k, v in theta_m.items()}, fo)


def flatten(params: Params) -> torch.Tensor:
    """All tensors of ``params`` as one 1-D vector (in dict order)."""
    return torch.cat([v.reshape(-1) for v in params.values()])


def alignment(a: Params, b: Params) -> tuple[float, float]:
    """``(cos(a, b), ‖a‖ / ‖b‖)`` of two gradients (NaN when a norm is 0)."""
    va, vb = flatten(a).detach().double(), flatten(b).detach().double()
    na, nb = float(va.norm()), float(vb.norm())
    if na == 0 or nb == 0 or not (math.isfinite(na) and math.isfinite(nb)):
        return float("nan"), float("nan")
    return float(va @ vb) / (na * nb), na / nb
