"""Adam and SGD that give ``torch.optim``'s numbers without importing ``torch._dynamo``.

In torch 2.x every ``torch.optim`` optimiser imports ``torch._dynamo`` the first time one is built
(``Optimizer.add_param_group`` and ``load_state_dict`` are decorated with ``torch._disable_dynamo``,
``step`` with ``_use_grad_for_differentiable``), whatever ``foreach`` / ``fused`` say: 1.5 to 5 seconds
of imports before the first gradient step of a process.  A learned observer (and a learner) takes a
few small steps per episode, so that import dominates the start of a run.

:class:`Adam` and :class:`SGD` here run torch's default CPU algorithm, the single-tensor one
(``torch/optim/adam.py`` ``_single_tensor_adam``, ``torch/optim/sgd.py`` ``_single_tensor_sgd``), with the
same tensor operations in the same order, so the parameters after any number of steps are equal bit for
bit to those of ``torch.optim.Adam`` / ``torch.optim.SGD`` given the same gradients (tested for float32
and float64).  Their :meth:`~Adam.state_dict` has torch's format (parameter indices, the same state keys
and the same parameter-group keys), so a state saved by either loads into the other, and it holds only
tensors and plain containers (``torch.load(..., weights_only=True)`` reads it).

Adam is Kingma & Ba, "Adam: A Method for Stochastic Optimization", ICLR 2015 (with torch's
``eps`` outside the square root and its bias corrections); ``amsgrad`` is Reddi, Kale & Kumar, "On the
Convergence of Adam and Beyond", ICLR 2018; ``decoupled_weight_decay`` is AdamW (Loshchilov & Hutter,
"Decoupled Weight Decay Regularization", ICLR 2019).

Not supported (refused with :class:`dpp.errors.TrainingError`, use ``torch.optim`` for them): tensor
learning rates or betas, complex or sparse parameters and gradients, and the ``foreach``, ``fused``,
``capturable`` and ``differentiable`` variants.  On a GPU these classes still run the single-tensor
algorithm (torch's default there is ``foreach``, whose rounding may differ).

Examples
--------
>>> import torch
>>> from observers.optim import Adam
>>> net = torch.nn.Linear(3, 1)
>>> opt = Adam(net.parameters(), lr=1e-2)
>>> loss = net(torch.ones(4, 3)).pow(2).mean()
>>> opt.zero_grad(set_to_none=True); loss.backward(); opt.step()
>>> sorted(opt.state_dict()["state"][0])
['exp_avg', 'exp_avg_sq', 'step']
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterable
from typing import Any

import torch

from dpp.errors import TrainingError

__all__ = ["Adam", "SGD"]

#: Parameter-group keys of torch's optimisers for variants this module does not run; a group (given,
#: or loaded from a state dict) must leave them ``None`` / ``False``.
_UNSUPPORTED_FLAGS = ("foreach", "fused", "capturable", "differentiable")

_SET_MESSAGE = "parameters must be an ordered collection (a list), not a set: the state dict refers to them by position"


def _scalar_dtype() -> torch.dtype:
    """The dtype torch gives Adam's ``step`` counter (float64 only under a float64 default dtype)."""
    return torch.float64 if torch.get_default_dtype() == torch.float64 else torch.float32


def _real(name: str, value: Any, low: float = 0.0, below: float | None = None) -> None:
    """Refuse a hyperparameter that is not a finite real number in ``[low, below)``."""
    if isinstance(value, torch.Tensor):
        raise TrainingError(f"{name} must be a Python number, got a tensor; tensor hyperparameters need torch.optim")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TrainingError(f"{name} must be a finite number, got {value!r}")
    if value < low or (below is not None and value >= below):
        rng = f"[{low:g}, {below:g})" if below is not None else f">= {low:g}"
        raise TrainingError(f"{name} must be {rng}, got {value!r}")


