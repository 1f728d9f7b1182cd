"""sb3-iql's version (as in pyproject.toml), here so any layer can read it."""

__version__ = "0.2.0"
