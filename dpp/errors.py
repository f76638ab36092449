"""Domain exceptions of the project.

Every error a user can cause by bad input derives from :class:`DPPError`, so callers (and the CLI,
which turns them into exit code 2) can catch one type.  Each message names the problem and the fix.
"""

from __future__ import annotations

__all__ = [
    "DPPError",
    "MapFormatError",
    "InvalidProblemError",
    "UnreachableGoalError",
    "InvalidTrajectoryError",
    "PlanningError",
    "ObserverFileError",
    "TrainingError",
    "Interrupted",
]


class DPPError(ValueError):
    """Base class of every domain error raised by this project."""


class MapFormatError(DPPError):
    """A map, MovingAI scenario (``.scen``) or problem file is malformed (names the file and the line)."""


class InvalidProblemError(DPPError):
    """A deceptive path planning problem is ill-posed (start or goals out of bounds, blocked, ...)."""


class UnreachableGoalError(InvalidProblemError):
    """A candidate goal cannot be reached from the start."""


class InvalidTrajectoryError(DPPError):
    """A trajectory leaves the map, enters a blocked cell, or makes an illegal move."""


class PlanningError(DPPError):
    """A planner could not produce a path (e.g. it dead-ended)."""


class ObserverFileError(DPPError):
    """A saved observer file is missing, corrupt, from another version, or for another problem."""


class TrainingError(DPPError):
    """Training diverged (NaN or infinite loss) or was configured inconsistently."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during resumable work, with what was kept (a :class:`KeyboardInterrupt`, not a
    :class:`DPPError`: the input was fine).

    Attributes
    ----------
    done, total : int
        Units finished and kept, and the units asked for.
    unit : str
        What was counted (``"episodes"``, ``"runs"``).
    where : str or None
        Where the finished units are (a record file, an experiment folder).
    """

    def __init__(self, done: int, total: int, unit: str = "episodes", where: str | None = None) -> None:
        self.done, self.total, self.unit, self.where = int(done), int(total), unit, where
        kept = f" (kept in {where})" if where else ""
        super().__init__(f"interrupted after {self.done} of {self.total} {unit}{kept}")

    def __reduce__(self):  # picklable across worker processes
        return (type(self), (self.done, self.total, self.unit, self.where))
