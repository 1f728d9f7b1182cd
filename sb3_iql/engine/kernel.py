"""The compiled step loop: IQL's algorithm on a grid's transition tables, and the greedy check (numba).

:func:`learn_kernel` is ``IQL.learn``'s step loop on one env (``DummyVecEnv`` semantics): the same ε-greedy
with the same uniform stream and tie rule, the same float32 reward buffer, TD update, shaping tables and
planner (:mod:`sb3_iql.engine.exact`, :mod:`sb3_iql.engine.sweeping`). It takes named records: the grid
(:class:`~sb3_iql.engine.tables.GridTables`), the shaping (:class:`~sb3_iql.engine.sweeping.ShapingTables`), the
run's constants (:class:`~sb3_iql.engine.settings.KernelSettings`), one call's limits (:class:`ChunkLimits`),
its resumable state (:data:`KERNEL_STATE`) and its per-episode output (:class:`EpisodeBuffers`);
:func:`~sb3_iql.engine.training.train_table` drives it. After every episode (and once before the first)
it can play the *greedy check* (:func:`greedy_check`): the deterministic greedy path of the current table
from the start, its length, an identifier of its cells and the largest Bellman residual along it.

Developers: numba keys a kernel's on-disk cache on its own file: after editing a module it calls
(``exact.py``, ``sweeping.py``) run ``make clean-cache`` (the tests do it for you, docs/engines.md).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from sb3_iql.engine.exact import repair_step
from sb3_iql.engine.rules import paper_continues, paper_holds, settled_continues, settled_holds, streak_after
from sb3_iql.engine.sweeping import TERMINAL, new_model, plan_step, shaped_reward
from sb3_iql.engine.sweeping import max_q as _max_q

#: the kernel's resumable state between two calls (one record: ``state[0]``); ``pause`` (not a stop):
#: 1 = an episode boundary at which a map change is due, 2 = a transition that differs from the
#: learner's belief (its state, action and observed next state in ``det_s``, ``det_a``, ``det_s2``)
KERNEL_STATE = np.dtype(
    [
        ("s", np.int64),  # the env's state
        ("t_ep", np.int64),  # steps of the running episode
        ("coll", np.int64),  # its collisions
        ("ret", np.float64),  # its unshaped return
        ("ep_td_sum", np.float64),  # its Σ|TD|
        ("ep_td_count", np.int64),  # its TD updates
        ("ep_backups", np.int64),  # its planning backups
        ("n_ep", np.int64),  # episodes ended
        ("steps", np.int64),  # env steps taken
        ("eps", np.float64),  # ε
        ("td_sum", np.float64),  # Σ|TD| of the run
        ("td_count", np.int64),  # TD updates of the run
        ("streak", np.int64),  # the paper's rule: equal successful episodes in a row (sb3_iql.engine.rules)
        ("last_length", np.int64),  # ... the last episode's length
        ("last_success", np.bool_),  # ... and success
        ("settled_streak", np.int64),  # the settled rule: equal successful greedy checks in a row
        ("last_path_id", np.int64),  # ... the last check's path id
        ("last_greedy_length", np.float64),  # ... and length
        ("mark", np.int64),  # the last greedy check's mark
        ("stopped", np.bool_),  # the stopping rule fired
        ("pause", np.int64),
        ("det_s", np.int64),
        ("det_a", np.int64),
        ("det_s2", np.int64),
        ("base", np.int64),  # the episode held in slot 0 of the buffers (they are flushed when full)
    ],
    align=True,
)


class ChunkLimits(NamedTuple):
    """What one kernel call runs to, and what it watches, besides the run's settings."""

    step_limit: int  # return once this many steps are done (a chunk)
    rule: int  # STOP_RULES (0 before the last change of a changing map)
    pause_episode: int  # pause at the end of an episode once this many episodes are done (a map change)
    pause_step: int  # ... or once this many steps are done
    detect: bool  # pause after a step whose next state differs from belief_next (an unnoticed change)
    belief_next: np.ndarray  # (S, A) int64: the next state the learner expects (read only when detect)
    mu_table: np.ndarray  # (capacity + 1,) μ(t) of the episodes base, base + 1, ...


#: the planner argument of a kernel run without planning
NO_PLANNER = new_model(1, 1)

_FNV_OFFSET = np.uint64(14695981039346656037)
_FNV_PRIME = np.uint64(1099511628211)


