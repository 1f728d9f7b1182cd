"""The raster world: the move model, GridMap and its loaders, map generators, map files named on the
command line, A* / Dijkstra (to *measure* paths, not to learn them) and closed-form value bounds.

Layer 2 of 12: may import ``sb3_iql.utils``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sb3_iql.utils.lazy import lazy_package

if TYPE_CHECKING:
    from sb3_iql.grid.astar import cost_to_go, shortest_path
    from sb3_iql.grid.mapgen import maze
    from sb3_iql.grid.maps import GridMap, load_builtin_map

lazy_package(
    __name__,
    {
        "sb3_iql.grid.maps": (
            "GridMap",
            "load_builtin_map",
        ),
        "sb3_iql.grid.astar": (
            "cost_to_go",
            "shortest_path",
        ),
        "sb3_iql.grid.mapgen": ("maze",),
    },
    globals(),
)

__all__ = ["GridMap", "cost_to_go", "load_builtin_map", "maze", "shortest_path"]
