"""Grid maps: the passability array, MovingAI ``.map`` / ``.scen`` I/O and the move graph.

MovingAI format: lines ``type octile``, ``height H``, ``width W``, ``map``, then H body lines.
Passable: ``.`` ``G`` ``S``; blocked: ``@`` ``O`` ``T``; ``W`` (water) is passable only from water.
The body decides the size; a header that disagrees (as in ``100_island.map``) only warns.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .errors import MapFormatError
from .moves import DIAGONAL, MOVES

__all__ = [
    "GridMap",
    "MapHeaderWarning",
    "read_map",
    "write_map",
    "read_scen",
    "ScenarioEntry",
    "FREE",
    "BLOCKED",
    "WATER",
    "MAX_MAP_SIDE",
]

FREE, BLOCKED, WATER = 0, 1, 2
_TERRAIN_OF_CHAR = {".": FREE, "G": FREE, "S": FREE, "@": BLOCKED, "O": BLOCKED, "T": BLOCKED, "W": WATER}
_CHAR_OF_TERRAIN = {FREE: ".", BLOCKED: "T", WATER: "W"}
#: Largest side accepted by the reader (a guard against absurd headers and bodies).
MAX_MAP_SIDE = 4096


class MapHeaderWarning(UserWarning):
    """A ``.map`` header disagrees with the size of its body; the body wins."""


@dataclass(frozen=True, eq=False)
class GridMap:
    """A rectangular grid of terrain.

    Parameters
    ----------
    terrain : ndarray of uint8, shape (height, width)
        ``FREE`` (0), ``BLOCKED`` (1) or ``WATER`` (2), indexed ``[y, x]``.
    name : str
        A label (file stem or built-in name).

    Cells are ``(x, y)`` = (column, row); flat index ``y * width + x``.
    """

    terrain: np.ndarray
    name: str = "map"

    def __post_init__(self) -> None:
        t = np.ascontiguousarray(self.terrain, dtype=np.uint8)
        if t.ndim != 2 or t.shape[0] < 1 or t.shape[1] < 1:
            raise MapFormatError(f"map {self.name!r}: terrain must be a non-empty 2-D array, got shape {t.shape}")
        if t.max(initial=0) > WATER:
            raise MapFormatError(f"map {self.name!r}: terrain codes must be 0 (free), 1 (blocked) or 2 (water)")
        t.setflags(write=False)
        object.__setattr__(self, "terrain", t)

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_passable(cls, passable: np.ndarray, name: str = "map") -> "GridMap":
        """Build from a boolean array ``passable[y, x]``."""
        p = np.asarray(passable, dtype=bool)
        return cls(np.where(p, FREE, BLOCKED).astype(np.uint8), name)

    @classmethod
    def from_string(cls, text: str, name: str = "map") -> "GridMap":
        """Build from body lines of MovingAI characters (no header), e.g. ``"..T\\n..."``."""
        lines = [ln for ln in text.strip("\n").splitlines()]
        return cls(_parse_body(lines, name, first_line=1), name)

    # -- properties ---------------------------------------------------------------------------
    @property
    def height(self) -> int:
        return int(self.terrain.shape[0])

    @property
    def width(self) -> int:
        return int(self.terrain.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width)."""
        return (self.height, self.width)

    @property
    def n_cells(self) -> int:
        return self.height * self.width

    @cached_property
    def passable(self) -> np.ndarray:
        """Boolean array ``[y, x]``: not blocked (water counts as passable)."""
        p = self.terrain != BLOCKED
        p.setflags(write=False)
        return p

    def in_bounds(self, cell) -> bool:
        x, y = int(cell[0]), int(cell[1])
        return 0 <= x < self.width and 0 <= y < self.height

    def is_passable(self, cell) -> bool:
        return self.in_bounds(cell) and bool(self.passable[int(cell[1]), int(cell[0])])

    def index(self, cell) -> int:
        """Flat index of cell ``(x, y)``."""
        return int(cell[1]) * self.width + int(cell[0])

    def cell(self, index: int) -> tuple[int, int]:
        """Cell ``(x, y)`` of a flat index."""
        y, x = divmod(int(index), self.width)
        return (x, y)

    def free_cells(self) -> np.ndarray:
        """All passable cells as an (n, 2) int array of ``(x, y)``, row-major order."""
        ys, xs = np.nonzero(self.passable)
        return np.stack([xs, ys], axis=1).astype(np.int64)

    # -- the move graph -----------------------------------------------------------------------
    def neighbours(self, connectivity: int = 8, corner_cutting: bool = False) -> np.ndarray:
        """Successor table of the move graph.

        Returns
        -------
        ndarray of int64, shape (height * width, 8)
            ``nbr[i, a]`` is the flat index reached from cell ``i`` by action ``a`` (see
            :data:`dpp.moves.MOVES`), or -1 when the move is illegal: out of bounds, into a
            blocked cell, from a blocked cell, into water from land, a diagonal when
            ``connectivity == 4``, or a diagonal cutting a corner when ``corner_cutting`` is False.
        """
        key = (int(connectivity), bool(corner_cutting))
        cache = self.__dict__.setdefault("_nbr_cache", {})
        if key not in cache:
            cache[key] = _neighbour_table(self.terrain, *key)
        return cache[key]

    def to_string(self) -> str:
        """Body lines in MovingAI characters."""
        return "\n".join("".join(_CHAR_OF_TERRAIN[int(v)] for v in row) for row in self.terrain)

    def __repr__(self) -> str:
        return f"GridMap(name={self.name!r}, width={self.width}, height={self.height})"