@numba.njit(cache=True, nogil=True)
def _argmax_low(q, s):
    """Greedy action of state ``s``, lowest index on ties (numpy's argmax)."""
    a = 0
    best = q[s, 0]
    for b in range(1, q.shape[1]):
        if q[s, b] > best:
            best = q[s, b]
            a = b
    return a


@numba.njit(cache=True, nogil=True)
def greedy_check(q, grid, gamma, shaping, mu, stamp, mark, path):
    """The deterministic greedy path of ``q`` on ``grid`` (:class:`GridTables`) from its start:
    ``(success, length, path_id, residual)``; its states written into ``path`` unless it is empty
    (:func:`greedy_path`).

    Follows ``argmax_a Q(s, a)`` (lowest index on ties) for at most ``grid.max_steps`` moves. It fails
    at a blocked move (a deterministic policy would repeat it forever), at a revisited cell (a cycle)
    or when the moves run out. ``length`` sums the move costs, ``path_id`` is an FNV-1a hash of the
    visited states, ``residual`` the largest ``|r' + γ max Q(s', ·) − Q(s, a)|`` along the path
    (no bootstrap at the goal; ``r'`` shaped by ``shaping``, a
    :class:`~sb3_iql.engine.sweeping.ShapingTables`, with weight ``mu``). ``stamp`` is an int64
    scratch array of one entry per state; ``mark`` must differ between calls (cells stamped ``mark``
    count as visited). ``path``: an int64 array of ``grid.max_steps + 1`` entries that receives the
    visited states in order (the start first; the rest left as they were), or an empty one; it is not
    bounds-checked, so get a path through :func:`greedy_path`, which sizes it.
    """
    s = grid.start
    goal = grid.goal
    h = _FNV_OFFSET
    length = 0.0
    residual = 0.0
    stamp[s] = mark
    keep = path.shape[0] > 0
    if keep:
        path[0] = s
    for k in range(grid.max_steps):
        a = _argmax_low(q, s)
        if grid.blocked[s, a]:
            return False, length, np.int64(h), residual
        s2 = grid.next_state[s, a]
        r = np.float64(np.float32(grid.reward[s, a]))
        if shaping.active:
            r = shaped_reward(r, shaping.offset[s, a], shaping.scale[s, a], mu)
        if s2 != goal:
            r += gamma * _max_q(q, s2)
        step_residual = abs(r - q[s, a])
        if step_residual > residual:
            residual = step_residual
        length += grid.cost[s, a]
        h = (h ^ np.uint64(s2)) * _FNV_PRIME
        if keep:
            path[k + 1] = s2
        if s2 == goal:
            return True, length, np.int64(h), residual
        if stamp[s2] == mark:
            return False, length, np.int64(h), residual
        stamp[s2] = mark
        s = s2
    return False, length, np.int64(h), residual


#: :func:`greedy_check`'s ``path`` when it keeps none (never written to)
NO_PATH = np.empty(0, dtype=np.int64)


def greedy_path(q, grid, gamma, shaping, mu):
    """:func:`greedy_check` of ``q`` from a fresh scratch array, with the states of the path it walked:
    ``((success, length, path_id, residual), states)`` (the start first; a failed path ends where the
    check stopped: before a blocked move, at the revisited cell, or when the moves ran out)."""
    path = np.full(int(grid.max_steps) + 1, -1, dtype=np.int64)
    check = greedy_check(q, grid, gamma, shaping, mu, np.zeros(q.shape[0], dtype=np.int64), 1, path)
    unused = np.flatnonzero(path < 0)
    return check, path[: unused[0] if len(unused) else len(path)]


@numba.njit(cache=True, nogil=True, inline="always")
def _linear_eps(settings, steps):
    """SB3's linear ε schedule after ``steps`` of the run's steps."""
    progress = 1.0 - steps / settings.total
    if (1 - progress) > settings.eps_fraction:
        return settings.eps_final
    return settings.eps_initial + (1 - progress) * (settings.eps_final - settings.eps_initial) / settings.eps_fraction


@numba.njit(cache=True, nogil=True, inline="always")
def _decayed_eps(settings, n_ep, eps):
    """ε after ``n_ep`` episodes with ``exploration_decay`` (``eps`` unchanged without it)."""
    if settings.eps_decay > 0.0:
        return max(settings.eps_final, settings.eps_initial * math.pow(settings.eps_decay, float(n_ep)))
    return eps


