"""Exact incremental planning on the learner's own model: values repaired, not swept (numba, no SB3).

The model is the one :mod:`sb3_iql.engine.sweeping` keeps (:class:`~sb3_iql.engine.sweeping.SweepArrays`:
the learner's own transitions, each with the shaping it was made under, and their predecessor
lists). On a deterministic shortest-path problem — γ = 1, no shaping or a shaping with a constant
weight, and non-positive shaped step rewards up to rounding — the values that model implies are

    V(s) = max_a Q(s, a),   Q(s, a) = r'(s, a) + V(s')   for a known move,
                            Q(s, a) = r'(s, a)            for a known move that terminated,
                            Q(s, a) = the table's entry   for a move not yet tried (its optimistic value),

the costs of shortest routes in the known moves to a move not yet tried (or to the goal). After
every real step :func:`repair_step` leaves the table at exactly those values, with work proportional
to the states whose value changes, as a dynamic shortest-path algorithm does (Ramalingam & Reps 1996;
the cost-increase and cost-decrease cases of LPA* and D* Lite, Koenig & Likhachev 2002; on
deterministic MDPs prioritized sweeping reduces to this Dijkstra, McMahan & Gordon 2005):

1. **Affected states.** The changed states (the real step's state, or every state whose value a map
   change altered) lose their value; so does every state whose best moves *all* lead into a state that
   lost its value (its support is gone). The rest keep a best move whose route to an exit avoids them,
   so their values still hold as lower bounds of the new ones.
2. **Reset.** Each affected state takes its best value over the moves that avoid affected states
   (untried moves, the goal, known moves into unaffected states).
3. **Re-settle.** One Dijkstra from those values, largest value first: a settled state's value is
   final, and every known move into it is backed up (``Q(p, b) = r'(p, b) + V(s)``); a predecessor
   whose value rises is queued. Values that *rise* (an opening, a pessimistic entry replaced by a
   better route) propagate the same way.

A state's value is settled once (label-correcting where rounding makes a shaped step reward a hair
positive, so the result is the fixed point itself). Moves into states whose value did not change are
not touched. Prioritized sweeping ordered by Bellman error does the same job by repeated backups, and
when a value falls, values creep down through 2-cycles one move length per backup (count to infinity,
as in distance-vector routing): thousands of backups per free cell on mazes where this repair takes
tens. Where the problem is not a shortest path (γ < 1: a predecessor can be worth more than its
successor, so no settling order exists; a shaping whose weight changes over episodes: every value moves
at every episode; a stochastic env: the last observation of a move is no model of it),
:func:`exact_planning_reason` says so and the learner keeps prioritized sweeping.

The planner keeps each known move's shaped reward ``r'`` in the model's ``shaped`` (μ is constant here),
so a backup reads one table, not three. The work counters, in the model's ``counts``: ``counts[1]`` the
backups (table entries written, as a sweep counts them), ``counts[2]`` the expansions (states settled).

Developers: numba's on-disk cache of :func:`~sb3_iql.engine.kernel.learn_kernel` is keyed on
``kernel.py`` alone, so after editing this module run ``make clean-cache``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sb3_iql.engine.sweeping import _BACKUPS, _SIZE, TERMINAL, UNKNOWN, _pop, _queue, max_q, record, shaped_reward

#: ``counts`` slots of the exact planner (beside the sweep's queue size and backups)
_EXPANSIONS, _STAMP = 2, 3
#: a settling pass that pops more states than this many times the model's states is not a
#: shortest-path problem (a shaped cycle that gains reward): it stops with an error, not forever
_POP_LIMIT = 64


def exact_planning_reason(gamma: float, deterministic: bool, constant_shaping: bool) -> str | None:
    """None if the exact planner applies to a learner, else why not (one phrase).

    :param gamma: the learner's discount factor (the planner needs 1).
    :param deterministic: the env's moves are deterministic (a grid env).
    :param constant_shaping: no shaping, or one whose weight μ is the same in every episode.
    """
    if not deterministic:
        return "the env is not a deterministic grid (the last observation of a move is no model of it)"
    if gamma != 1.0:
        return f"gamma = {gamma} < 1 (a discounted problem has no shortest-path settling order)"
    if not constant_shaping:
        return "the reward shaping's weight changes over episodes (every value moves at every episode)"
    return None


@numba.njit(cache=True, nogil=True, inline="always")
def _shaped(m, s, a, has_shaping, mu):
    """The shaped reward ``r'`` of the known move ``(s, a)``, as the sweep's backup computes it."""
    r = m.reward[s, a]
    if has_shaping:
        r = shaped_reward(r, m.offset[s, a], m.scale[s, a], mu)
    return r


# The repair reads its arrays from locals and calls no helper that takes one: numba counts a reference
# for every array read from a record or passed to a call (an inlined one too), and a few counts per repair
# cost 5-10 % of a planning learner's time (measured 2026-12-22; per backup they would double it).
@numba.njit(cache=True, nogil=True)
def _repair(q, m, n_seeds, gamma):
    """Make the table exact again after the values of the states ``m.work[:n_seeds]`` changed (every other state
    consistent: its known moves at ``r' + γ V(s')``, ``V`` its row's maximum). Returns the backups taken."""
    n_actions, nxt, shaped, value, mark, work = q.shape[1], m.next, m.shaped, m.value, m.mark, m.work
    pred_head, pred_next, ids, pri, pos, counts = m.pred_head, m.pred_next, m.heap_id, m.heap_pri, m.heap_pos, m.counts
    counts[_STAMP] += 1
    stamp = counts[_STAMP]
    # 1. the affected states: the seeds, then every state whose best moves all lead into affected ones
    n = 0
    for i in range(n_seeds):
        s = work[i]
        if mark[s] != stamp:
            mark[s], work[n], n = stamp, s, n + 1
    i = 0
    while i < n:
        s = work[i]
        i += 1
        move = pred_head[s]
        while move >= 0:
            p, b = divmod(move, n_actions)
            move = pred_next[move]
            best = value[p]
            if mark[p] == stamp or q[p, b] != best:
                continue
            supported = False  # a best move of p that still leads to an exit avoiding affected states
            for c in range(n_actions):
                if q[p, c] == best:
                    s2 = nxt[p, c]
                    if s2 < 0 or mark[s2] != stamp:  # untried (UNKNOWN), the goal (TERMINAL), unaffected
                        supported = True
                        break
            if not supported:
                mark[p], work[n], n = stamp, p, n + 1
    # 2. each affected state's best value over the moves that avoid affected states
    backups = 0
    for i in range(n):
        s = work[i]
        best = -math.inf
        for b in range(n_actions):
            s2 = nxt[s, b]
            if s2 == UNKNOWN:
                v = q[s, b]
            elif s2 == TERMINAL or mark[s2] != stamp:
                v = shaped[s, b]
                if s2 >= 0:
                    v += gamma * value[s2]
                q[s, b], backups = v, backups + 1
            else:
                continue
            if v > best:
                best = v
        value[s] = best
        if best > -math.inf:
            _queue(ids, pri, pos, counts, s, best)
    # 3. one Dijkstra from those values, largest first; a value that rises is queued again
    expansions, limit = 0, _POP_LIMIT * q.shape[0] + n
    while counts[_SIZE] > 0:
        s = _pop(ids, pri, pos, counts)
        expansions += 1
        if expansions > limit:
            raise ValueError("exact planning: values keep rising (a shaped cycle gains reward); use sweeping")
        v = value[s]
        move = pred_head[s]
        while move >= 0:
            p, b = divmod(move, n_actions)
            move = pred_next[move]
            t = shaped[p, b] + gamma * v
            q[p, b], backups = t, backups + 1
            if t > value[p]:
                value[p] = t
                _queue(ids, pri, pos, counts, p, t)
    # a state left without any route to an exit has no finite value: it keeps its row's maximum
    for i in range(n):
        s = work[i]
        if value[s] == -math.inf:
            value[s] = max_q(q, s)
    counts[_BACKUPS] += backups
    counts[_EXPANSIONS] += expansions
    return backups


