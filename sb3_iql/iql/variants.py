"""The paper's variants a–d, its presets and ``q_init="optimistic"``, resolved into IQL's settings."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from sb3_iql.iql.uch import DEFAULT_MU0

__all__ = [
    "ABLATION",
    "BASELINE_EPSILON",
    "BASELINE_EXPLORATION",
    "CONVERGING_CHANGES",
    "DEFAULT_MU0",
    "EXPLORATIONS",
    "LABELS",
    "NO_EXPLORATION",
    "PAPER_PRESET",
    "PLANNING",
    "PRESETS",
    "VARIANTS",
    "inert_settings",
    "optimistic_q_init",
    "resolve_q_init",
    "reward_bounds",
]

#: The ε schedule of the literature baselines (:mod:`sb3_iql.baselines`): ε-greedy, ε_k = 0.5 · 0.99^k
#: after k episodes, no floor. The paper's preset uses it too (docs/paper.md, "ε-greedy").
BASELINE_EXPLORATION: dict[str, Any] = {
    "exploration_initial_eps": 0.5,
    "exploration_final_eps": 0.0,
    "exploration_decay": 0.99,
}
#: :data:`BASELINE_EXPLORATION` in words, for reports and help texts: ``"0.5 · 0.99^episode"``
BASELINE_EPSILON = (
    f"{BASELINE_EXPLORATION['exploration_initial_eps']} · {BASELINE_EXPLORATION['exploration_decay']}^episode"
)
#: ε = 0: a greedy learner that explores by optimism only (IQL's default; a decay of 0 stays 0)
NO_EXPLORATION: dict[str, Any] = {
    "exploration_initial_eps": 0.0,
    "exploration_final_eps": 0.0,
    "exploration_decay": None,
}
#: ``compare --exploration``: every tabular learner's ε schedule → its IQL arguments (``native``: each
#: method's own, IQL's ε = 0 and the baselines' :data:`BASELINE_EXPLORATION`)
EXPLORATIONS: dict[str, dict[str, Any]] = {"native": {}, "zero": NO_EXPLORATION, "decay": BASELINE_EXPLORATION}

#: The paper as literally as its text allows: Table 7 (α, γ, Q0, ρ0 = μ0, the convergence target,
#: the 10-episode window), the ε-greedy selection of §2.2, Steps 6–7's Q-table initialisation
#: (``mapping="bonus"``), Tables 3–5's UCH with §4.2's Chebyshev, and the paper's own d as the
#: stopping rule. Why each value: docs/paper.md.
PAPER_PRESET: dict[str, Any] = {
    "learning_rate": 0.3,
    "gamma": 0.95,
    "q_init": 9.3397,
    "mu0": 0.016,
    "distance": "chebyshev",
    "uch_mode": "paper",
    **BASELINE_EXPLORATION,
    "paco_kwargs": {"mapping": "bonus"},
    "convergence_window": 10,
    "convergence_tolerance": 0.25,
    "convergence_rule": "paper",
    "planning_steps": 0,  # the paper's learner is model-free
}
#: each change of ``"paper-converging"`` from ``"paper"`` → why (measured: docs/paper.md)
CONVERGING_CHANGES: dict[str, str] = {
    "mu0": (
        "π instead of Table 7's 0.016, so that μ(t) → 1 and the UCH step cost is the metric length itself, on "
        "the scale of the raw reward (eq. 2) that Q0 = 9.3397 and the bonus mapping's scale (PACO's path "
        "length) are in. With μ0 = 0.016 every step costs μ(t)·d ≈ 0.005, so Q0 = 9.3397 is ~1,800 steps' "
        "worth of optimism: variants c and d then converge in 0 of 10 seeds within 200k / 600k / 1.5M steps "
        "(plain Q-learning in 10 of 10) and only at 10× that budget (benchmarks/paper_presets.py, docs/paper.md)."
    ),
}
PAPER_CONVERGING: dict[str, Any] = {**PAPER_PRESET, "mu0": math.pi}
PRESETS: dict[str, dict[str, Any]] = {"paper": PAPER_PRESET, "paper-converging": PAPER_CONVERGING}

#: variant letter → (warm_start, reward_shaping), paper §4.2
VARIANTS: dict[str, tuple[str | None, str | None]] = {
    "a": (None, None),
    "b": ("paco", None),
    "c": (None, "uch"),
    "d": ("paco", "uch"),
}
#: the ablation of IQL's parts (docs/variants.md): name → what it is, and its IQL arguments. The
#: bound is the closed-form octile bound (sb3_iql.grid.bounds), "path" PACO's best path on a flat table.
ABLATION: dict[str, tuple[str, dict[str, Any]]] = {
    "a": ("Q-learning (no warm start, no shaping)", {"warm_start": None, "reward_shaping": None}),
    "bound": ("the octile bound alone, no PACO run", {"warm_start": "bound", "reward_shaping": None}),
    "path": (
        "PACO's path alone, no bound",
        {"warm_start": "paco", "reward_shaping": None, "paco_kwargs": {"mapping": "path"}},
    ),
    "b": ("bound + PACO (variant b)", {"warm_start": "paco", "reward_shaping": None}),
    "colony": (
        "bound tightened by the walls the colony saw + PACO",
        {"warm_start": "paco", "reward_shaping": None, "paco_kwargs": {"mapping": "colony"}},
    ),
    "d": ("bound + PACO + potential UCH (variant d, IQL)", {"warm_start": "paco", "reward_shaping": "uch"}),
    "d-paper-uch": (
        "PACO + the paper's UCH (Chebyshev, μ0 = 0.016); no bound exists under it",
        {"warm_start": "paco", "reward_shaping": "uch", "uch_mode": "paper", "distance": "chebyshev"},
    ),
}
WARM_STARTS = ("auto", "paco", "bound", None)
SHAPINGS = ("auto", "uch", None)


#: settings whose value is a dict: the caller's keys are merged over the preset's
MERGED = frozenset({"paco_kwargs"})


def inert_settings(settings: dict[str, Any]) -> dict[str, str]:
    """The settings of a model that change nothing it does, each with why (``get_settings()`` lists
    them all; ``IQL.inert_settings()`` these). Table 7's "convergence target" (0.25) is the settled
    rule's tolerance: under the paper's own stopping rule (``convergence_rule="paper"``: d, W equal
    successful episodes) nothing reads it, so ``preset="paper"`` stops at the same episode with any
    tolerance (tests/test_ablation.py)."""
    out = {}
    if settings.get("convergence_rule") == "paper":
        out["convergence_tolerance"] = (
            "read only by the settled rule; convergence_rule='paper' stops at the paper's d "
            "(W equal successful episodes), which has no tolerance"
        )
    return out


#: learners that plan on their own model (docs/planning.md): name → what it is, and its IQL arguments
PLANNING: dict[str, tuple[str, dict[str, Any]]] = {
    "default": (
        "IQL's defaults: the octile bound + potential UCH + the exact planner on its own model",
        {},
    ),
    "d-planning": (
        "IQL (variant d: PACO + UCH) + the exact planner on its own model",
        {"warm_start": "paco", "reward_shaping": "uch", "planning_steps": "all"},
    ),
    "bound-planning": (
        "the octile bound alone (no PACO run) + the same planning",
        {"warm_start": "bound", "reward_shaping": None, "planning_steps": "all"},
    ),
}


#: every variant's name (:data:`VARIANTS`, the :data:`ABLATION`'s other parts, :data:`PLANNING`) →
#: its row label in compare's tables (docs/variants.md), in table order
LABELS: dict[str, str] = {
    "a": "Q-learning",
    "b": "QL + PACO",
    "c": "QL + UCH",
    "d": "IQL",
    "bound": "QL + octile bound (no PACO)",
    "path": "QL + PACO's path (no bound)",
    "colony": "QL + colony bound + PACO",
    "d-paper-uch": "QL + PACO + paper UCH",
    "default": "IQL (defaults: bound + UCH + planning)",
    "d-planning": "IQL + planning",
    "bound-planning": "QL + octile bound + planning",
}


def variant_kwargs(variant: str) -> dict[str, Any]:
    """``IQL`` keyword arguments of a paper variant ``"a"``–``"d"``, an :data:`ABLATION` part or a
    :data:`PLANNING` learner."""
    if variant in VARIANTS:  # the paper's learners are model-free
        warm, shaping = VARIANTS[variant]
        return {"warm_start": warm, "reward_shaping": shaping, "planning_steps": 0}
    if variant in ABLATION:  # the parts of the paper's IQL, model-free
        return {**_copied(ABLATION[variant][1]), "planning_steps": 0}
    if variant in PLANNING:
        return _copied(PLANNING[variant][1])
    raise ValueError(f"unknown variant {variant!r}; valid: {', '.join({**VARIANTS, **ABLATION, **PLANNING})}")


def _copied(kwargs: dict[str, Any]) -> dict[str, Any]:
    return {k: dict(v) if isinstance(v, dict) else v for k, v in kwargs.items()}


#: the learners of the command line's ``--variant`` (``sb3-iql train``, ``sb3-iql suite``): IQL's defaults,
#: the paper's a-d, the ablation's parts and the other :data:`PLANNING` learners
CLI_VARIANTS = (
    "default",
    *VARIANTS,
    *(v for v in ABLATION if v not in VARIANTS),
    *(v for v in PLANNING if v != "default"),
)


def learner_kwargs(algo: str, variant: str, distance: str | None = None, preset: str | None = None) -> dict[str, Any]:
    """``IQL`` keyword arguments of the command line's ``--algo`` (``iql``; ``ql``: variant a, whatever
    ``variant`` says), ``--variant`` (:data:`CLI_VARIANTS`), ``--distance`` and ``--preset`` (None: not given)."""
    kwargs = variant_kwargs("a" if algo == "ql" else variant)
    if distance is not None:
        kwargs["distance"] = distance
    if preset is not None:
        kwargs["preset"] = preset
    return kwargs


def variant_letter(warm_start: bool, shaping: bool) -> str:
    return {(False, False): "a", (True, False): "b", (False, True): "c", (True, True): "d"}[(warm_start, shaping)]


def check_variant_args(
    warm_start: Any, reward_shaping: Any, distance: str, mu0: float | str | None, uch_mode: str, gamma: float
) -> None:
    """Clear errors for the PACO/UCH arguments of ``IQL``."""
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_iql.iql.uch import MODES, check_distance

    if not (isinstance(warm_start, BaseCallback) or warm_start in WARM_STARTS):
        raise ValueError(f"warm_start must be 'auto', 'paco', 'bound', None or a BaseCallback, got {warm_start!r}")
    from sb3_iql.iql.uch import RewardShaping

    if not (reward_shaping in SHAPINGS or isinstance(reward_shaping, RewardShaping) or callable(reward_shaping)):
        raise ValueError(
            f"reward_shaping must be 'auto', 'uch', None, a RewardShaping or a factory, got {reward_shaping!r}"
        )
    check_distance(distance)
    if uch_mode not in MODES:
        raise ValueError(f"unknown uch_mode {uch_mode!r}; valid: {', '.join(MODES)}")
    if mu0 is not None and mu0 != "auto" and not (isinstance(mu0, int | float) and np.isfinite(mu0) and mu0 > 0):
        raise ValueError(f"mu0 must be 'auto' or a positive number, got {mu0!r}")


# ---------------------------------------------------------------------- q_init="optimistic"
def _base_env(env: Any) -> Any:
    """The innermost env of a gymnasium env (through its wrappers) or of a VecEnv's first env."""
    from stable_baselines3.common.vec_env import VecEnv

    if isinstance(env, VecEnv):
        return env.get_attr("unwrapped", indices=[0])[0]
    return env.unwrapped