@numba.njit(cache=True, nogil=True, inline="always")
def _mu_at(mu_table, slot):
    """μ(t) of the episode in buffer slot ``slot``."""
    return mu_table[min(slot, mu_table.shape[0] - 1)]


def _inlined(rule):
    """A rule of :mod:`sb3_iql.engine.rules` as the kernel calls it (per episode, scalars only)."""
    return numba.njit(cache=True, nogil=True, inline="always")(rule)


_paper_continues = _inlined(paper_continues)
_settled_continues = _inlined(settled_continues)
_streak_after = _inlined(streak_after)
_paper_holds = _inlined(paper_holds)
_settled_holds = _inlined(settled_holds)


@numba.njit(cache=True, nogil=True, inline="always")
def _paper_streak(st, success, length):
    """The paper's rule after an episode (its streak kept in ``st``)."""
    st.streak = _streak_after(st.streak, _paper_continues(st.last_success, st.last_length, success, length), success)
    st.last_length, st.last_success = length, success


@numba.njit(cache=True, nogil=True, inline="always")
def _settled_streak(st, success, length, path_id):
    """The settled rule after a greedy check (its streak kept in ``st``; ``settled_streak > 0``: the last check
    reached the goal)."""
    same = _settled_continues(st.settled_streak > 0, st.last_path_id, st.last_greedy_length, success, path_id, length)
    st.settled_streak = _streak_after(st.settled_streak, same, success)
    st.last_path_id, st.last_greedy_length = path_id, length


@numba.njit(cache=True, nogil=True, inline="always")
def _rule_holds(st, settings, rule, residual):
    """Whether the stopping rule ``rule`` (:data:`STOP_RULES`) holds; ``residual``: the last greedy check's."""
    if rule == 1:
        return _paper_holds(st.streak, settings.window)
    return rule == 2 and _settled_holds(st.settled_streak, settings.window, residual, settings.tolerance)


# The step loop below reads its arrays from locals, not through the records, and passes arrays to no helper
# but the greedy check and the planners: numba counts a reference for every array it passes to a helper, even
# an inlined one (or reads from a record). Helpers for the action and the TD update cost 20-30 % of the
# model-free loop, one for the episode's record (its 11 buffers) 20 % on S20 (measured 2026-12-22, 1 core).
@numba.njit(cache=True, nogil=True, inline="always")
def _load_state(st):
    """The step loop's locals from its resumable state record (:data:`KERNEL_STATE`)."""
    return (st.s, st.t_ep, st.coll, st.ret, st.ep_td_sum, st.ep_td_count, st.ep_backups, st.n_ep, st.steps, st.eps,
            st.td_sum, st.td_count)  # fmt: skip


@numba.njit(cache=True, nogil=True, inline="always")
def _save_state(st, s, t_ep, coll, ret, ep_tds, ep_tdn, ep_bk, n_ep, steps, eps, td_sum, td_count, stopped, pause):
    """The step loop's locals back into its resumable state record (:data:`KERNEL_STATE`)."""
    st.s, st.t_ep, st.coll, st.ret = s, t_ep, coll, ret
    st.ep_td_sum, st.ep_td_count, st.ep_backups = ep_tds, ep_tdn, ep_bk
    st.n_ep, st.steps, st.eps, st.td_sum, st.td_count = n_ep, steps, eps, td_sum, td_count
    st.stopped, st.pause = stopped, pause