def _neighbour_table(terrain: np.ndarray, connectivity: int, corner_cutting: bool) -> np.ndarray:
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity}")
    h, w = terrain.shape
    passable = terrain != BLOCKED
    water = terrain == WATER
    ys, xs = np.mgrid[0:h, 0:w]
    nbr = np.full((h * w, 8), -1, dtype=np.int64)
    padded = np.zeros((h + 2, w + 2), dtype=bool)
    padded[1:-1, 1:-1] = passable

    def pass_at(dx: int, dy: int) -> np.ndarray:  # passability of the cell (x+dx, y+dy), False outside
        return padded[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]

    pad_water = np.zeros((h + 2, w + 2), dtype=bool)
    pad_water[1:-1, 1:-1] = water
    for a, (dx, dy) in enumerate(MOVES):
        dx, dy = int(dx), int(dy)
        if DIAGONAL[a] and connectivity == 4:
            continue
        ok = passable & pass_at(dx, dy)
        # Water is entered only from water.
        ok &= ~pad_water[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w] | water
        if DIAGONAL[a] and not corner_cutting:
            ok &= pass_at(dx, 0) & pass_at(0, dy)
        target = (ys + dy) * w + (xs + dx)
        nbr[:, a] = np.where(ok, target, -1).ravel()
    nbr.setflags(write=False)
    return nbr


# ---------------------------------------------------------------------------------------------
# MovingAI I/O
# ---------------------------------------------------------------------------------------------
def _parse_body(lines: list[str], source: str, first_line: int) -> np.ndarray:
    if not lines:
        raise MapFormatError(f"{source}: the map body is empty; add the grid lines after 'map'")
    width = len(lines[0])
    if width == 0:
        raise MapFormatError(f"{source}, line {first_line}: empty map row")
    if len(lines) > MAX_MAP_SIDE or width > MAX_MAP_SIDE:
        raise MapFormatError(
            f"{source}: map of {width} x {len(lines)} cells exceeds the limit of {MAX_MAP_SIDE} per side"
        )
    terrain = np.empty((len(lines), width), dtype=np.uint8)
    for r, line in enumerate(lines):
        if len(line) != width:
            raise MapFormatError(
                f"{source}, line {first_line + r}: row has {len(line)} characters but the first row has "
                f"{width}; every map row must have the same length"
            )
        for c, ch in enumerate(line):
            code = _TERRAIN_OF_CHAR.get(ch)
            if code is None:
                raise MapFormatError(
                    f"{source}, line {first_line + r}, column {c + 1}: unknown map character {ch!r}; "
                    f"use one of . G S (free), @ O T (blocked), W (water)"
                )
            terrain[r, c] = code
    return terrain


