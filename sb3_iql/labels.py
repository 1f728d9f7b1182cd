"""Names shared by the compare runner and its reports."""

from __future__ import annotations

from typing import Any

MAPS = ("S10", "S20", "S30")
VARIANT_NAMES = {"a": "Q-learning", "b": "QL + PACO", "c": "QL + UCH", "d": "IQL"}
DEEP = ("dqn", "ppo")


def baselines() -> dict[str, Any]:
    """The literature baselines registry, if :mod:`sb3_iql.baselines` is importable (else empty)."""
    try:
        from sb3_iql.baselines import BASELINES
    except Exception:  # optional part of the package
        return {}
    return dict(BASELINES)
