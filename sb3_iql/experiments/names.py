"""Names shared by the compare runner and its reports."""

from __future__ import annotations

from typing import Any

from sb3_iql.grid.maps import BUILTIN_MAP_NAMES

MAPS = BUILTIN_MAP_NAMES
VARIANT_NAMES = {"a": "Q-learning", "b": "QL + PACO", "c": "QL + UCH", "d": "IQL"}
#: the ablation's parts that are not paper variants (sb3_iql.iql.variants.ABLATION, docs/variants.md)
VARIANT_NAMES |= {
    "bound": "QL + octile bound (no PACO)",
    "path": "QL + PACO's path (no bound)",
    "colony": "QL + colony bound + PACO",
    "d-paper-uch": "QL + PACO + paper UCH",
}
#: the learners that plan on their own model (sb3_iql.iql.variants.PLANNING, docs/planning.md)
VARIANT_NAMES |= {"d-planning": "IQL + planning", "bound-planning": "QL + octile bound + planning"}
#: the variants that take compare's --distances (the ablation's parts carry their own)
DISTANCE_VARIANTS = ("c", "d")
DEEP = ("dqn", "ppo")
#: algorithms whose d counts something other than Q-learning episodes (QMABC: colony iterations)
PLANNERS = ("qmabc",)
#: ``compare --exploration``: every tabular learner's ε schedule (``native``: each method's own)
EXPLORATIONS = ("native", "zero", "decay")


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


def baselines() -> dict[str, Any]:
    """The literature baselines registry, if :mod:`sb3_iql.baselines` is importable (else empty)."""
    try:
        from sb3_iql.baselines import BASELINES
    except Exception:  # optional part of the package
        return {}
    return dict(BASELINES)