def _flag(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise TrainingError(f"{name} must be True or False, got {value!r}")


class _Optimizer:
    """Parameter groups, ``zero_grad``, ``state_dict`` and ``load_state_dict`` in torch's format."""

    #: Hyperparameters of a group and their defaults, in torch's key order (set by subclasses).
    defaults: dict[str, Any]
    #: Group keys a loaded state dict may lack and their values then (as torch's ``__setstate__``).
    _LEGACY_DEFAULTS: dict[str, Any] = {}

    def __init__(self, params: Iterable[torch.Tensor] | Iterable[dict], defaults: dict[str, Any]) -> None:
        self.defaults = defaults
        self._check_group(defaults)
        #: Per-parameter state, keyed by the parameter tensor (as in torch).
        self.state: dict[torch.Tensor, dict[str, Any]] = {}
        #: Parameter groups: dicts of hyperparameters plus ``"params"`` (a list of tensors).  Changing a
        #: value (``param_groups[0]["lr"] = 1e-4``) takes effect at the next :meth:`step`.
        self.param_groups: list[dict[str, Any]] = []
        if isinstance(params, torch.Tensor):
            raise TrainingError("params must be an iterable of tensors (e.g. net.parameters()), got one tensor")
        if isinstance(params, (set, frozenset)):
            raise TrainingError(_SET_MESSAGE)
        groups = list(params)
        if not groups:
            raise TrainingError("the optimiser got an empty parameter list; pass net.parameters() of a network with parameters")
        if not isinstance(groups[0], dict):
            groups = [{"params": groups}]
        for group in groups:
            self.add_param_group(group)

    # -- groups ----------------------------------------------------------------------------------
    def _check_group(self, group: dict[str, Any]) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def add_param_group(self, param_group: dict[str, Any]) -> None:
        """Add a group of parameters (with its own hyperparameters; missing ones take the defaults).

        Raises
        ------
        TrainingError
            Parameters given as a set (no order), a non-tensor, a non-leaf or non-real tensor, a
            parameter already in another group, or a hyperparameter out of range.
        """
        if not isinstance(param_group, dict):
            raise TrainingError(f"a parameter group must be a dict with a 'params' entry, got {type(param_group).__name__}")
        params = param_group.get("params")
        if isinstance(params, torch.Tensor):
            params = [params]
        elif isinstance(params, (set, frozenset)):
            raise TrainingError(_SET_MESSAGE)
        elif params is None:
            raise TrainingError("a parameter group needs a 'params' entry")
        params = list(params)
        for p in params:
            if not isinstance(p, torch.Tensor):
                raise TrainingError(f"the optimiser can only optimise tensors, got {type(p).__name__}")
            if not p.is_leaf:
                raise TrainingError("cannot optimise a non-leaf tensor (one computed from others); optimise the leaf parameters")
            if not p.is_floating_point() or p.is_complex() or p.is_sparse:
                raise TrainingError(f"only dense real floating-point parameters are supported, got {p.dtype} ({p.layout})")
        if len({id(p) for p in params}) != len(params):
            raise TrainingError("a parameter group lists the same parameter twice")
        group = {**param_group, "params": params}
        for key, default in self.defaults.items():
            group.setdefault(key, default)
        self._check_group(group)
        seen = {id(p) for g in self.param_groups for p in g["params"]}
        if any(id(p) in seen for p in params):
            raise TrainingError("some parameters appear in more than one parameter group")
        self.param_groups.append(group)

    def step(self, closure: Callable[[], torch.Tensor] | None = None) -> torch.Tensor | None:
        """One step on every parameter that has a gradient (under ``torch.no_grad``).

        Parameters
        ----------
        closure : callable, optional
            Re-evaluates the model and returns the loss (called with gradients enabled, first).

        Returns
        -------
        torch.Tensor or None
            The closure's loss, if a closure was given.

        Raises
        ------
        TrainingError
            A gradient the algorithm does not support (e.g. sparse), or for Adam ``amsgrad`` switched on
            after steps without it.
        """
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        with torch.no_grad():
            for group in self.param_groups:
                self._step_group(group)
        return loss

    def _step_group(self, group: dict[str, Any]) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Clear the gradients of every parameter: set them to ``None`` (default) or zero them in place."""
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                if set_to_none:
                    p.grad = None
                else:
                    if p.grad.grad_fn is not None:
                        p.grad.detach_()
                    else:
                        p.grad.requires_grad_(False)
                    p.grad.zero_()

    # -- persistence -----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """The optimiser's state in ``torch.optim``'s format.

        Returns
        -------
        dict
            ``{"state": {index: {name: tensor}}, "param_groups": [{hyperparameters..., "params":
            [indices]}]}``; parameters are numbered in group order from 0.  The state tensors are the
            optimiser's own (not copies), as in torch: save or clone them before stepping again.
        """
        index: dict[int, int] = {}
        groups = []
        for group in self.param_groups:
            packed = {k: v for k, v in group.items() if k != "params"}
            for p in group["params"]:
                index.setdefault(id(p), len(index))
            packed["params"] = [index[id(p)] for p in group["params"]]
            groups.append(packed)
        state = {index[id(p)]: s for p, s in self.state.items()}
        return {"state": state, "param_groups": groups}

    def _check_param_state(self, name: str, param: torch.Tensor, state: dict[str, Any], group: dict[str, Any]) -> None:
        """Refuse a loaded per-parameter state that the next step could not use."""

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Load a state saved by :meth:`state_dict` here or by the matching ``torch.optim`` class.

        Tensors are copied (cast to each parameter's dtype and device); the groups' hyperparameters
        are taken from the state dict, the parameters stay this optimiser's.

        Raises
        ------
        TrainingError
            The dict is not an optimiser state, has another number of groups or of parameters per
            group, refers to unknown parameters, holds tensors of the wrong shape or misses entries, or
            uses a variant this module does not run.
        """
        if not isinstance(state_dict, dict) or not {"state", "param_groups"} <= set(state_dict):
            raise TrainingError("not an optimiser state dict (it needs 'state' and 'param_groups' entries)")
        saved_groups = copy.deepcopy(state_dict["param_groups"])
        saved_state = state_dict["state"]
        if not isinstance(saved_groups, list) or not all(isinstance(g, dict) and "params" in g for g in saved_groups):
            raise TrainingError("the state dict's 'param_groups' must be a list of dicts with 'params'")
        if not isinstance(saved_state, dict):
            raise TrainingError("the state dict's 'state' must be a dict")
        if len(saved_groups) != len(self.param_groups):
            raise TrainingError(
                f"the state dict has {len(saved_groups)} parameter groups, this optimiser {len(self.param_groups)}"
            )
        id_map: dict[Any, tuple[torch.Tensor, dict[str, Any]]] = {}
        new_groups = []
        for i, (group, saved) in enumerate(zip(self.param_groups, saved_groups)):
            if len(saved["params"]) != len(group["params"]):
                raise TrainingError(
                    f"parameter group {i} of the state dict has {len(saved['params'])} parameters, this "
                    f"optimiser's {len(group['params'])}"
                )
            new = {**saved, "params": group["params"]}
            if "param_names" in group and "param_names" not in new:
                new["param_names"] = group["param_names"]
            if isinstance(new.get("betas"), list):
                new["betas"] = tuple(new["betas"])
            for key, value in self._LEGACY_DEFAULTS.items():
                new.setdefault(key, value)  # keys older torch versions did not save (torch fills them alike)
            for key in self.defaults:
                if key not in new:
                    raise TrainingError(f"parameter group {i} of the state dict has no {key!r} (not a {type(self).__name__} state)")
            self._check_group(new)
            new_groups.append(new)
            id_map.update({k: (p, new) for k, p in zip(saved["params"], group["params"])})
        state: dict[torch.Tensor, dict[str, Any]] = {}
        for k, entry in saved_state.items():
            if k not in id_map:
                raise TrainingError(f"the state dict holds state for parameter {k!r}, which none of its groups lists")
            if not isinstance(entry, dict):
                raise TrainingError(f"the state of parameter {k!r} must be a dict, got {type(entry).__name__}")
            param, group = id_map[k]
            cast = {}
            for name, value in entry.items():
                if isinstance(value, torch.Tensor):
                    # the step counter keeps its dtype (as in torch); moments take the parameter's
                    value = value.detach().clone() if name == "step" else value.detach().to(param.device, param.dtype, copy=True)
                cast[name] = value
            self._check_param_state(str(k), param, cast, group)
            state[param] = cast
        self.param_groups = new_groups
        self.state = state

    def __repr__(self) -> str:
        lines = [f"{type(self).__name__} ("]
        for i, group in enumerate(self.param_groups):
            lines.append(f"Parameter Group {i}")
            lines += [f"    {k}: {v}" for k, v in group.items() if k not in ("params", *_UNSUPPORTED_FLAGS)]
        return "\n".join(lines + [")"])


def _check_unsupported(cls: str, group: dict[str, Any]) -> None:
    for key in _UNSUPPORTED_FLAGS:
        if group.get(key):
            raise TrainingError(
                f"{key}={group[key]!r} is not supported by observers.optim.{cls} (it runs torch's single-tensor "
                f"algorithm); use torch.optim.{cls} for that variant"
            )


class Adam(_Optimizer):
    """Adam, bit for bit as ``torch.optim.Adam``'s default CPU (single-tensor) algorithm.

    Per step ``t`` and parameter ``θ`` with gradient ``g`` (``-g`` if ``maximize``)::

        g ← g + λ θ                      (weight_decay λ > 0; AdamW instead: θ ← θ (1 − lr λ))
        m ← m + (1 − β1) (g − m)         (torch's lerp)
        v ← β2 v + (1 − β2) g²
        v̂max ← max(v̂max, v)              (amsgrad; then v̂max replaces v below)
        θ ← θ − lr / (1 − β1ᵗ) · m / (√v / √(1 − β2ᵗ) + ε)

    Parameters
    ----------
    params : iterable of torch.Tensor or of dict
        The parameters (e.g. ``net.parameters()``), or parameter groups (dicts with ``"params"`` and
        any hyperparameters below).
    lr : float, default 1e-3
        Learning rate (≥ 0).
    betas : (float, float), default (0.9, 0.999)
        Decay rates of the first and second moment estimates, each in [0, 1).
    eps : float, default 1e-8
        Added to the denominator (≥ 0).
    weight_decay : float, default 0
        L2 penalty coefficient λ (≥ 0), added to the gradient (or, with ``decoupled_weight_decay``,
        applied to the parameter as in AdamW).
    amsgrad : bool, default False
        Use the running maximum of the second moment (AMSGrad).
    maximize : bool, default False
        Ascend instead of descend.
    decoupled_weight_decay : bool, default False
        AdamW's decoupled weight decay.

    Attributes
    ----------
    param_groups : list of dict
        Hyperparameters and parameters of every group (``lr`` etc. may be changed between steps).
    state : dict
        Per parameter: ``step`` (0-d float tensor), ``exp_avg``, ``exp_avg_sq`` (and
        ``max_exp_avg_sq`` with amsgrad), created at the parameter's first step.

    Raises
    ------
    TrainingError
        A hyperparameter out of range or of the wrong type, unusable parameters (see
        :meth:`add_param_group`), or a variant this class does not run.
    """

    _LEGACY_DEFAULTS = {"amsgrad": False, "maximize": False, "foreach": None, "capturable": False,
                        "differentiable": False, "fused": None, "decoupled_weight_decay": False}

    def __init__(
        self,
        params: Iterable[torch.Tensor] | Iterable[dict],
        lr: float = 1e-3,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
        weight_decay: float = 0,
        amsgrad: bool = False,
        *,
        maximize: bool = False,
        decoupled_weight_decay: bool = False,
    ) -> None:
        if isinstance(betas, list):
            betas = tuple(betas)
        # torch's group keys and order, so that state dicts load both ways; the unsupported variants
        # are stored as torch stores their defaults (None / False)
        defaults = {
            "lr": lr,
            "betas": betas,
            "eps": eps,
            "weight_decay": weight_decay,
            "amsgrad": amsgrad,
            "maximize": maximize,
            "foreach": None,
            "capturable": False,
            "differentiable": False,
            "fused": None,
            "decoupled_weight_decay": decoupled_weight_decay,
        }
        super().__init__(params, defaults)

    def _check_group(self, group: dict[str, Any]) -> None:
        _real("lr", group["lr"])
        betas = group["betas"]
        if not isinstance(betas, tuple) or len(betas) != 2:
            raise TrainingError(f"betas must be a pair (beta1, beta2), got {betas!r}")
        _real("betas[0]", betas[0], 0.0, 1.0)
        _real("betas[1]", betas[1], 0.0, 1.0)
        _real("eps", group["eps"])
        _real("weight_decay", group["weight_decay"])
        for key in ("amsgrad", "maximize", "decoupled_weight_decay"):
            _flag(key, group[key])
        _check_unsupported("Adam", group)

    def _check_param_state(self, name: str, param: torch.Tensor, state: dict[str, Any], group: dict[str, Any]) -> None:
        if not state:
            return  # no step taken yet
        need = ("step", "exp_avg", "exp_avg_sq") + (("max_exp_avg_sq",) if group["amsgrad"] else ())
        for key in need:
            if key not in state:
                raise TrainingError(f"the Adam state of parameter {name} has no {key!r}")
        step = state["step"]
        if isinstance(step, torch.Tensor):
            if step.numel() != 1 or not step.is_floating_point():
                raise TrainingError(f"the Adam step of parameter {name} must be a 0-d float tensor, got {tuple(step.shape)} {step.dtype}")
        else:
            # old torch files stored a number; torch turns it into a tensor the same way
            _real(f"the Adam step of parameter {name}", step)
            state["step"] = torch.tensor(float(step), dtype=_scalar_dtype())
        for key in need[1:]:
            t = state[key]
            if not isinstance(t, torch.Tensor) or t.shape != param.shape:
                got = tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
                raise TrainingError(f"the Adam {key} of parameter {name} has shape {got}, the parameter {tuple(param.shape)}")

    def _step_group(self, group: dict[str, Any]) -> None:
        # torch/optim/adam.py, _single_tensor_adam (capturable=False, differentiable=False): the same
        # operations in the same order, so that every rounding is the same
        beta1, beta2 = group["betas"]
        lr, eps, weight_decay = group["lr"], group["eps"], group["weight_decay"]
        amsgrad = group["amsgrad"]
        for param in group["params"]:
            if param.grad is None:
                continue
            if param.grad.is_sparse:
                raise TrainingError("Adam does not support sparse gradients; use torch.optim.SparseAdam")
            grad = param.grad if not group["maximize"] else -param.grad
            state = self.state.get(param)
            if not state:
                state = self.state[param] = {
                    "step": torch.tensor(0.0, dtype=_scalar_dtype()),
                    "exp_avg": torch.zeros_like(param, memory_format=torch.preserve_format),
                    "exp_avg_sq": torch.zeros_like(param, memory_format=torch.preserve_format),
                }
                if amsgrad:
                    state["max_exp_avg_sq"] = torch.zeros_like(param, memory_format=torch.preserve_format)
            elif amsgrad and "max_exp_avg_sq" not in state:
                raise TrainingError("amsgrad was switched on after steps without it; start a new optimiser")
            exp_avg, exp_avg_sq, step_t = state["exp_avg"], state["exp_avg_sq"], state["step"]

            step_t += 1
            if weight_decay != 0:
                if group["decoupled_weight_decay"]:
                    param.mul_(1 - lr * weight_decay)
                else:
                    grad = grad.add(param, alpha=weight_decay)
            exp_avg.lerp_(grad, 1 - beta1)
            exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)

            step = step_t.item()
            bias_correction1 = 1 - beta1**step
            bias_correction2 = 1 - beta2**step
            step_size = lr / bias_correction1
            bias_correction2_sqrt = bias_correction2**0.5
            if amsgrad:
                max_sq = state["max_exp_avg_sq"]
                torch.maximum(max_sq, exp_avg_sq, out=max_sq)
                denom = (max_sq.sqrt() / bias_correction2_sqrt).add_(eps)
            else:
                denom = (exp_avg_sq.sqrt() / bias_correction2_sqrt).add_(eps)
            param.addcdiv_(exp_avg, denom, value=-step_size)