def reward_bounds(env: Any) -> tuple[float, float]:
    """The largest reward of a terminating transition and of any other transition of ``env``.

    Read from, in this order: the transition model ``P[s][a] = [(prob, next_state, reward,
    terminated), ...]`` of gymnasium's toy-text envs (Taxi, FrozenLake, CliffWalking); the move
    costs and ``goal_reward`` of a :class:`~sb3_iql.envs.GridEnv`; a ``reward_range = (low, high)``
    attribute (``high`` for both, as it does not say which transitions terminate). A bound of
    ``-inf`` means no such transition.

    :param env: a gymnasium env (wrappers allowed) or a VecEnv (its first env).
    :return: ``(r_terminal, r_step)``.
    :raises ValueError: if the env has none of the three.
    """
    from sb3_iql.envs import GridEnv

    base = _base_env(env)
    model = getattr(base, "P", None)
    if isinstance(model, dict) and model:
        best = {True: -math.inf, False: -math.inf}
        for actions in model.values():
            for outcomes in actions.values():
                for prob, _next, reward, terminated in outcomes:
                    if prob > 0:
                        best[bool(terminated)] = max(best[bool(terminated)], float(reward))
        return best[True], best[False]
    if isinstance(base, GridEnv):
        reward = -base.tables.cost.astype(float)
        to_goal = base.tables.next_state == base.goal_state
        terminal = reward[to_goal] + base.goal_reward
        return float(terminal.max()) if terminal.size else -math.inf, float(reward[~to_goal].max())
    reward_range = getattr(base, "reward_range", None)
    if reward_range is not None and len(reward_range) == 2 and math.isfinite(float(reward_range[1])):
        return float(reward_range[1]), float(reward_range[1])
    raise ValueError(
        f"q_init='optimistic' needs the rewards of {type(base).__name__}: a transition model P (as "
        "gymnasium's toy-text envs), a GridEnv or a finite reward_range; pass a number instead"
    )


