"""Raster maps: the :class:`GridMap` container, its file loaders and the paper's cell numbering.

A map is an ``(n_rows, n_cols)`` array of ``0`` (free) and ``1`` (obstacle), with row 0 at the
*top*, plus a start and a goal cell given as ``(row, col)``. Supported files
(:meth:`GridMap.from_file` chooses by suffix):

``.txt``  ASCII art, one row per line: ``#`` obstacle, ``.`` free, ``S`` start, ``G`` goal.
          Lines starting with ``;`` are comments. Blank lines before or after the map are ignored.
``.map``  MovingAI octile format (``type octile`` / ``height`` / ``width`` / ``map``); passable
          ``. G S``, blocked ``@ O T W``. Start and goal come from ``start=``/``goal=`` or from row
          ``index`` of a ``.scen`` file (``scen=``), whose ``x`` is the column and ``y`` the row.
``.npy``  a 2-D array of 0 (free) and 1 (obstacle), any other value refused; start and goal as arguments.
``.png``  an image (``plots`` extra): pixels darker than half the white level of the image's
          bit depth and mode (1-bit, 8/16-bit grey, RGB(A), palette) are obstacles, one pixel per
          cell; start and goal as arguments.

Every problem with an input raises :class:`ValueError` naming the file, the line where there is
one, and the problem.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.grid.astar import shortest_path
from sb3_iql.grid.map_readers import read_movingai_grid as read_movingai_grid  # re-exported: its documented path
from sb3_iql.grid.map_readers import read_movingai_map, read_png, read_scen_row, read_text
from sb3_iql.grid.map_readers import read_scenarios as read_scenarios  # re-exported: its documented path
from sb3_iql.grid.moves import Cell
from sb3_iql.utils.checks import check_seed

PathLike = str | os.PathLike[str]

TXT_FREE = "."
TXT_OBSTACLE = "#"
TXT_START = "S"
TXT_GOAL = "G"
#: the maps shipped with the package (``envs/*.txt``, the paper's 10×10, 20×20 and 30×30), smallest
#: first: the one list of their names (env ids ``Grid<name>-v0``, the CLI, compare, the paper)
BUILTIN_MAP_NAMES = ("S10", "S20", "S30")


def _as_cell(value: Any, what: str) -> Cell:
    try:
        row, col = value
        if int(row) != row or int(col) != col:
            raise TypeError
        return int(row), int(col)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (row, col) pair of integers, got {value!r}") from None


def _check_binary(grid: np.ndarray, source: str) -> None:
    """A ``.npy`` map holds 0 (free) and 1 (obstacle) only: 0.5, −1 or 2 are not silently obstacles
    (other dtypes, shapes and NaN are :class:`GridMap`'s own checks)."""
    if grid.dtype.kind not in "biuf" or grid.ndim != 2:
        return
    values = grid[np.isfinite(grid)]
    bad = np.unique(values[(values != 0) & (values != 1)])
    if bad.size:
        shown = ", ".join(f"{v:g}" for v in bad[:3].astype(float))
        raise ValueError(f"{source}: a .npy map must hold 0 (free) and 1 (obstacle) only; it also holds {shown}")


class GridMap:
    """A raster map with a start and a goal cell.

    :param grid: 2-D array-like, non-zero = obstacle; stored as a read-only ``np.uint8`` array
        with row 0 at the top.
    :param start: start cell ``(row, col)``.
    :param goal: goal cell ``(row, col)``.
    :param name: a label used in messages, plots and run names.
    :param check_reachable: raise if the goal cannot be reached from the start (8-connected,
        no corner cutting; see :func:`sb3_iql.grid.astar.shortest_path`).
    :param source: where the map came from (a file name), used in error messages.
    """

    def __init__(
        self,
        grid: Any,
        start: Sequence[int],
        goal: Sequence[int],
        name: str = "grid",
        check_reachable: bool = True,
        source: str | None = None,
    ) -> None:
        where = f"{source}: " if source else ""
        try:
            arr = np.asarray(grid)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}grid is not a rectangular array: {exc}") from None
        if arr.dtype == object:
            raise ValueError(f"{where}grid is not a rectangular array of numbers (ragged rows?)")
        if arr.ndim != 2:
            raise ValueError(f"{where}grid must be 2-D (rows × columns), got shape {arr.shape}")
        if arr.size == 0:
            raise ValueError(f"{where}grid is empty")
        if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            raise ValueError(f"{where}grid must hold numbers (0 free, 1 obstacle), got dtype {arr.dtype}")
        if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
            raise ValueError(f"{where}grid contains NaN or infinite values")
        self.grid: np.ndarray = (arr != 0).astype(np.uint8)
        self.grid.setflags(write=False)
        self.start: Cell = _as_cell(start, "start")
        self.goal: Cell = _as_cell(goal, "goal")
        self.name = name
        for label, cell in (("start", self.start), ("goal", self.goal)):
            if not self.in_bounds(cell):
                raise ValueError(f"{where}{label} {cell} is off the map of shape {self.shape}")
            if self.grid[cell]:
                raise ValueError(f"{where}{label} {cell} is on an obstacle")
        if self.start == self.goal:
            raise ValueError(f"{where}start and goal are the same cell {self.start}")
        if check_reachable and not np.isfinite(shortest_path(self)[0]):
            raise ValueError(
                f"{where}goal {self.goal} is unreachable from start {self.start} (8-connected moves, no corner cutting)"
            )

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple[int, int]:
        """``(n_rows, n_cols)``."""
        return self.grid.shape

    @property
    def n_rows(self) -> int:
        return int(self.grid.shape[0])

    @property
    def n_cols(self) -> int:
        return int(self.grid.shape[1])

    @property
    def n_states(self) -> int:
        """Number of cells ``h·v`` (the size of the env's observation space)."""
        return int(self.grid.size)

    @property
    def free_cells(self) -> int:
        """Number of free (non-obstacle) cells: the map's size in every per-cell figure of the docs."""
        return int(self.grid.size - np.count_nonzero(self.grid))

    def in_bounds(self, cell: Cell) -> bool:
        return 0 <= cell[0] < self.n_rows and 0 <= cell[1] < self.n_cols

    def to_state(self, cell: Cell) -> int:
        """The env's observation for ``(row, col)``: the 0-based row-major index ``row·n_cols + col``."""
        row, col = cell
        if not self.in_bounds(cell):
            raise ValueError(f"cell {cell} is off the map of shape {self.shape}")
        return int(row) * self.n_cols + int(col)

    def to_cell(self, state: int) -> Cell:
        """Inverse of :meth:`to_state`."""
        if not 0 <= int(state) < self.n_states:
            raise ValueError(f"state {state} is outside [0, {self.n_states})")
        row, col = divmod(int(state), self.n_cols)
        return row, col

    @property
    def start_state(self) -> int:
        return self.to_state(self.start)

    @property
    def goal_state(self) -> int:
        return self.to_state(self.goal)

    # Paper eq. (3): cells are numbered 1..h·v "from bottom to top and left to right", with
    # x the column (abscissa, 1 = left) and y the row counted from the bottom (ordinate, 1 = bottom).
    # Eq. (3) divides by h because the paper's maps are square; the bijection that also holds for
    # h != v divides by the column height v, which is what these helpers do.
    def cell_number(self, x: int, y: int) -> int:
        """Paper eq. (3): the 1-based cell number of abscissa ``x`` and ordinate ``y`` (both 1-based)."""
        if not (1 <= x <= self.n_cols and 1 <= y <= self.n_rows):
            raise ValueError(f"(x, y) = ({x}, {y}) is off the map: 1 <= x <= {self.n_cols}, 1 <= y <= {self.n_rows}")
        return (x - 1) * self.n_rows + y

    def cell_coords(self, number: int) -> tuple[int, int]:
        """Paper eq. (3): ``x_c = ceil(c / v)``, ``y_c = mod(c, v)`` or ``v`` when the remainder is 0."""
        v = self.n_rows
        if not 1 <= number <= self.n_states:
            raise ValueError(f"cell number {number} is outside [1, {self.n_states}]")
        x = -(-number // v)
        y = number % v or v
        return x, y

    def xy_to_cell(self, x: int, y: int) -> Cell:
        """Paper coordinates (1-based, y up) to ``(row, col)`` (0-based, row 0 at the top)."""
        return self.n_rows - y, x - 1

    def cell_to_xy(self, cell: Cell) -> tuple[int, int]:
        """``(row, col)`` to the paper's ``(x, y)``."""
        return cell[1] + 1, self.n_rows - cell[0]

    # ------------------------------------------------------------------ misc
    def with_endpoints(self, start: Sequence[int] | None = None, goal: Sequence[int] | None = None) -> GridMap:
        """A copy with another start and/or goal."""
        return GridMap(
            self.grid,
            self.start if start is None else start,
            self.goal if goal is None else goal,
            name=self.name,
        )

    def to_text(self) -> str:
        """The map in the ``.txt`` format (round-trips through :meth:`from_text`)."""
        rows = []
        for r in range(self.n_rows):
            chars = [TXT_OBSTACLE if v else TXT_FREE for v in self.grid[r]]
            if r == self.start[0]:
                chars[self.start[1]] = TXT_START
            if r == self.goal[0]:
                chars[self.goal[1]] = TXT_GOAL
            rows.append("".join(chars))
        return "\n".join(rows) + "\n"

    def __repr__(self) -> str:
        return f"GridMap(name={self.name!r}, shape={self.shape}, start={self.start}, goal={self.goal})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GridMap):
            return NotImplemented
        return self.start == other.start and self.goal == other.goal and np.array_equal(self.grid, other.grid)

    def __hash__(self) -> int:
        return hash((self.grid.shape, self.grid.tobytes(), self.start, self.goal))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_text(cls, text: str, name: str = "grid", source: str = "<text>", **kwargs: Any) -> GridMap:
        """Parse the ``.txt`` format (see the module docstring)."""
        lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
        numbered = [(i + 1, ln.rstrip()) for i, ln in enumerate(lines) if not ln.lstrip().startswith(";")]
        while numbered and not numbered[0][1]:
            numbered.pop(0)
        while numbered and not numbered[-1][1]:
            numbered.pop()
        if not numbered:
            raise ValueError(f"{source}: the file holds no map (empty or only comments)")
        width = len(numbered[0][1])
        grid = np.zeros((len(numbered), width), dtype=np.uint8)
        starts: list[tuple[Cell, int]] = []
        goals: list[tuple[Cell, int]] = []
        for r, (lineno, line) in enumerate(numbered):
            if not line:
                raise ValueError(f"{source}, line {lineno}: blank line inside the map")
            if len(line) != width:
                raise ValueError(
                    f"{source}, line {lineno}: ragged row: {len(line)} characters, expected {width} like the first row"
                )
            for c, ch in enumerate(line):
                if ch == TXT_OBSTACLE:
                    grid[r, c] = 1
                elif ch == TXT_START:
                    starts.append(((r, c), lineno))
                elif ch == TXT_GOAL:
                    goals.append(((r, c), lineno))
                elif ch != TXT_FREE:
                    raise ValueError(
                        f"{source}, line {lineno}, column {c + 1}: unknown character {ch!r} "
                        f"(use '#' obstacle, '.' free, 'S' start, 'G' goal)"
                    )
        start = kwargs.pop("start", None)
        goal = kwargs.pop("goal", None)
        start = _pick_endpoint(starts, start, "start", TXT_START, source)
        goal = _pick_endpoint(goals, goal, "goal", TXT_GOAL, source)
        return cls(grid, start, goal, name=name, source=source, **kwargs)

    @classmethod
    def from_file(
        cls,
        path: PathLike,
        start: Sequence[int] | None = None,
        goal: Sequence[int] | None = None,
        scen: PathLike | None = None,
        index: int = 0,
        name: str | None = None,
        **kwargs: Any,
    ) -> GridMap:
        """Load a map, choosing the format by suffix (``.txt``, ``.map``, ``.npy``, ``.png``).

        :param path: the map file.
        :param start: ``(row, col)``; overrides the file's ``S`` (required for ``.npy``/``.png``,
            and for ``.map`` without ``scen``).
        :param goal: ``(row, col)``; as ``start``.
        :param scen: a MovingAI ``.scen`` file (only with ``.map``): take start and goal from it.
        :param index: the 0-based row of the scenario (after the ``version`` line).
        :param name: label; defaults to the file's stem.
        """
        p = Path(path)
        label = name if name is not None else p.stem
        source = str(p)
        if not p.is_file():
            raise ValueError(f"{source}: no such map file")
        suffix = p.suffix.lower()
        if scen is not None and suffix != ".map":
            raise ValueError(f"{source}: scen= is only meaningful for MovingAI .map files")
        if suffix == ".txt":
            endpoints = {k: v for k, v in (("start", start), ("goal", goal)) if v is not None}
            return cls.from_text(read_text(p), name=label, source=source, **endpoints, **kwargs)
        if suffix == ".map":
            grid = read_movingai_map(p)
            if scen is not None:
                if start is not None or goal is not None:
                    raise ValueError(f"{source}: give either scen= or start=/goal=, not both")
                start, goal = read_scen_row(Path(scen), index, p.name, grid.shape)
        elif suffix == ".npy":
            try:
                grid = np.load(p, allow_pickle=False)
            except (ValueError, OSError) as exc:
                raise ValueError(f"{source}: not a readable .npy array: {exc}") from None
            _check_binary(grid, source)
        elif suffix == ".png":
            grid = read_png(p)
        else:
            raise ValueError(f"{source}: unknown map format {p.suffix!r}; expected .txt, .map, .npy or .png")
        start, goal = _need(start, "start", source), _need(goal, "goal", source)
        return cls(grid, start, goal, label, source=source, **kwargs)

    @classmethod
    def random(
        cls,
        size: int | tuple[int, int] = 20,
        obstacle_density: float = 0.25,
        seed: int | None = None,
        max_tries: int = 1000,
    ) -> GridMap:
        """A random map with start at the top-left and goal at the bottom-right corner, always solvable.

        Obstacles are drawn i.i.d. with probability ``obstacle_density``; maps whose goal is
        unreachable are redrawn from the same generator, so a seed always gives the same map.
        """
        pair = (
            (size, size)
            if isinstance(size, int | np.integer)
            else tuple(size)
            if isinstance(size, tuple | list)
            else ()
        )
        whole = all(isinstance(n, int | np.integer) and not isinstance(n, bool) for n in pair)
        if len(pair) != 2 or not whole or min(pair) < 2:
            raise ValueError(f"size must be at least 2 × 2: an integer or a (rows, cols) pair of them, got {size!r}")
        rows, cols = pair
        if not 0.0 <= obstacle_density < 1.0:
            raise ValueError(f"obstacle_density must be in [0, 1), got {obstacle_density}")
        rng = np.random.default_rng(check_seed(seed, bounded=False))
        start, goal = (0, 0), (int(rows) - 1, int(cols) - 1)
        for _ in range(max_tries):
            grid = (rng.random((int(rows), int(cols))) < obstacle_density).astype(np.uint8)
            grid[start] = grid[goal] = 0
            candidate = cls(grid, start, goal, name=f"random{rows}x{cols}", check_reachable=False)
            if np.isfinite(shortest_path(candidate)[0]):
                return candidate
        raise ValueError(
            f"no solvable {rows}×{cols} map with obstacle_density={obstacle_density} in {max_tries} draws; "
            "lower the density"
        )


def _pick_endpoint(found: list[tuple[Cell, int]], given: Any, what: str, char: str, source: str) -> Any:
    if given is not None:
        return given
    if not found:
        raise ValueError(f"{source}: no {what} cell ({char!r}) in the map, and no {what}= given")
    if len(found) > 1:
        lines = ", ".join(str(ln) for _, ln in found)
        raise ValueError(f"{source}: {len(found)} {what} cells ({char!r}) on lines {lines}; expected one")
    return found[0][0]


def _need(value: Any, what: str, source: str) -> Any:
    if value is None:
        raise ValueError(f"{source}: this format stores no {what}; pass {what}=(row, col)")
    return value


def builtin_map_name(text: object) -> str | None:
    """The :data:`BUILTIN_MAP_NAMES` entry ``text`` names, in any case (``"s20"`` → ``"S20"``); None
    if it names none."""
    if isinstance(text, str) and text.upper() in BUILTIN_MAP_NAMES:
        return text.upper()
    return None


def builtin_map_path(name: str) -> Path:
    """Path of a map shipped with the package (one of :data:`BUILTIN_MAP_NAMES`)."""
    from importlib.resources import files

    p = Path(str(files("sb3_iql.maps_data").joinpath(f"{name}.txt")))
    if not p.is_file():
        raise ValueError(f"no built-in map {name!r}; available: {', '.join(builtin_map_names())}")
    return p


def builtin_map_names() -> list[str]:
    """:data:`BUILTIN_MAP_NAMES` as a list (a test checks they are the shipped files)."""
    return list(BUILTIN_MAP_NAMES)


def load_builtin_map(name: str) -> GridMap:
    """A map shipped with the package, by name."""
    return GridMap.from_file(builtin_map_path(name), name=name)
