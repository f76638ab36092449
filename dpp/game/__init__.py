"""The repeated game: the RDPP protocol, the pirate setting and the experiment runner.

This layer sits above ``planners``, ``observers`` and ``learners`` (it may use their Numba fields and
agents); the core ``dpp`` modules (maps, problems, trajectories, metrics, errors) never import it.
"""

from .protocol import (
    Agent,
    EpisodeRecord,
    Feedback,
    Observer,
    PlannerAgent,
    ResumeError,
    optimal_cost,
    read_records,
    run_rdpp,
)
from .pirate import simulate_pirates
from .pirate_capture import capture_probability, run_pirate_study
from .registry import MethodSpec, agent_methods, make_agent, register_agent
from .observers import make_observer
from .experiment import (ExperimentConfig, ExperimentResult, ExperimentSpec, read_experiment, run_experiment,
                         run_pirate_experiment)
from .experiment.summary import summarize

__all__ = [
    "Agent",
    "EpisodeRecord",
    "Feedback",
    "Observer",
    "PlannerAgent",
    "ResumeError",
    "optimal_cost",
    "read_records",
    "run_rdpp",
    "summarize",
    "capture_probability",
    "run_pirate_study",
    "simulate_pirates",
    "MethodSpec",
    "agent_methods",
    "make_agent",
    "register_agent",
    "make_observer",
    "ExperimentSpec",
    "ExperimentConfig",
    "ExperimentResult",
    "read_experiment",
    "run_experiment",
    "run_pirate_experiment",
]
