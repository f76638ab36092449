"""How far a learned policy has moved: divergences between two actors on the states an episode visited,
parameter distances, and the critics' explained variance of the returns actually earned.

These are the learning diagnostics every learned agent records per episode (``learners.agents``): a
learner whose policy does not move cannot be credited with what it achieves, so its numbers are always
shown beside these.
"""

from __future__ import annotations

import numpy as np
import torch

from .sac import SACLearner

__all__ = ["policy_divergence", "parameter_distance", "explained_variance"]


def policy_divergence(learner: SACLearner, params: dict[str, torch.Tensor], reference: dict[str, torch.Tensor],
                      states: np.ndarray, masks: np.ndarray) -> tuple[float, float]:
    """Mean KL and mean total variation of π_params from π_reference over ``states``.

    Parameters
    ----------
    learner : SACLearner
        Gives the actor's architecture.
    params, reference : dict of Tensor
        Two sets of actor parameters.
    states : ndarray, shape (B, F)
    masks : ndarray of bool, shape (B, 8)

    Returns
    -------
    (kl, tv) : (float, float)
        ``mean_s KL(π(·|s) ‖ π_ref(·|s))`` in nats and ``mean_s ½ Σ_a |π(a|s) − π_ref(a|s)|`` (0 for no states).
    """
    if len(states) == 0:
        return 0.0, 0.0
    x = torch.as_tensor(states, dtype=learner.dtype)
    m = torch.as_tensor(masks)
    p, logp = learner.policy(x, m, params)
    q, logq = learner.policy(x, m, reference)
    kl = (p * (logp - logq)).sum(-1).clamp(min=0.0)  # masked entries are 0 · 0
    tv = 0.5 * (p - q).abs().sum(-1)
    return float(kl.mean()), float(tv.mean())


def parameter_distance(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    """Euclidean norm of the difference of two parameter sets (all tensors flattened)."""
    return float(torch.sqrt(sum(((a[k].detach() - b[k].detach()).double() ** 2).sum() for k in a)))


def explained_variance(prediction: np.ndarray, target: np.ndarray) -> float:
    """``1 − Var(target − prediction) / Var(target)`` (NaN when the target is constant or empty)."""
    y, p = np.asarray(target, dtype=np.float64), np.asarray(prediction, dtype=np.float64)
    if y.size < 2:
        return float("nan")
    var = float(np.var(y))
    return float("nan") if var == 0 else 1.0 - float(np.var(y - p)) / var
