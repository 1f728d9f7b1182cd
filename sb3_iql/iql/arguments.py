"""The checks of :class:`~sb3_iql.IQL`'s constructor arguments, each a one-line ``ValueError`` naming the
argument, in the order the constructor makes them (the presets' resolution itself:
:meth:`~sb3_iql.iql.settings.IQLSettings.resolve`)."""

from __future__ import annotations

import numbers
import warnings
from typing import Any

from sb3_iql.engine.planning import check_planning_method, effective_planning_steps
from sb3_iql.engine.settings import CONVERGENCE_RULES
from sb3_iql.iql.adaptive import check_map_changes
from sb3_iql.iql.settings import DEFAULTS
from sb3_iql.iql.variants import check_variant_args, resolve_q_init
from sb3_iql.utils.checks import check_count, check_seed, check_tolerance


def check_unit(name: str, value: float, low_open: bool = False) -> None:
    """``value`` is a real number in [0, 1] (``low_open``: in (0, 1])."""
    real = isinstance(value, numbers.Real) and not isinstance(value, bool)
    ok = real and ((0.0 < value <= 1.0) if low_open else (0.0 <= value <= 1.0))
    if not ok:
        interval = "(0, 1]" if low_open else "[0, 1]"
        raise ValueError(f"{name} must be a number in {interval}, got {value!r}")


def check_planning(settings: dict[str, Any]) -> None:
    """The resolved ``planning_steps``, ``planning_threshold`` and ``planning_method``."""
    effective_planning_steps(settings["planning_steps"], True)  # one-line error for a bad value
    check_planning_method(settings["planning_method"])
    check_tolerance(settings["planning_threshold"], "planning_threshold")


def check_settings(settings: dict[str, Any], learning_starts: int, stats_window_size: int, seed: int | None) -> None:
    """The resolved learning rate, γ, ε schedule and convergence settings, and the counts and seed."""
    learning_rate = settings["learning_rate"]
    if not callable(learning_rate):
        check_unit("learning_rate (α)", learning_rate, low_open=True)
    check_unit("gamma", settings["gamma"])
    for name in ("exploration_initial_eps", "exploration_final_eps", "exploration_fraction"):
        check_unit(name, settings[name])
    if settings["exploration_decay"] is not None:
        check_unit("exploration_decay", settings["exploration_decay"], low_open=True)
    check_count(learning_starts, "learning_starts", 0)
    check_count(settings["convergence_window"], "convergence_window")
    check_count(stats_window_size, "stats_window_size")
    check_seed(seed)
    rule = settings["convergence_rule"]
    if rule not in CONVERGENCE_RULES:
        raise ValueError(f"unknown convergence_rule {rule!r}; valid: {', '.join(CONVERGENCE_RULES)}")
    check_tolerance(settings["convergence_tolerance"], "convergence_tolerance")


def check_setup(env: Any, policy_kwargs: dict[str, Any] | None, device: Any, init_setup_model: bool) -> None:
    """What the table is built from: an env (unless loading), ``q_init`` outside ``policy_kwargs``, the CPU."""
    if policy_kwargs and "q_init" in policy_kwargs:
        raise ValueError("pass q_init to IQL(q_init=...), not in policy_kwargs")
    if env is None and init_setup_model:
        raise ValueError("IQL needs an env: IQL('GridS20-v0'), IQL(env=...), or IQL.load(path) for a saved model")
    if str(device) != "cpu" and str(device) != "auto":
        warnings.warn(f"IQL keeps its Q-table on the CPU (numpy view); device={device!r} is ignored", stacklevel=3)


