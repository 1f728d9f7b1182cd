"""Map files named on the command line: ``--map FILE [--start R,C --goal R,C]`` and ``--scen FILE --scen-index K``.

Any format :meth:`GridMap.from_file <sb3_iql.grid.maps.GridMap.from_file>` reads (``.txt``, ``.map``,
``.npy``, ``.png``). A map's name, which compare uses in cell keys, labels, summaries and plots, is
the file's stem (``arena``), and for a MovingAI scenario row the stem and the row's 0-based index
(``arena#3``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from sb3_iql.grid.maps import GridMap, read_scenarios


def parse_cell(text: str, what: str = "cell") -> tuple[int, int]:
    """``"R,C"`` → ``(R, C)``; ``ValueError`` naming ``what`` otherwise."""
    parts = text.replace(" ", "").split(",")
    try:
        row, col = (int(p) for p in parts)
    except ValueError:
        raise ValueError(f"{what} must be ROW,COL (two integers, 0-based, row 0 at the top), got {text!r}") from None
    if row < 0 or col < 0:
        raise ValueError(f"{what} must be ROW,COL with non-negative integers, got {text!r}")
    return row, col


def parse_indices(text: str, what: str = "--scen-index") -> list[int]:
    """``"0,3,5-7"`` → ``[0, 3, 5, 6, 7]`` (0-based, in the given order, no repeats)."""
    out: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        try:
            lo, _, hi = part.partition("-")
            span = range(int(lo), int(hi or lo) + 1)
        except ValueError:
            raise ValueError(f"{what} must be 0-based indices like 0,3,5-7, got {text!r}") from None
        if int(lo) < 0 or not span:
            raise ValueError(f"{what} must be 0-based indices like 0,3,5-7, got {text!r}")
        out += [i for i in span if i not in out]
    return out


def scenario_map_file(scen: Path, index: int) -> Path:
    """The map file row ``index`` of the scenario ``scen`` names, looked up next to it (one-line ``ValueError``)."""
    rows = read_scenarios(scen)
    if not 0 <= index < len(rows):
        raise ValueError(f"{scen}: scenario index {index} out of range: the file has {len(rows)} rows (0-based)")
    named = Path(rows[index]["map"])
    for candidate in (scen.parent / named, scen.parent / named.name):
        if candidate.is_file():
            return candidate
    raise ValueError(
        f"{scen}, line {rows[index]['line']}: its map {str(named)!r} is not next to the scenario file; pass --map FILE"
    )


def load_maps(
    map_file: str | Path | None,
    start: Sequence[int] | None = None,
    goal: Sequence[int] | None = None,
    scen: str | Path | None = None,
    indices: Sequence[int] = (0,),
) -> list[GridMap]:
    """The maps of ``--map``/``--start``/``--goal`` or ``--scen``/``--scen-index`` (one per index).

    :param map_file: the map file (with ``scen``: optional, default the map the scenario row names,
        looked up next to the scenario file).
    :param start: ``(row, col)``, overriding the file's start (needed for ``.npy``/``.png``/``.map``).
    :param goal: as ``start``.
    :param scen: a MovingAI ``.scen`` file: start and goal of each of ``indices`` from its rows.
    :param indices: 0-based scenario rows.
    :raises ValueError: one line naming the file (and line) or the argument.
    """
    if scen is None:
        if map_file is None:
            raise ValueError("give a map file: --map FILE (with --start R,C --goal R,C) or --scen FILE")
        return [GridMap.from_file(map_file, start=start, goal=goal)]
    if start is not None or goal is not None:
        raise ValueError("give either --scen (start and goal from the scenario) or --start/--goal, not both")
    scen = Path(scen)
    if not scen.is_file():
        raise ValueError(f"{scen}: no such scenario file")
    maps = []
    for k in indices:
        path = Path(map_file) if map_file is not None else scenario_map_file(scen, k)
        maps.append(GridMap.from_file(path, scen=scen, index=k, name=f"{path.stem}#{k}"))
    return maps
