"""Maps that change: validated change schedules, the named schedules, and the adapter that keeps a
Q-table in step with a changed map (what a change makes stale, re-planning with PACO).

Layer 5 of 12: may import ``utils``, ``grid``, ``engine`` and ``paco``.
"""
