"""Maps that change: a validated schedule of cells that become blocked or free (pure numpy).

A :class:`MapSchedule` is a base map and a sequence of :class:`MapChange`\\ s. Change ``k`` (0-based)
turns *map version* ``k`` into version ``k + 1`` (version 0 is the base map). A change never
happens inside an episode, so the tabular state (the agent's cell) stays Markov: it applies at the
start of an episode, either

* ``at_episode=E``: the episode that starts after ``E`` episodes have ended (terminated or
  truncated; an episode abandoned by an early ``reset()`` does not count), or
* ``at_step=T``: the first episode that starts after at least ``T`` steps in total (any episode,
  finished or not) — a change "at a given step, applied at the next episode boundary".

A schedule uses one kind of trigger, in strictly increasing order. Every version is checked when the
schedule is built: cells on the map, a blocked cell free before its change (and a freed cell an
obstacle), start and goal never blocked, the goal reachable from the start (8-connected moves,
no corner cutting). Errors name the change and the cell.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_iql.grid.astar import shortest_path
from sb3_iql.grid.maps import Cell, GridMap

__all__ = ["MapChange", "MapSchedule"]


def _cells(value: Iterable[Any], what: str) -> tuple[Cell, ...]:
    out: list[Cell] = []
    for item in value:
        try:
            row, col = item
            if int(row) != row or int(col) != col or isinstance(row, bool) or isinstance(col, bool):
                raise TypeError
        except (TypeError, ValueError):
            raise ValueError(f"{what}: every cell must be a (row, col) pair of integers, got {item!r}") from None
        cell = (int(row), int(col))
        if cell in out:
            raise ValueError(f"{what}: cell {cell} is listed twice")
        out.append(cell)
    return tuple(out)


#: the latest trigger a change may have: the engines count episodes and steps in int64, and
#: :meth:`MapSchedule.pause_points` uses a quarter of its range as "never"
MAX_TRIGGER = int(np.iinfo(np.int64).max // 8)


def _trigger(value: Any, what: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{what} must be a positive integer, got {value!r}")
    if value > MAX_TRIGGER:
        raise ValueError(f"{what} must be at most {MAX_TRIGGER:,} (a count the engines can hold), got {value!r}")
    return int(value)


@dataclass(frozen=True)
class MapChange:
    """Cells that become obstacles (``block``) or free (``free``) at one episode boundary.

    :param block: cells ``(row, col)`` that become obstacles.
    :param free: obstacle cells that become free.
    :param at_episode: apply at the start of the episode that begins after this many episodes ended.
    :param at_step: apply at the start of the first episode that begins after this many steps.
    :param label: a short description (plots, docs).
    """

    block: Sequence[Cell] = ()
    free: Sequence[Cell] = ()
    at_episode: int | None = None
    at_step: int | None = None
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "block", _cells(self.block, "MapChange block"))
        object.__setattr__(self, "free", _cells(self.free, "MapChange free"))
        object.__setattr__(self, "at_episode", _trigger(self.at_episode, "MapChange at_episode"))
        object.__setattr__(self, "at_step", _trigger(self.at_step, "MapChange at_step"))
        if (self.at_episode is None) == (self.at_step is None):
            raise ValueError(
                f"a MapChange needs exactly one trigger, at_episode=E or at_step=T; got {self.at_episode!r}, "
                f"{self.at_step!r}"
            )
        if not self.block and not self.free:
            raise ValueError("a MapChange must block or free at least one cell")
        both = sorted(set(self.block) & set(self.free))
        if both:
            raise ValueError(f"MapChange: cell {both[0]} is both blocked and freed")

    @property
    def trigger(self) -> tuple[str, int]:
        """``("episode", E)`` or ``("step", T)``."""
        if self.at_episode is not None:
            return "episode", self.at_episode
        assert self.at_step is not None
        return "step", self.at_step

    def as_dict(self) -> dict[str, Any]:
        kind, when = self.trigger
        out: dict[str, Any] = {f"at_{kind}": when, "block": [list(c) for c in self.block]}
        out["free"] = [list(c) for c in self.free]
        if self.label:
            out["label"] = self.label
        return out


class MapSchedule:
    """A base map and the changes that turn it into versions ``1 .. len(changes)``.

    :param base: version 0.
    :param changes: the changes, triggers strictly increasing, all ``at_episode`` or all ``at_step``.
    :param name: a label (``"block-path"``); the versions are named ``"{base.name}~v{k}"``.
    :param connectivity: the moves (8 or 4) of the env it runs on: every version must leave the
        goal reachable with them, and :attr:`optimal_lengths` are measured with them. A
        :class:`~sb3_iql.GridEnv` of the other connectivity uses :meth:`for_connectivity`.
    :raises ValueError: one line naming the change (0-based) and the cell or trigger at fault.
    """

    def __init__(self, base: GridMap, changes: Sequence[MapChange], name: str = "", connectivity: int = 8) -> None:
        if not isinstance(base, GridMap):
            raise ValueError(f"MapSchedule needs a GridMap as its base, got {type(base).__name__}")
        if isinstance(changes, MapChange | str) or not isinstance(changes, Iterable):
            raise ValueError(f"MapSchedule changes must be a list of MapChange, got {changes!r:.60}")
        if connectivity not in (4, 8):
            raise ValueError(f"MapSchedule connectivity must be 4 or 8, got {connectivity!r}")
        self.connectivity = int(connectivity)
        changes = tuple(changes)
        if not changes:
            raise ValueError("a MapSchedule needs at least one MapChange")
        for k, change in enumerate(changes):
            if not isinstance(change, MapChange):
                raise ValueError(f"change {k}: expected a MapChange, got {type(change).__name__}")
        kinds = {c.trigger[0] for c in changes}
        if len(kinds) > 1:
            raise ValueError("a MapSchedule uses one kind of trigger: all at_episode or all at_step")
        whens = [c.trigger[1] for c in changes]
        for k in range(1, len(whens)):
            if whens[k] <= whens[k - 1]:
                raise ValueError(
                    f"change {k}: its trigger {whens[k]} must come after change {k - 1}'s ({whens[k - 1]})"
                )
        self.base = base
        self.changes = changes
        self.name = name
        self.kind = kinds.pop()
        self.versions: tuple[GridMap, ...] = self._build_versions()
        #: A*'s optimal length of every version (with :attr:`connectivity`'s moves), for measurement
        self.optimal_lengths = tuple(shortest_path(v, connectivity=self.connectivity)[0] for v in self.versions)

    def for_connectivity(self, connectivity: int) -> MapSchedule:
        """This schedule for an env of ``connectivity`` moves (itself if it already is)."""
        if connectivity == self.connectivity:
            return self
        return MapSchedule(self.base, self.changes, self.name, connectivity)

    def _build_versions(self) -> tuple[GridMap, ...]:
        base = self.base
        grid = base.grid.copy()
        out = [base]
        for k, change in enumerate(self.changes):
            where = f"change {k} ({change.trigger[0]} {change.trigger[1]})"
            for cell in (*change.block, *change.free):
                if not base.in_bounds(cell):
                    raise ValueError(f"{where}: cell {cell} is off the map of shape {base.shape}")
            for cell in change.block:
                if cell in (base.start, base.goal):
                    what = "start" if cell == base.start else "goal"
                    raise ValueError(f"{where}: cannot block the {what} {cell}")
                if grid[cell]:
                    raise ValueError(f"{where}: cell {cell} is already an obstacle in version {k}")
            for cell in change.free:
                if not grid[cell]:
                    raise ValueError(f"{where}: cell {cell} is already free in version {k}")
            for cell in change.block:
                grid[cell] = 1
            for cell in change.free:
                grid[cell] = 0
            version = GridMap(grid, base.start, base.goal, check_reachable=False)
            if not math.isfinite(shortest_path(version, connectivity=self.connectivity)[0]):
                raise ValueError(
                    f"{where} makes the goal {base.goal} unreachable from the start {base.start} "
                    f"({self.connectivity}-connected moves, no corner cutting)"
                )
            out.append(GridMap(grid.copy(), base.start, base.goal, name=f"{base.name}~v{k + 1}", check_reachable=False))
        return tuple(out)

    # ------------------------------------------------------------------ when
    @property
    def n_versions(self) -> int:
        return len(self.versions)

    def reached(self, k: int, episodes_done: int, steps_done: int) -> bool:
        """Whether change ``k`` is due for an episode starting after these counts."""
        kind, when = self.changes[k].trigger
        return (episodes_done if kind == "episode" else steps_done) >= when

    def version_at(self, version: int, episodes_done: int, steps_done: int) -> int:
        """The version an episode starting now runs on, from the current ``version`` (changes only go
        forward; several may be due at once)."""
        v = version
        while v < len(self.changes) and self.reached(v, episodes_done, steps_done):
            v += 1
        return v

    def pause_points(self, version: int, episodes_done: int, steps_done: int) -> tuple[int, int]:
        """``(episodes, steps)`` *more* after which the next change is due (a huge number for the kind
        not used, or when no change is left): what an engine that steps the tables itself waits for."""
        big = np.iinfo(np.int64).max // 4
        if version >= len(self.changes):
            return big, big
        kind, when = self.changes[version].trigger
        if kind == "episode":
            return max(0, when - episodes_done), big
        return big, max(0, when - steps_done)

    # ------------------------------------------------------------------ what
    def diff(self, old: int, new: int) -> tuple[list[Cell], list[Cell]]:
        """``(blocked, freed)`` cells between versions ``old`` and ``new``."""
        a, b = self.versions[old].grid, self.versions[new].grid
        blocked = [(int(r), int(c)) for r, c in zip(*np.nonzero((a == 0) & (b != 0)), strict=True)]
        freed = [(int(r), int(c)) for r, c in zip(*np.nonzero((a != 0) & (b == 0)), strict=True)]
        return blocked, freed

    def as_dict(self) -> dict[str, Any]:
        """The schedule as plain data (the base map by content digest)."""
        digest = hashlib.sha256(self.base.grid.tobytes() + repr((self.base.start, self.base.goal)).encode())
        out = {
            "name": self.name,
            "base": self.base.name,
            "base_digest": digest.hexdigest()[:16],
            "changes": [c.as_dict() for c in self.changes],
        }
        return out if self.connectivity == 8 else out | {"connectivity": self.connectivity}  # 8: the old digests

    @property
    def digest(self) -> str:
        """A short hash of :meth:`as_dict` (what enters a compare cell's id)."""
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def __repr__(self) -> str:
        triggers = ", ".join(f"{c.trigger[0]} {c.trigger[1]}" for c in self.changes)
        return f"MapSchedule({self.name or 'unnamed'!r} on {self.base.name}: {len(self.changes)} changes at {triggers})"
