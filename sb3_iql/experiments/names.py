"""Names shared by the compare runner and its reports."""

from __future__ import annotations

from typing import Any

from sb3_iql.grid.maps import BUILTIN_MAP_NAMES
from sb3_iql.iql.variants import EXPLORATIONS as _EXPLORATIONS
from sb3_iql.iql.variants import LABELS, VARIANTS

MAPS = BUILTIN_MAP_NAMES
#: variant name → row label: the paper's a–d, the ablation's parts, the planning learners (sb3_iql.iql.variants)
VARIANT_NAMES = LABELS
#: the variants that take compare's --distances, c and d (the ablation's parts carry their own)
DISTANCE_VARIANTS = tuple(v for v, (_, shaping) in VARIANTS.items() if shaping is not None)
DEEP = ("dqn", "ppo")
#: algorithms whose d counts something other than Q-learning episodes (QMABC: colony iterations)
PLANNERS = ("qmabc",)
#: ``compare --exploration``: every tabular learner's ε schedule (``native``: each method's own)
EXPLORATIONS = tuple(_EXPLORATIONS)


def cell_label(algo: str, variant: str, distance: str) -> str:
    """A cell's row label: ``"d) IQL [chebyshev]"``, ``"FIQL (re-impl.)"``, ``"DQN"``.

    :raises KeyError: an ``iql`` cell of an unknown variant.
    """
    if algo == "iql":
        return f"{variant}) {VARIANT_NAMES[variant]}" + (f" [{distance}]" if distance != "-" else "")
    return algo.upper() if algo in DEEP else algo.upper() + " (re-impl.)"


def map_order(name: str) -> tuple[int, str]:
    """Sort key of map names: the built-in maps in size order, then map files by name."""
    return (MAPS.index(name), "") if name in MAPS else (len(MAPS), name)


def map_group(name: str) -> str:
    """The figure ``sb3-iql plot`` draws a map in: the paper's maps together (``"paper"``), maps that change
    together (``"changing"``: ``S30:block-path``), each map file with its scenarios (its name before ``#``:
    ``arena`` for ``arena#0``, ``arena#3``)."""
    if name in MAPS:
        return "paper"
    if ":" in name:
        return "changing"
    stem = name.split("#", 1)[0]
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in stem) or "map"


def baselines() -> dict[str, Any]:
    """The literature baselines registry (:mod:`sb3_iql.baselines`, a lower layer; imported on first use,
    so naming a cell does not load torch)."""
    from sb3_iql.baselines import BASELINES

    return dict(BASELINES)
