"""Small utilities with no sb3-iql imports: argument checks, output-path checks, run-time estimates, a
run's per-episode records in bounded memory (:mod:`sb3_iql.utils.episode_sample`), the packages'
names loaded on first use (:mod:`sb3_iql.utils.lazy`) and the version.

Layer 1 of 12 (the lowest): imports nothing of sb3_iql.
"""
