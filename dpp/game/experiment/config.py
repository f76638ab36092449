"""The experiment's configuration and the identity of its runs (run ids, run files, run headers)."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from dpp.errors import DPPError

from ..protocol import DEFAULT_STEP_CAP_FACTOR
from ..observers import COST_OBSERVERS, LEARNED_OBSERVERS, RDPP_REHEARSAL, is_cost_observer
from ..registry import DEAM_RDPP_WARMUP, method_file_name

__all__ = ["EXPERIMENT_FORMAT", "LEARNED_OBSERVERS", "ExperimentError", "ExperimentConfig", "RunSpec", "run_file"]

#: Format tag of ``experiment.json`` and of the ``experiment`` block in run headers.
EXPERIMENT_FORMAT = "dpp-experiment/1"


class ExperimentError(DPPError):
    """An experiment cannot run as asked (bad settings, or an output folder holding other runs)."""


# -- configuration ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExperimentConfig:
    """Settings shared by every run of an experiment (and fixed for its output folder).

    Attributes
    ----------
    observer : str
        ``lstm`` (the paper's learned observer, pretrained per (problem, seed)), another learned family
        (``gru``, ``transformer``, ``memory``: :data:`~dpp.game.observers.LEARNED_OBSERVERS`), each also as
        ``NAME-quick`` (a small one for tests), or a static cost-based observer (:data:`~dpp.game.observers.COST_OBSERVERS`, with settings such as
        ``ms-minimal:beta=1``: :func:`~dpp.game.observers.cost_observer_settings`).
    prefix_range : (lo, hi)
        ``α ~ U[lo, hi]``.
    step_cap_factor : float
        An episode is cut after this many times the optimal cost in moves.
    rehearsal : float, optional
        Pretraining paths rehearsed per online update (default
        :data:`~dpp.game.observers.RDPP_REHEARSAL`; learned observers only).
    update_lr, update_steps : optional
        Online learning rate and gradient steps of a learned observer (default: its own).
    deam_warmup : int
        Reference-schedule episodes DEAM's τ and c start after.
    prefix_by : {"steps", "length"}
        The observed prefix: ``⌊α T⌋`` moves (the paper's) or the moves within arc length ``α L``
        (:func:`dpp.game.protocol.run_rdpp`); kept out of :meth:`to_dict` at its default, so that
        folders made before the option existed stay the same experiment.
    fixed_observer : bool
        A learned observer held fixed: pretrained (and checked) as usual, then never fine-tuned
        (:class:`observers.base.FixedObserver`), so the runs test the agents against a fixed observer
        that is not cost-based. Learned observers only; kept out of :meth:`to_dict` when False.
    """

    observer: str = "lstm"
    prefix_range: tuple[float, float] = (0.4, 0.6)
    step_cap_factor: float = DEFAULT_STEP_CAP_FACTOR
    rehearsal: float | None = None
    update_lr: float | None = None
    update_steps: int | None = None
    deam_warmup: int = DEAM_RDPP_WARMUP
    prefix_by: str = "steps"
    fixed_observer: bool = False

    def __post_init__(self) -> None:
        if self.observer not in LEARNED_OBSERVERS and not is_cost_observer(self.observer):
            raise ExperimentError(
                f"unknown observer {self.observer!r} for an experiment; choose one of "
                f"{', '.join(LEARNED_OBSERVERS + COST_OBSERVERS)} (a cost-based one with settings, e.g. ms-minimal:beta=1)"
            )
        try:
            lo, hi = (float(v) for v in self.prefix_range)
        except (TypeError, ValueError):
            raise ExperimentError(f"prefix_range must be two numbers, got {self.prefix_range!r}") from None
        if not 0.0 <= lo <= hi <= 1.0:
            raise ExperimentError(f"prefix_range must satisfy 0 <= lo <= hi <= 1, got ({lo}, {hi})")
        object.__setattr__(self, "prefix_range", (lo, hi))
        if not (math.isfinite(self.step_cap_factor) and self.step_cap_factor >= 1.0):
            raise ExperimentError(f"step_cap_factor must be a finite number >= 1, got {self.step_cap_factor!r}")
        learned = self.observer in LEARNED_OBSERVERS
        if not learned and any(v is not None for v in (self.rehearsal, self.update_lr, self.update_steps)):
            raise ExperimentError(f"the cost-based observer {self.observer!r} does not learn; drop the online-update options")
        if not isinstance(self.fixed_observer, bool):
            raise ExperimentError(f"fixed_observer must be true or false, got {self.fixed_observer!r}")
        if self.fixed_observer and not learned:
            raise ExperimentError(f"the cost-based observer {self.observer!r} never learns: fixed_observer (--fixed-observer) "
                                  f"holds a learned one (lstm, gru, transformer, memory, bayes) fixed")
        if self.fixed_observer and (self.update_lr is not None or self.update_steps is not None):
            raise ExperimentError("a fixed observer takes no online updates; drop --update-lr / --update-steps")
        if learned and self.rehearsal is None:
            object.__setattr__(self, "rehearsal", float(RDPP_REHEARSAL))
        if self.prefix_by not in ("steps", "length"):
            raise ExperimentError(f"prefix_by must be 'steps' or 'length', got {self.prefix_by!r}")
        if int(self.deam_warmup) != self.deam_warmup or self.deam_warmup < 0:
            raise ExperimentError(f"deam_warmup must be an integer >= 0, got {self.deam_warmup!r}")

    @property
    def learned(self) -> bool:
        return self.observer in LEARNED_OBSERVERS

    def update_settings(self) -> dict:
        """The online-update overrides of a learned observer."""
        pairs = (("rehearsal_ratio", self.rehearsal), ("update_lr", self.update_lr), ("update_steps", self.update_steps))
        return {k: v for k, v in pairs if v is not None}

    def to_dict(self) -> dict:
        d = asdict(self)
        d["prefix_range"] = list(self.prefix_range)
        if d["prefix_by"] == "steps":  # the default: absent, as in folders made before the option
            del d["prefix_by"]
        if not d["fixed_observer"]:  # the default: absent, as in folders made before the option
            del d["fixed_observer"]
        return d


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment: a problem (by name), a method and a seed."""

    problem: str
    method: str
    seed: int

    @property
    def run_id(self) -> str:
        return f"{self.problem}|{self.method}|{self.seed}"

    @classmethod
    def from_run_id(cls, run_id: str) -> "RunSpec":
        """The spec of a :attr:`run_id` (``problem|method|seed``, the keys of ``index.json``)."""
        problem, method, seed = run_id.rsplit("|", 2)
        return cls(problem, method, int(seed))

    def relpath(self) -> str:
        return f"runs/{_slug(self.problem)}/{method_file_name(self.method)}-seed{self.seed}.jsonl"


def _slug(name: str) -> str:
    return "".join(c if (c.isalnum() or c in "-_.") else "_" for c in name)


def run_file(out_dir: str | os.PathLike, spec: RunSpec) -> Path:
    """The record file of ``spec`` in ``out_dir``."""
    return Path(out_dir) / spec.relpath()


def _identity(spec: RunSpec, config: ExperimentConfig) -> dict:
    """The ``experiment`` block of a run header: what makes two run files the same run."""
    return {"format": EXPERIMENT_FORMAT, "problem": spec.problem, "method": spec.method, "seed": int(spec.seed),
            "config": config.to_dict()}
