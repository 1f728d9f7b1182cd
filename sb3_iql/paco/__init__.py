"""PACO, the paper's ant colony search (§3.1) behind IQL's warm start; its kernels are in
:mod:`sb3_iql.engine.colony`.

Layer 4 of 12: may import ``utils``, ``grid`` and ``engine``.
"""