def optimistic_q_init(env: Any, gamma: float) -> float:
    """An upper bound ``U`` on every action value ``Q(s, a)`` of ``env`` under discount ``gamma``.

    With ``r_T`` the largest reward of a terminating transition and ``r`` the largest of any other,
    ``U = max(r_T, r / (1 − γ))`` is the fixed point of ``U = max(r_T, r + γ U)``, so no return
    exceeds it; for ``γ = 1`` it is ``max(r_T, r)``, valid when ``r ≤ 0``. Starting every entry at
    ``U`` makes a greedy learner (ε = 0) try each action until its value falls below the best
    known one: the exploration by optimism that ``q_init = 0`` gives on step-cost grids, for envs
    with positive rewards too. Taxi-v4: ``r_T = 20`` (a delivery), ``r = −1``, so ``U = 20``; a
    grid env: ``U = −1`` (the cheapest move into the goal, plus ``goal_reward``). The loose
    textbook bound ``r_max / (1 − γ)`` (2000 on Taxi at γ = 0.99) is as optimistic but takes
    millions of steps to come down.

    :param env: the env (see :func:`reward_bounds` for what it must provide).
    :param gamma: the discount factor in [0, 1].
    :raises ValueError: if the env's rewards are unknown, or unbounded returns (``γ = 1`` with a
        positive non-terminal reward).
    """
    r_terminal, r_step = reward_bounds(env)
    if gamma < 1.0:
        bound = max(r_terminal, r_step / (1.0 - gamma))
    elif r_step <= 0.0:
        bound = max(r_terminal, r_step)
    else:
        raise ValueError(f"q_init='optimistic': gamma = 1 with a positive step reward ({r_step}): unbounded returns")
    if not math.isfinite(bound):
        raise ValueError(f"q_init='optimistic': the env's rewards give no finite bound ({r_terminal}, {r_step})")
    return float(bound)


def resolve_q_init(q_init: Any, env: Any, gamma: float) -> float:
    """IQL's ``q_init`` as a number: a finite number as given, ``"optimistic"`` by :func:`optimistic_q_init`.

    :param q_init: a finite number or ``"optimistic"``.
    :param env: IQL's env (needed for ``"optimistic"``; may be None otherwise).
    :param gamma: IQL's discount factor.
    """
    if isinstance(q_init, str) and q_init == "optimistic":
        if env is None:
            raise ValueError("q_init='optimistic' is computed from the env's rewards: pass an env")
        return optimistic_q_init(env, gamma)
    if not (isinstance(q_init, numbers.Real) and not isinstance(q_init, bool) and math.isfinite(float(q_init))):
        raise ValueError(f"q_init must be a finite number or 'optimistic', got {q_init!r}")
    return float(q_init)