@numba.njit(cache=True, nogil=True)
def repair_step(q, m, s, a, s2, r, gamma, shaping, mu):
    """After a real step ``(s, a) → s2`` (``TERMINAL`` if it terminated) with unshaped reward ``r`` and the
    shaping it ran on (:class:`~sb3_iql.engine.sweeping.ShapingTables`, weight ``mu``): record it and
    repair the values it changes. Returns the backups taken."""
    if shaping.active:
        record(m, s, a, s2, r, shaping.offset[s, a], shaping.scale[s, a])
    else:
        record(m, s, a, s2, r)
    t = _shaped(m, s, a, shaping.active, mu)
    m.shaped[s, a] = t
    if s2 >= 0:
        t += gamma * m.value[s2]
    q[s, a] = t
    m.counts[_BACKUPS] += 1
    if max_q(q, s) == m.value[s]:
        return 1
    m.work[0] = s
    return 1 + _repair(q, m, 1, gamma)


@numba.njit(cache=True, nogil=True)
def resync(q, m, gamma, has_shaping, mu):
    """Make the table exact for the model after anything outside the planner changed it or the model
    (a warm start, a map change, a forgotten move, a model loaded or saved by the sweep): every known move
    is backed up from the stored values, every state whose row maximum then differs from its stored value
    is repaired. Values not known yet (NaN: a new model, or one saved before the exact planner) start at
    their row's maximum, which the repair corrects wherever the known moves imply otherwise (the
    fixed point is unique: every cycle of moves costs). Returns the backups."""
    ids, pos, counts = m.heap_id, m.heap_pos, m.counts
    for i in range(counts[_SIZE]):  # a queue left by the sweep is no queue of states
        pos[ids[i]] = -1
    counts[_SIZE] = 0
    nxt, value, work, shaped = m.next, m.value, m.work, m.shaped
    reward, offset, scale = m.reward, m.offset, m.scale
    n_actions = q.shape[1]
    for s in range(q.shape[0]):  # values not known yet (a new or an old model): the row's maximum
        if value[s] != value[s]:
            value[s] = max_q(q, s)
    n, backups = 0, 0
    for s in range(q.shape[0]):
        for a in range(n_actions):
            s2 = nxt[s, a]
            if s2 == UNKNOWN:
                continue
            t = reward[s, a]
            if has_shaping:
                t = shaped_reward(t, offset[s, a], scale[s, a], mu)
            shaped[s, a] = t
            if s2 >= 0:
                t += gamma * value[s2]
            if q[s, a] != t:
                q[s, a] = t
                backups += 1
        if max_q(q, s) != value[s]:
            work[n] = s
            n += 1
    counts[_BACKUPS] += backups
    if n:
        backups += _repair(q, m, n, gamma)
    return backups


def expansions(m: object) -> int:
    """States the exact planner has settled over the model's life."""
    counts = np.asarray(m.counts)  # type: ignore[attr-defined]
    return int(counts[_EXPANSIONS]) if len(counts) > _EXPANSIONS else 0
