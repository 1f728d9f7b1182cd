"""The command line: ``sb3-iql`` and its commands, their argument types, the demo, rl_zoo3 with IQL
registered, and the example files the docs name.

Layer 12 of 12 (the highest): may import every layer.
"""
