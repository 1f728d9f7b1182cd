"""The raster world: the move model, GridMap and its loaders, map generators, map files named on the
command line, A* / Dijkstra (to *measure* paths, not to learn them) and closed-form value bounds.

Layer 2 of 12: may import ``sb3_iql.utils``.
"""
