"""Point trajectories: a walk in the continuous world as a polyline of steps."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidTrajectoryError
from . import _kernels as K
from .world import OccupancyWorld

__all__ = ["PointTrajectory", "STEP_TOLERANCE"]

#: Slack on the step length (map units): a step may be this much longer than the limit (float noise of
#: cutting a segment into equal parts).
STEP_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class PointTrajectory:
    """A walk ``p_0, p_1, ..., p_T`` of straight steps in the continuous world.

    The continuous counterpart of :class:`dpp.Trajectory`: the metrics, the cost-based observers and
    the repeated game accept either.  A legal walk (:meth:`validate`) has every point in free space,
    every step a free segment at most ``max_step`` long; a finished one ends at its goal.  Its cost
    is its Euclidean length.

    Attributes
    ----------
    points : ndarray of float64, shape (T + 1, 2)
        ``(x, y)`` of every visited point, start included (map units; cell ``(i, j)`` is the square
        ``[i, i+1] x [j, j+1]``).
    info : dict
        Free-form facts from the producer (e.g. ``{"truncated": True}``).

    Examples
    --------
    >>> t = PointTrajectory.from_points([(0.5, 0.5), (1.5, 0.5), (1.5, 1.0)])
    >>> len(t), t.cost(), t.prefix(1).end
    (2, 1.5, (1.5, 0.5))
    """

    points: np.ndarray
    info: dict = field(default_factory=dict)

    #: The key of the vertices in records (``{"points": [[x, y], ...]}``).
    RECORD_KEY = "points"
    #: Whether the vertices are in map units (True) or in cell coordinates (False): here map units (cell ``(i, j)`` spans ``[i, i+1] x [j, j+1]``).
    MAP_UNITS = True
    #: The dtype the vertices are stored in (observer files): the narrowest that holds them exactly.
    STORE_DTYPE = np.float64

    @classmethod
    def from_points(cls, points, info: dict | None = None) -> "PointTrajectory":
        """Build from a sequence of ``(x, y)`` points.

        Raises
        ------
        InvalidTrajectoryError
            Empty, not (n, 2), or non-finite coordinates.
        """
        p = np.array(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1:
            raise InvalidTrajectoryError(f"points must be a non-empty (n, 2) array of (x, y), got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise InvalidTrajectoryError("points must be finite (x, y) coordinates")
        p.setflags(write=False)
        return cls(p, dict(info or {}))

    @classmethod
    def from_vertices(cls, vertices, info: dict | None = None) -> "PointTrajectory":
        """Build from :attr:`vertices` (the domain interface's name for :meth:`from_points`)."""
        return cls.from_points(vertices, info)

    def __len__(self) -> int:
        """Number of steps T."""
        return int(self.points.shape[0] - 1)

    @property
    def vertices(self) -> np.ndarray:
        """The visited positions as stored: the points, float64 (T + 1, 2), map units."""
        return self.points

    def positions(self) -> np.ndarray:
        """The visited positions in cell coordinates (a cell's centre at its integer coordinates: the
        points shifted by half a cell), float64 (T + 1, 2): what drawings and figures plot."""
        return np.asarray(self.points, dtype=np.float64) - 0.5

    def visited_cells(self, width: int, height: int) -> np.ndarray:
        """The map cell each point lies in, int64 (T + 1, 2), clipped to the map (for visit counts)."""
        return np.clip(np.floor(np.asarray(self.points)).astype(np.int64), 0, [width - 1, height - 1])

    @property
    def start(self) -> tuple[float, float]:
        return (float(self.points[0, 0]), float(self.points[0, 1]))

    @property
    def end(self) -> tuple[float, float]:
        return (float(self.points[-1, 0]), float(self.points[-1, 1]))

    @property
    def steps(self) -> np.ndarray:
        """Step vectors ``p_{t+1} - p_t``, shape (T, 2)."""
        return np.diff(self.points, axis=0)

    @property
    def step_lengths(self) -> np.ndarray:
        """Length of every step, shape (T,) (computed once when the points are read-only, as
        :meth:`from_points` makes them; the repeated game asks for it several times an episode)."""
        cached = self.__dict__.get("_step_lengths")
        if cached is not None:
            return cached
        out = np.hypot(*self.steps.T) if len(self) else np.zeros(0)
        if not self.points.flags.writeable:
            out.setflags(write=False)
            self.__dict__["_step_lengths"] = out  # frozen dataclass: a cache beside the fields
        return out

    def __getstate__(self) -> dict:
        """Pickle the fields only: the caches beside them (step lengths, a validation, remembered
        distances) hold the world or a cost-to-go, which a worker process need not receive."""
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if isinstance(self.points, np.ndarray) and self.points.flags.owndata:
            self.points.setflags(write=False)  # read-only again, as from_points made it

    def remember_distances(self, cost_to_go, distances) -> None:
        """Keep ``d_g`` of every point (shape (T + 1, G), as ``cost_to_go.distance(self.points)`` gives
        it) beside this read-only trajectory, for :meth:`distances`.  A planner that queried them while
        walking hands them on so that an observer of the walk does not query them again.

        Raises
        ------
        InvalidTrajectoryError
            Writable points (they could change under the cache) or a wrong shape.
        """
        d = np.array(distances, dtype=np.float64)
        if self.points.flags.writeable:
            raise InvalidTrajectoryError("only a read-only trajectory (from_points) can remember its distances")
        if d.ndim != 2 or d.shape[0] != self.points.shape[0]:
            raise InvalidTrajectoryError(f"distances must be (T + 1, G) = ({self.points.shape[0]}, G), got {d.shape}")
        d.setflags(write=False)
        self.__dict__["_distances"] = (cost_to_go, d)

    def distances(self, cost_to_go) -> np.ndarray:
        """``cost_to_go.distance(self.points)``, (T + 1, G): the remembered rows when they were computed
        for this very ``cost_to_go`` (:meth:`remember_distances`), else a fresh query."""
        kept = self.__dict__.get("_distances")
        if kept is not None and kept[0] is cost_to_go:
            return kept[1]
        return cost_to_go.distance(self.points)

    def arc_length(self) -> np.ndarray:
        """Length walked after every prefix, shape (T + 1,) (0 at the start)."""
        out = np.zeros(len(self) + 1)
        np.cumsum(self.step_lengths, out=out[1:])
        return out

    def cost(self, diagonal_cost: float | None = None) -> float:
        """Euclidean length.  ``diagonal_cost`` is accepted for the grid's signature and ignored."""
        return float(self.step_lengths.sum())

    def prefix(self, steps: int) -> "PointTrajectory":
        """The first ``steps`` steps (``steps + 1`` points)."""
        steps = max(0, min(int(steps), len(self)))
        return PointTrajectory(self.points[: steps + 1], dict(self.info))

    def with_info(self, info: dict | None = None) -> "PointTrajectory":
        """The same walk with ``info`` of its own (a copy of the dict; the points are shared)."""
        return PointTrajectory(self.points, dict(info or {}))

    def steps_within_length(self, length: float) -> int:
        """The number of whole steps walked within arc length ``length`` (the prefix by length)."""
        s = self.arc_length()
        return int(np.searchsorted(s, float(length) + 1e-9, side="right") - 1)

    def invalid_reason(self, world: OccupancyWorld, max_step: float | None = None) -> str | None:
        """Why this walk is illegal in ``world`` (None when it is legal)."""
        p = self.points
        free = np.empty(p.shape[0], dtype=np.bool_)
        K.segments_free(world.blocked, p, p, free)
        if not free.all():
            i = int(np.flatnonzero(~free)[0])
            return f"point {i} {tuple(round(float(v), 6) for v in p[i])} is not in free space"
        if len(self):
            if max_step is not None:
                lengths = self.step_lengths
                long = lengths > float(max_step) + STEP_TOLERANCE
                if long.any():
                    i = int(np.flatnonzero(long)[0])
                    return f"step {i} is {lengths[i]:.6g} long, more than the step length {max_step:g}"
            seg = np.empty(len(self), dtype=np.bool_)
            K.segments_free(world.blocked, np.ascontiguousarray(p[:-1]), np.ascontiguousarray(p[1:]), seg)
            if not seg.all():
                i = int(np.flatnonzero(~seg)[0])
                return (
                    f"step {i} from {tuple(round(float(v), 6) for v in p[i])} to "
                    f"{tuple(round(float(v), 6) for v in p[i + 1])} touches an obstacle"
                )
        return None

    def is_valid(self, world: OccupancyWorld, max_step: float | None = None) -> bool:
        return self.invalid_reason(world, max_step) is None

    def validate(self, world: OccupancyWorld, max_step: float | None = None) -> "PointTrajectory":
        """Return self, or raise :class:`InvalidTrajectoryError` naming the first illegal point or step.

        A pass is remembered for read-only points (the world and step length it held for), so the
        planner's, the protocol's and the observer's checks of one walk test its segments once."""
        key = (world, None if max_step is None else float(max_step))
        passed = self.__dict__.get("_valid_in")
        if passed is not None and passed[0] is key[0] and passed[1] == key[1]:
            return self
        reason = self.invalid_reason(world, max_step)
        if reason is not None:
            raise InvalidTrajectoryError(f"invalid point trajectory on map {world.name!r}: {reason}")
        if not self.points.flags.writeable:
            self.__dict__["_valid_in"] = key
        return self

    def to_list(self) -> list[list[float]]:
        """Points as a JSON-friendly list of ``[x, y]`` (floats round-trip exactly through JSON)."""
        return self.points.tolist()

    def __repr__(self) -> str:
        s, e = self.start, self.end
        return f"PointTrajectory(steps={len(self)}, start=({s[0]:.3f}, {s[1]:.3f}), end=({e[0]:.3f}, {e[1]:.3f}))"
