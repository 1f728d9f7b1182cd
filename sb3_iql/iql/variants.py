"""The paper's variants a–d and its Table 7 preset, resolved into IQL's settings."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_iql.uch import DEFAULT_MU0

__all__ = ["DEFAULT_MU0", "PAPER_PRESET", "PRESETS", "VARIANTS"]

#: Paper Table 7 (α, γ, Q-table initialisation, μ0, distance); UCH in the paper's own form.
PAPER_PRESET: dict[str, Any] = {
    "learning_rate": 0.3,
    "gamma": 0.95,
    "q_init": 9.3397,
    "mu0": 0.016,
    "distance": "chebyshev",
    "uch_mode": "paper",
    "convergence_tolerance": 0.25,
}
PRESETS: dict[str, dict[str, Any]] = {"paper": PAPER_PRESET}

#: variant letter → (warm_start, reward_shaping), paper §4.2
VARIANTS: dict[str, tuple[str | None, str | None]] = {
    "a": (None, None),
    "b": ("paco", None),
    "c": (None, "uch"),
    "d": ("paco", "uch"),
}
WARM_STARTS = ("auto", "paco", None)
SHAPINGS = ("auto", "uch", None)


#: IQL's own defaults of the settings a preset can set (``None`` in the signature means "this")
DEFAULTS: dict[str, Any] = {
    "learning_rate": 0.3,
    "gamma": 0.99,
    "q_init": 0.0,
    "mu0": None,
    "distance": "euclidean",
    "uch_mode": "potential",
    "convergence_tolerance": 1e-3,
}


def resolve_settings(preset: str | None, **given: Any) -> dict[str, Any]:
    """Each setting: the caller's value if given (not None), else the preset's, else IQL's default."""
    if preset is not None and preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; valid: {', '.join(PRESETS)}")
    table = PRESETS[preset] if preset is not None else {}
    return {key: value if value is not None else table.get(key, DEFAULTS[key]) for key, value in given.items()}


def variant_kwargs(variant: str) -> dict[str, Any]:
    """``IQL`` keyword arguments of a paper variant ``"a"``–``"d"``."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; valid: {', '.join(VARIANTS)}")
    warm, shaping = VARIANTS[variant]
    return {"warm_start": warm, "reward_shaping": shaping}


def variant_letter(warm_start: bool, shaping: bool) -> str:
    return {(False, False): "a", (True, False): "b", (False, True): "c", (True, True): "d"}[(warm_start, shaping)]


def check_variant_args(
    warm_start: Any, reward_shaping: Any, distance: str, mu0: float | None, uch_mode: str, gamma: float
) -> None:
    """Clear errors for the PACO/UCH arguments of ``IQL``."""
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_iql.uch import MODES, check_distance

    if not (isinstance(warm_start, BaseCallback) or warm_start in WARM_STARTS):
        raise ValueError(f"warm_start must be 'auto', 'paco', None or a BaseCallback, got {warm_start!r}")
    from sb3_iql.uch import RewardShaping

    if not (reward_shaping in SHAPINGS or isinstance(reward_shaping, RewardShaping) or callable(reward_shaping)):
        raise ValueError(
            f"reward_shaping must be 'auto', 'uch', None, a RewardShaping or a factory, got {reward_shaping!r}"
        )
    check_distance(distance)
    if uch_mode not in MODES:
        raise ValueError(f"unknown uch_mode {uch_mode!r}; valid: {', '.join(MODES)}")
    if mu0 is not None and not (isinstance(mu0, int | float) and np.isfinite(mu0) and mu0 > 0):
        raise ValueError(f"mu0 must be a positive number, got {mu0!r}")
