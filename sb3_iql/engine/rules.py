"""The rules every engine applies, written once as small pure functions: the two stopping rules, the paper's d
and the settled rule (:mod:`sb3_iql.common.metrics` says what each one means), and UCH's shaped reward
(:func:`shaped_reward`: the kernels inline it, SB3's step loop calls it, :class:`sb3_iql.iql.uch.RewardShaping`).

Both rules count a *streak*: the paper's d one of equal successful episodes, the settled rule one of equal
successful greedy checks (the same path). After each episode (or check) the streak goes on, starts afresh or
breaks (:func:`streak_after`); the rule holds once the streak is ``window`` long (and, for the settled rule, the
latest check's residual is within the tolerance). The functions take scalars and are written with ``&``,
``==`` and ``>=`` only where they also apply elementwise to numpy arrays, so that

* the compiled step loop (:mod:`sb3_iql.engine.kernel`) inlines them per episode (numba),
* :meth:`ConvergenceTracker.add <sb3_iql.common.metrics.ConvergenceTracker.add>` calls them per episode, and
* :meth:`ConvergenceTracker.extend <sb3_iql.common.metrics.ConvergenceTracker.extend>` applies the conditions to a
  block of episodes at once (its streaks: ``metrics._streaks``, :func:`streak_after` over a block).

No numba here (the metrics import this module); after editing it drop the kernels' caches (docs/engines.md).
"""

from __future__ import annotations

from typing import Any


def paper_continues(prev_success: Any, prev_length: Any, success: Any, length: Any) -> Any:
    """Whether an episode continues the paper's streak: it and the episode before it reached the goal, with the
    same length (``prev_success`` False: no episode before it since the rule started)."""
    return success & prev_success & (length == prev_length)


def settled_continues(
    prev_success: Any, prev_path_id: Any, prev_length: Any, success: Any, path_id: Any, length: Any
) -> Any:
    """Whether a greedy check continues the settled rule's streak: it and the check before it reached the goal
    along the same path (the same path id and length)."""
    return success & prev_success & (path_id == prev_path_id) & (length == prev_length)


def streak_after(streak: int, continues: bool, success: bool) -> int:
    """A rule's streak after an episode (or check): one longer when it continues the streak, 1 when it only
    reached the goal (a new streak starts), else 0 (``streak > 0``: the last one reached the goal)."""
    return streak + 1 if continues else (1 if success else 0)


def paper_holds(streak: Any, window: Any) -> Any:
    """The paper's rule holds: ``window`` equal successful episodes in a row."""
    return streak >= window


def settled_holds(streak: Any, window: Any, residual: Any, tolerance: Any) -> Any:
    """The settled rule holds: the same successful greedy path ``window`` checks in a row, and the latest one's
    largest Bellman residual at most ``tolerance``."""
    return (streak >= window) & (residual <= tolerance)


def shaped_reward(r: Any, offset_sa: Any, scale_sa: Any, mu: Any) -> Any:
    """UCH's shaped reward ``r' = r + offset[s, a] + μ·scale[s, a]``: the same operations in the same order in
    every engine, so they round alike (scalars, or arrays elementwise). It takes the two table entries, not the
    tables: numba counts a reference for every array passed to a helper, even an inlined one, and in a kernel's
    inner loop those counts cost more than the arithmetic (:func:`sb3_iql.engine.sweeping.shaped_reward`)."""
    return r + offset_sa + mu * scale_sa
