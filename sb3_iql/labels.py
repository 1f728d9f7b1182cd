"""Names shared by the compare runner and its reports."""

MAPS = ("S10", "S20", "S30")
VARIANT_NAMES = {"a": "Q-learning", "b": "QL + PACO", "c": "QL + UCH", "d": "IQL"}
DEEP = ("dqn", "ppo")