class SGD(_Optimizer):
    """Stochastic gradient descent, bit for bit as ``torch.optim.SGD``'s single-tensor algorithm.

    Per step, with gradient ``g`` (``-g`` if ``maximize``)::

        g ← g + λ θ                                  (weight_decay λ > 0)
        b ← g at the first step, else μ b + (1 − τ) g  (momentum μ > 0, dampening τ)
        g ← g + μ b if nesterov, else b              (momentum μ > 0)
        θ ← θ − lr g

    Parameters
    ----------
    params : iterable of torch.Tensor or of dict
        The parameters, or parameter groups (dicts with ``"params"`` and hyperparameters).
    lr : float, default 1e-3
        Learning rate (≥ 0).
    momentum : float, default 0
        Momentum factor μ (≥ 0).
    dampening : float, default 0
        Dampening τ of the momentum.
    weight_decay : float, default 0
        L2 penalty coefficient λ (≥ 0).
    nesterov : bool, default False
        Nesterov momentum (needs ``momentum > 0`` and ``dampening == 0``).
    maximize : bool, default False
        Ascend instead of descend.

    Raises
    ------
    TrainingError
        A hyperparameter out of range or of the wrong type, unusable parameters, or a variant this
        class does not run.
    """

    _LEGACY_DEFAULTS = {"nesterov": False, "maximize": False, "foreach": None, "differentiable": False, "fused": None}

    def __init__(
        self,
        params: Iterable[torch.Tensor] | Iterable[dict],
        lr: float = 1e-3,
        momentum: float = 0,
        dampening: float = 0,
        weight_decay: float = 0,
        nesterov: bool = False,
        *,
        maximize: bool = False,
    ) -> None:
        defaults = {
            "lr": lr,
            "momentum": momentum,
            "dampening": dampening,
            "weight_decay": weight_decay,
            "nesterov": nesterov,
            "maximize": maximize,
            "foreach": None,
            "differentiable": False,
            "fused": None,
        }
        super().__init__(params, defaults)

    def _check_group(self, group: dict[str, Any]) -> None:
        _real("lr", group["lr"])
        _real("momentum", group["momentum"])
        _real("dampening", group["dampening"], -math.inf)
        _real("weight_decay", group["weight_decay"])
        _flag("nesterov", group["nesterov"])
        _flag("maximize", group["maximize"])
        if group["nesterov"] and (group["momentum"] <= 0 or group["dampening"] != 0):
            raise TrainingError("Nesterov momentum requires a momentum > 0 and zero dampening")
        _check_unsupported("SGD", group)

    def _check_param_state(self, name: str, param: torch.Tensor, state: dict[str, Any], group: dict[str, Any]) -> None:
        buf = state.get("momentum_buffer")
        if buf is not None and (not isinstance(buf, torch.Tensor) or buf.shape != param.shape):
            got = tuple(buf.shape) if isinstance(buf, torch.Tensor) else type(buf).__name__
            raise TrainingError(f"the SGD momentum buffer of parameter {name} has shape {got}, the parameter {tuple(param.shape)}")

    def _step_group(self, group: dict[str, Any]) -> None:
        # torch/optim/sgd.py, _single_tensor_sgd: the same operations in the same order
        lr, momentum, dampening = group["lr"], group["momentum"], group["dampening"]
        weight_decay, nesterov = group["weight_decay"], group["nesterov"]
        for param in group["params"]:
            if param.grad is None:
                continue
            grad = param.grad if not group["maximize"] else -param.grad
            if weight_decay != 0:
                grad = grad.add(param, alpha=weight_decay)
            if momentum != 0:
                state = self.state.setdefault(param, {})
                buf = state.get("momentum_buffer")
                if buf is None:
                    buf = grad.detach().clone()
                else:
                    buf.mul_(momentum).add_(grad, alpha=1 - dampening)
                state["momentum_buffer"] = buf
                grad = grad.add(buf, alpha=momentum) if nesterov else buf
            param.add_(grad, alpha=-lr)