@numba.njit(cache=True, nogil=True)
def learn_kernel(q, rng, grid, shaping, settings, chunk, state, out, planner):
    """IQL.learn's step loop on one env (``DummyVecEnv`` semantics) from ``state[0]`` (:data:`KERNEL_STATE`, in
    place) to the chunk's step limit, a stop, a pause or full buffers. Records: :class:`GridTables`, ``ShapingTables``,
    :class:`KernelSettings`, :class:`ChunkLimits`, :class:`EpisodeBuffers`, ``SweepArrays``; ``q`` in place."""
    st = state[0]
    next_state, reward, _, blocked, start, goal, max_steps = grid
    has_shaping, offset, scale = shaping
    (length_out, ret_out, success_out, collisions_out, td_sum_out, td_count_out, greedy_success, greedy_length,
     greedy_path_id, greedy_residual, backups_out) = out  # fmt: skip  # EPISODE_FIELDS (sb3_iql.engine.records)
    mu_table, belief_next = chunk.mu_table, chunk.belief_next
    n_actions, capacity, base = q.shape[1], length_out.shape[0], st.base
    s, t_ep, coll, ret, ep_tds, ep_tdn, ep_bk, n_ep, steps, eps, td_sum, td_count = _load_state(st)
    constant_eps = settings.eps_decay > 0.0 or settings.eps_initial == settings.eps_final
    mu, stopped, pause = _mu_at(mu_table, n_ep - base), False, 0
    ties, stamp, no_path = np.empty(n_actions, np.int64), np.zeros(q.shape[0], np.int64), np.empty(0, np.int64)
    while steps < settings.total and steps < chunk.step_limit and n_ep - base < capacity:
        # ---- action: IQL._select_actions (uniform before learning starts and with probability ε)
        if steps < settings.learning_starts or (eps > 0.0 and rng.random() < eps):
            a = int(rng.random() * n_actions)
        else:
            best = _max_q(q, s)
            k = 0
            for b in range(n_actions):
                if q[s, b] == best:
                    ties[k] = b
                    k += 1
            a = ties[0] if k == 1 else ties[int(rng.random() * k)]
        s2 = next_state[s, a]  # ---- env step: GridEnv.step
        r_env = reward[s, a]
        r = np.float64(np.float32(r_env))  # DummyVecEnv's float32 reward buffer
        t_ep, steps, ret = t_ep + 1, steps + 1, ret + r_env
        coll += 1 if blocked[s, a] else 0
        terminated = s2 == goal
        done = terminated or t_ep >= max_steps  # terminated, or truncated by the time limit
        if done:  # Monitor's episode (IQL._track_first_env_episode, before the callbacks)
            slot = n_ep - base
            n_ep += 1
            length_out[slot], ret_out[slot], success_out[slot], collisions_out[slot] = t_ep, ret, terminated, coll
            _paper_streak(st, terminated, t_ep)
            if settings.track_greedy or chunk.rule == 2:
                st.mark += 1
                greedy_success[slot], greedy_length[slot], greedy_path_id[slot], greedy_residual[slot] = greedy_check(
                    q, grid, settings.gamma, shaping, mu, stamp, st.mark, no_path)  # fmt: skip
                _settled_streak(st, greedy_success[slot], greedy_length[slot], greedy_path_id[slot])
            if _rule_holds(st, settings, chunk.rule, greedy_residual[slot]):  # StopTrainingOnConvergence: pre-update
                stopped = True
                td_sum_out[slot], td_count_out[slot], backups_out[slot] = ep_tds, ep_tdn, ep_bk
                break
        # ---- TD update (after the callbacks in IQL.learn): no bootstrap after a terminated episode only
        if steps > settings.learning_starts:
            target = shaped_reward(r, offset[s, a], scale[s, a], mu) if has_shaping else r
            if not terminated:
                target += settings.gamma * _max_q(q, s2)
            td = target - q[s, a]
            q[s, a] += settings.lr * td
            td_sum, td_count, ep_tds, ep_tdn = td_sum + abs(td), td_count + 1, ep_tds + abs(td), ep_tdn + 1
            if settings.plan_n > 0:  # planning on the learner's own model: exact repair, or a sweep
                s_model = TERMINAL if terminated else s2
                if settings.plan_exact:
                    ep_bk += repair_step(q, planner, s, a, s_model, r, settings.gamma, shaping, mu)
                else:
                    ep_bk += plan_step(q, planner, s, a, s_model, r, settings.plan_n, settings.gamma, shaping, mu,
                                       settings.plan_theta)  # fmt: skip
        if chunk.detect and s2 != belief_next[s, a]:
            pause |= 2
            st.det_s, st.det_a, st.det_s2 = s, a, s2
        eps = eps if constant_eps else _linear_eps(settings, steps)
        if done:
            slot = n_ep - 1 - base
            td_sum_out[slot], td_count_out[slot], backups_out[slot] = ep_tds, ep_tdn, ep_bk
            ep_tds, ep_tdn, ep_bk = 0.0, 0, 0
            eps = _decayed_eps(settings, n_ep, eps)
            mu = _mu_at(mu_table, n_ep - base)
            s, t_ep, coll, ret = start, 0, 0, 0.0
            pause |= 1 if n_ep >= chunk.pause_episode or steps >= chunk.pause_step else 0
        else:
            s = s2
        if pause:
            break
    _save_state(st, s, t_ep, coll, ret, ep_tds, ep_tdn, ep_bk, n_ep, steps, eps, td_sum, td_count, stopped, pause)