def check_variant(
    settings: dict[str, Any], warm_start: Any, reward_shaping: Any, map_changes: Any, reopen_after: Any
) -> None:
    """The variant's arguments (warm start, shaping, UCH's) and what the learner does on a changing map."""
    s = settings
    check_variant_args(warm_start, reward_shaping, s["distance"], s["mu0"], s["uch_mode"], s["gamma"])
    check_map_changes(map_changes)
    _check_reopen_after(reopen_after)
    if reopen_after is not None and map_changes != "noticed":
        raise ValueError(
            f"reopen_after is the rule of a learner that notices changes: it needs map_changes='noticed', "
            f"got {map_changes!r} (a told learner is given every opening)"
        )


def _check_reopen_after(reopen_after: Any) -> None:
    if reopen_after is not None and (
        not isinstance(reopen_after, numbers.Integral) or isinstance(reopen_after, bool) or reopen_after < 1
    ):
        raise ValueError(f"reopen_after must be a positive number of episodes or None, got {reopen_after!r}")


def _integer(value: Any, low: int) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and int(value) >= low


def check_verbose(verbose: Any) -> None:
    """``verbose``: 0 (nothing), 1 (training logs), 2 (debug)."""
    if not _integer(verbose, 0):
        raise ValueError(f"verbose must be an integer >= 0 (0 none, 1 training logs, 2 debug), got {verbose!r:.60}")


def check_load_kwargs(kwargs: dict[str, Any], env: Any) -> dict[str, Any]:
    """The keyword arguments of ``IQL.load``, which SB3 sets on the loaded model as they are: each
    constructor argument among them checked as ``IQL(...)`` checks it (the same one-line messages),
    before anything is set. Returns them with ``q_init="optimistic"`` resolved against ``env``.

    A setting not given is not checked (it is the saved model's); so ``reopen_after`` is checked
    against ``map_changes`` only when both are given.
    """
    given = {k: v for k, v in kwargs.items() if k in DEFAULTS}
    settings = DEFAULTS | given
    check_planning(settings)
    counts: dict[str, Any] = {k: kwargs.get(k, d) for k, d in (("learning_starts", 0), ("stats_window_size", 100))}
    check_settings(settings, counts["learning_starts"], counts["stats_window_size"], kwargs.get("seed"))
    variant = {k: kwargs.get(k, "auto") for k in ("warm_start", "reward_shaping")}
    check_variant_args(**variant, **{k: settings[k] for k in ("distance", "mu0", "uch_mode", "gamma")})
    if "map_changes" in kwargs:
        check_map_changes(kwargs["map_changes"])
    _check_reopen_after(kwargs.get("reopen_after"))
    if "reopen_after" in kwargs and "map_changes" in kwargs:
        check_variant(settings, "auto", "auto", kwargs["map_changes"], kwargs["reopen_after"])
    if "verbose" in kwargs:
        check_verbose(kwargs["verbose"])
    if "keep_map_knowledge" in kwargs:
        check_flag(kwargs["keep_map_knowledge"], "keep_map_knowledge")
    out = dict(kwargs)
    if "q_init" in kwargs:
        out["q_init"] = resolve_q_init(kwargs["q_init"], env, settings["gamma"])
    return out


def check_flag(value: Any, name: str) -> None:
    """``value`` is True or False."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be True or False, got {value!r:.60}")


def check_learn_args(callback: Any, log_interval: Any) -> None:
    """``IQL.learn``'s ``callback`` (None, a ``BaseCallback``, a function ``(locals, globals) -> bool`` or a
    list of ``BaseCallback``) and ``log_interval`` (a positive number of episodes or None)."""
    from stable_baselines3.common.callbacks import BaseCallback

    items = callback if isinstance(callback, list) else [callback]
    for cb in items:
        ok = isinstance(cb, BaseCallback) or (not isinstance(callback, list) and (cb is None or callable(cb)))
        if not ok:
            raise ValueError(
                "callback must be None, a BaseCallback, a function (locals, globals) -> bool or a list of "
                f"BaseCallback, got {cb!r:.60}"
            )
    if log_interval is not None and not _integer(log_interval, 1):
        raise ValueError(
            f"log_interval must be a positive integer (episodes between log dumps) or None, got {log_interval!r:.60}"
        )
