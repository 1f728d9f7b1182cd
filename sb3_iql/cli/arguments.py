"""Argument types and the parser of the ``sb3-iql`` commands: every bad value is one line, exit code 2."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import NoReturn

from sb3_iql.grid.maps import BUILTIN_MAP_NAMES, builtin_map_name


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line, ``<prog>: error: <message>``, and exit code 2
    (argparse prints the whole usage first; ``--help`` still shows it)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def fail(message: str, prog: str = "sb3-iql") -> int:
    """Print ``<prog>: error: <message>`` (its first line) to stderr; the exit code 2."""
    print(f"{prog}: error: {str(message).splitlines()[0] if message else 'failed'}", file=sys.stderr)
    return 2


def positive_int(text: str) -> int:
    """An ``int`` ≥ 1 (``1_000`` and ``1e5`` are fine: they are integers)."""
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        try:
            number = float(text)
        except ValueError:
            number = float("nan")
        value = int(number) if number.is_integer() else 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def _at_most(value: int, high: int, what: str, text: str) -> int:
    if value > high:
        raise argparse.ArgumentTypeError(f"must be at most {what}, got {text!r}")
    return value


def budget(text: str) -> int:
    """A step budget: a positive integer of at most :data:`~sb3_iql.utils.checks.MAX_TIMESTEPS`."""
    from sb3_iql.utils.checks import MAX_TIMESTEPS

    return _at_most(positive_int(text), MAX_TIMESTEPS, f"{MAX_TIMESTEPS:.0e} steps", text)


def seed_count(text: str) -> int:
    """A number of seeds: a positive integer of at most :data:`~sb3_iql.utils.checks.MAX_SEEDS`."""
    from sb3_iql.utils.checks import MAX_SEEDS

    return _at_most(positive_int(text), MAX_SEEDS, f"{MAX_SEEDS:,} seeds (5,000 times the paper's 20)", text)


def non_negative_int(text: str) -> int:
    """An ``int`` ≥ 0."""
    return 0 if text.strip() in ("0", "-0") else positive_int(text)


def seed(text: str) -> int:
    """A seed: an integer in ``[0, 2**32 - 1]`` (:data:`~sb3_iql.utils.checks.MAX_SEED`)."""
    from sb3_iql.utils.checks import MAX_SEED, SEED_BOUND

    return _at_most(non_negative_int(text), MAX_SEED, SEED_BOUND, text)


def positive_float(text: str) -> float:
    """A finite ``float`` > 0."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def env_id(value: str) -> str:
    """An env id, a built-in map name (S10/S20/S30) or a map file."""
    import gymnasium as gym

    name = builtin_map_name(value)
    if name is not None:
        return f"Grid{name}-v0"
    if value in gym.registry or Path(value).is_file():
        return value
    grid_ids = sorted(k for k in gym.registry if k.startswith("Grid"))
    names = "/".join(BUILTIN_MAP_NAMES)
    raise argparse.ArgumentTypeError(
        f"unknown env {value!r}; use one of {', '.join(grid_ids)}, {names}, a gymnasium id or a map file"
    )


def cell(text: str) -> tuple[int, int]:
    """``R,C``: a map cell (0-based row, column)."""
    from sb3_iql.grid.map_files import parse_cell

    try:
        return parse_cell(text, "the cell")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def indices(text: str) -> list[int]:
    """``0,3,5-7``: 0-based scenario rows."""
    from sb3_iql.grid.map_files import parse_indices

    try:
        return parse_indices(text, "the scenario indices")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def learner_options(parser: argparse.ArgumentParser | argparse._ArgumentGroup, variant: str) -> None:
    """``--variant`` (default ``variant``), ``--distance``, ``--preset``, ``--seed`` and ``--stop-rule``: the
    tabular learner's options of ``sb3-iql train`` and ``sb3-iql suite``."""
    from sb3_iql.engine.settings import CONVERGENCE_RULES
    from sb3_iql.iql.uch import DISTANCES
    from sb3_iql.iql.variants import CLI_VARIANTS, PRESETS, VARIANTS

    parser.add_argument(
        "--variant", choices=CLI_VARIANTS, default=variant, metavar="VARIANT",
        help="default: IQL's defaults (the octile bound + potential UCH + exact planning on its own model; not "
        "in the paper); d: the paper's IQL (PACO warm start + UCH, model-free); a: plain Q-learning; b, c: the "
        "paper's other variants; also " + ", ".join(v for v in CLI_VARIANTS if v not in ("default", *VARIANTS))
        + f" (docs/variants.md); default: {variant}",
    )  # fmt: skip
    parser.add_argument("--distance", choices=DISTANCES, default=None)
    parser.add_argument("--preset", choices=tuple(PRESETS), default=None, help="docs/paper.md")
    parser.add_argument("--seed", type=seed, default=0)
    parser.add_argument(
        "--stop-rule", choices=CONVERGENCE_RULES, default=None,
        help="settled: greedy path unchanged and consistent; paper: the paper's d (default: the model's "
        "convergence_rule, settled unless --preset paper)",
    )  # fmt: skip
