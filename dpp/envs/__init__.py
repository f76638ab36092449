"""Gymnasium environments of deceptive path planning (an optional extra: ``pip install 'dpp[gym]'``).

Importing this package registers

* ``dpp/DPP-v0``: one walk per episode against a fixed observer (:class:`~dpp.envs.rdpp.DPPEnv`);
* ``dpp/RDPP-v0``: the repeated game, the observer fine-tuned after every walk (:class:`~dpp.envs.rdpp.RDPPEnv`);

with the problem (a built-in name, a grid problem or a graph problem) and the observer as options, e.g.
``gymnasium.make("dpp/RDPP-v0", problem="drl-13", observer="lstm-quick")``, and the cost cap ``budget``
(default :data:`DEFAULT_BUDGET`).  See :mod:`dpp.envs.rdpp` (the environments), :mod:`dpp.envs.tables`
(what a walk reads per domain, the graph features) and :mod:`dpp.envs.render` (the pictures).
"""

try:
    import gymnasium
except ImportError:  # pragma: no cover - the extra is not installed
    raise ImportError("dpp.envs needs gymnasium, an optional extra: pip install 'dpp[gym]' "
                      "(or pip install gymnasium)") from None

from .rdpp import DEFAULT_BUDGET, DPPEnv, RDPPEnv, ResetNeeded, make_observer

__all__ = ["DPPEnv", "RDPPEnv", "ResetNeeded", "DEFAULT_BUDGET", "make_observer", "ENV_IDS"]

#: The registered environment ids.
ENV_IDS = ("dpp/DPP-v0", "dpp/RDPP-v0")

for _id, _cls in zip(ENV_IDS, ("DPPEnv", "RDPPEnv")):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=f"dpp.envs.rdpp:{_cls}")