def _header_int(line: str, key: str, source: str, lineno: int) -> int:
    parts = line.split()
    if len(parts) != 2 or parts[0].lower() != key:
        raise MapFormatError(f"{source}, line {lineno}: expected '{key} N', got {line.strip()!r}")
    try:
        value = int(parts[1])
    except ValueError:
        raise MapFormatError(f"{source}, line {lineno}: '{key}' must be an integer, got {parts[1]!r}") from None
    if value < 1 or value > MAX_MAP_SIDE:
        raise MapFormatError(
            f"{source}, line {lineno}: {key} {value} is out of range; it must be between 1 and {MAX_MAP_SIDE}"
        )
    return value


def read_map(path: str | os.PathLike) -> GridMap:
    """Read a MovingAI ``.map`` file.

    Parameters
    ----------
    path : path-like
        The ``.map`` file.

    Returns
    -------
    GridMap
        Named after the file stem.

    Raises
    ------
    MapFormatError
        Missing or malformed header lines, ragged rows, unknown characters, absurd sizes, or a
        missing file; the message names the file and line.

    Warns
    -----
    MapHeaderWarning
        When the header's width or height disagrees with the body (the body decides).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="ascii", errors="strict")
    except FileNotFoundError:
        raise MapFormatError(f"{p}: map file not found; check the path or use a built-in map name") from None
    except (UnicodeDecodeError, OSError) as exc:
        raise MapFormatError(f"{p}: cannot read the map file ({exc})") from None
    lines = text.splitlines()
    source = str(p)
    if len(lines) < 4:
        raise MapFormatError(
            f"{source}: missing header; a .map file starts with 'type octile', 'height H', 'width W', 'map'"
        )
    if lines[0].split()[:1] != ["type"]:
        raise MapFormatError(f"{source}, line 1: expected 'type octile', got {lines[0].strip()!r}")
    height = _header_int(lines[1], "height", source, 2)
    width = _header_int(lines[2], "width", source, 3)
    if lines[3].strip().lower() != "map":
        raise MapFormatError(f"{source}, line 4: expected 'map', got {lines[3].strip()!r}")
    body = [ln.rstrip("\r") for ln in lines[4:]]
    while body and body[-1].strip() == "":
        body.pop()
    terrain = _parse_body(body, source, first_line=5)
    if terrain.shape != (height, width):
        warnings.warn(
            f"{source}: header says {width} x {height} but the body is {terrain.shape[1]} x {terrain.shape[0]}; "
            f"using the body's size",
            MapHeaderWarning,
            stacklevel=2,
        )
    return GridMap(terrain, name=p.stem)


def write_map(grid: GridMap, path: str | os.PathLike) -> None:
    """Write a MovingAI ``.map`` file (``T`` for blocked, ``W`` for water, ``.`` for free)."""
    Path(path).write_text(
        f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n{grid.to_string()}\n", encoding="ascii"
    )


@dataclass(frozen=True)
class ScenarioEntry:
    """One line of a MovingAI ``.scen`` file."""

    bucket: int
    map_name: str
    map_width: int
    map_height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


def read_scen(path: str | os.PathLike) -> list[ScenarioEntry]:
    """Read a MovingAI ``.scen`` file (``version 1`` header optional).

    Raises
    ------
    MapFormatError
        A line with the wrong number of fields or non-numeric values (names file and line).
    """
    p = Path(path)
    try:
        lines = p.read_text(encoding="ascii").splitlines()
    except FileNotFoundError:
        raise MapFormatError(f"{p}: scenario file not found") from None
    except (UnicodeDecodeError, OSError) as exc:
        raise MapFormatError(f"{p}: cannot read the scenario file ({exc})") from None
    entries: list[ScenarioEntry] = []
    for n, line in enumerate(lines, start=1):
        if not line.strip() or (n == 1 and line.lower().startswith("version")):
            continue
        f = line.split()
        if len(f) != 9:
            raise MapFormatError(f"{p}, line {n}: expected 9 fields (bucket map w h sx sy gx gy length), got {len(f)}")
        try:
            entries.append(
                ScenarioEntry(int(f[0]), f[1], int(f[2]), int(f[3]), (int(f[4]), int(f[5])), (int(f[6]), int(f[7])), float(f[8]))
            )
        except ValueError:
            raise MapFormatError(f"{p}, line {n}: non-numeric field in {line.strip()!r}") from None
    return entries
