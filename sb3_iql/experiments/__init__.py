"""``sb3-iql compare`` and what it is made of: the names it shares with its reports, cells (one run of
a map, algorithm, variant, distance and seed), the results store and its record checks, workers,
the machine summary, the runner, reports and figures.

Layer 10 of 12: may import every layer up to ``baselines``.
"""
