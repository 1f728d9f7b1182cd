"""Maps that change: validated change schedules, the named schedules, and the adapter that keeps a
Q-table in step with a changed map (what a change makes stale, re-planning with PACO).

Layer 5 of 12: may import ``utils``, ``grid``, ``engine`` and ``paco``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_iql.utils.lazy import lazy_package

if TYPE_CHECKING:
    from sb3_iql.changing.adapter import MapAdapter, NoticingAdapter, TellingAdapter, map_adapter
    from sb3_iql.changing.changes import MapChange, MapSchedule
    from sb3_iql.changing.schedules import named_schedule

lazy_package(
    __name__,
    {
        "sb3_iql.changing.changes": (
            "MapChange",
            "MapSchedule",
        ),
        "sb3_iql.changing.schedules": ("named_schedule",),
        "sb3_iql.changing.adapter": ("MapAdapter", "NoticingAdapter", "TellingAdapter", "map_adapter"),
    },
    globals(),
)

__all__ = [
    "MapAdapter",
    "MapChange",
    "MapSchedule",
    "NoticingAdapter",
    "TellingAdapter",
    "map_adapter",
    "named_schedule",
]
