"""Prioritized sweeping on the learner's own model: planning backups in numba (no SB3 in here).

The learner's *model* holds only the transitions it has made itself (deterministic envs:
``(s, a) → (s', r, terminated)``; on a map change it is told of, the changed moves too). After
each real step (:func:`plan_step`) the step is recorded, its Bellman error queued, and up to ``n``
*full backups* ``Q(s, a) ← r' + γ max_b Q(s', b)`` (no bootstrap when terminated; ``r'`` the
shaped reward the real update uses) are taken over known transitions, largest error first
(an indexed max-heap); when a backup changes ``max_b Q(s, b)`` the known predecessors of ``s`` are
queued with their new errors — prioritized sweeping (Moore & Atkeson 1993; Peng & Williams 1993),
the deterministic-model form of Dyna (Sutton 1990). Errors at most ``theta`` are not queued.
Moves the learner has not tried are never backed up: they keep their initial (optimistic) value,
which backups of their predecessors propagate — this is what draws the learner to them.

Arrays (one :class:`SweepArrays` record, so the numba functions take one argument for the model):

* ``next`` ``(S, A)`` int64: the observed next state; :data:`UNKNOWN` (not tried) or
  :data:`TERMINAL` (the episode terminated: no bootstrap).
* ``reward`` ``(S, A)`` float64: the observed (unshaped) reward as the update sees it.
* ``offset``/``scale`` ``(S, A)`` float64: the shaping of that transition when it was recorded
  (``r' = r + offset + μ·scale``). A backup uses the shaping of the transition the model holds, not
  the env's table for ``(s, a)``: after a change the learner has not noticed, the env's table
  describes a move the model does not (a collision that is now a diagonal, say), and mixing the two
  can make a cycle gain reward and a sweep never end.
* ``pred_head`` ``(S,)``, ``pred_next``/``pred_prev`` ``(S·A,)`` int64: for each state, a doubly
  linked list of the known moves ``s·A + a`` that lead to it (its predecessors).
* ``heap_id``/``heap_pri``/``heap_pos``: the indexed max-heap of queued moves and their errors.
* ``counts`` int64: ``[queued moves, backups ever taken, states settled, a stamp]`` (the last two: the
  exact planner's, :mod:`sb3_iql.engine.exact`, which keeps each state's value in ``value`` and plans
  instead of this sweep where the problem is a deterministic shortest path).

Developers: numba's on-disk cache of :func:`~sb3_iql.engine.kernel.learn_kernel` is keyed on
``kernel.py`` alone, so after editing this module run ``make clean-cache`` (or the kernel keeps
running the old sweep while the step loop runs the new one).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numba
import numpy as np

from sb3_iql.engine.rules import shaped_reward as _shaped_reward
from sb3_iql.engine.settings import UNTIL_EMPTY

#: ``next`` of a move the learner has not made
UNKNOWN = -1
#: ``next`` of a move whose episode terminated (no bootstrap)
TERMINAL = -2
#: ``counts`` slots: the queue's size, backups ever taken (then the exact planner's, engine.exact)
_SIZE, _BACKUPS = 0, 1
_N_COUNTS = 4
#: the shaping tables' argument of a backup without shaping
NO_SHAPING = np.zeros((1, 1))


class ShapingTables(NamedTuple):
    """A reward shaping as the kernels read it: ``r' = r + offset[s, a] + μ·scale[s, a]`` when
    ``active`` (μ, the episode's weight, is passed beside it)."""

    active: bool
    offset: np.ndarray
    scale: np.ndarray

    @classmethod
    def of(cls, shaping: Any) -> ShapingTables:
        """The tables of a :class:`~sb3_iql.iql.uch.RewardShaping` (anything with ``offset`` and
        ``scale``), or :data:`NO_SHAPING_TABLES` for None."""
        if shaping is None:
            return NO_SHAPING_TABLES
        return cls(True, np.ascontiguousarray(shaping.offset), np.ascontiguousarray(shaping.scale))


#: the shaping record of a learner without shaping
NO_SHAPING_TABLES = ShapingTables(False, NO_SHAPING, NO_SHAPING)


class SweepArrays(NamedTuple):
    """The learner's model and the sweep's queue (see the module docstring)."""

    next: np.ndarray
    reward: np.ndarray
    pred_head: np.ndarray
    pred_next: np.ndarray
    pred_prev: np.ndarray
    heap_id: np.ndarray
    heap_pri: np.ndarray
    heap_pos: np.ndarray
    counts: np.ndarray
    # last, with defaults: a model saved before they existed still loads (upgrade_model fills them)
    offset: np.ndarray = None  # type: ignore[assignment]
    scale: np.ndarray = None  # type: ignore[assignment]
    #: the exact planner's (:mod:`sb3_iql.engine.exact`): each state's value (NaN: not known yet), a
    #: stamp per state and a list of states (scratch of one repair), and each known move's shaped reward
    value: np.ndarray = None  # type: ignore[assignment]
    mark: np.ndarray = None  # type: ignore[assignment]
    work: np.ndarray = None  # type: ignore[assignment]
    shaped: np.ndarray = None  # type: ignore[assignment]


def new_model(n_states: int, n_actions: int) -> SweepArrays:
    """An empty model (nothing tried, nothing queued) of ``n_states × n_actions``."""
    n = n_states * n_actions
    return SweepArrays(
        np.full((n_states, n_actions), UNKNOWN, dtype=np.int64),
        np.zeros((n_states, n_actions), dtype=np.float64),
        np.full(n_states, -1, dtype=np.int64),
        np.full(n, -1, dtype=np.int64),
        np.full(n, -1, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        np.zeros(n, dtype=np.float64),
        np.full(n, -1, dtype=np.int64),
        np.zeros(_N_COUNTS, dtype=np.int64),
        np.zeros((n_states, n_actions), dtype=np.float64),
        np.zeros((n_states, n_actions), dtype=np.float64),
        np.full(n_states, np.nan, dtype=np.float64),
        np.zeros(n_states, dtype=np.int64),
        np.zeros(n_states, dtype=np.int64),
        np.zeros((n_states, n_actions), dtype=np.float64),
    )


def upgrade_model(m: SweepArrays) -> SweepArrays:
    """A model saved by an older version, with what it lacks: zero shaping for the transitions it holds
    if they were saved without theirs (exact for a learner without shaping; with UCH its next backups
    take the shaping of new steps), the exact planner's arrays (values not known yet) and counters."""
    shape = m.next.shape
    if m.offset is None:
        m = m._replace(offset=np.zeros(shape, dtype=np.float64), scale=np.zeros(shape, dtype=np.float64))
    if m.value is None:
        n_states = shape[0]
        m = m._replace(
            value=np.full(n_states, np.nan), mark=np.zeros(n_states, np.int64), work=np.zeros(n_states, np.int64)
        )
    if m.shaped is None:
        m = m._replace(shaped=np.zeros(shape, dtype=np.float64))
    if len(m.counts) < _N_COUNTS:
        m = m._replace(counts=np.concatenate([m.counts, np.zeros(_N_COUNTS - len(m.counts), dtype=np.int64)]))
    return m


# ---------------------------------------------------------------- the indexed max-heap
# (plain arrays, not the record: numba passes a record of nine arrays to every call, ~2.5x slower)
@numba.njit(cache=True, nogil=True)
def _swap(ids, pri, pos, i, j):
    ids[i], ids[j] = ids[j], ids[i]
    pri[i], pri[j] = pri[j], pri[i]
    pos[ids[i]] = i
    pos[ids[j]] = j


@numba.njit(cache=True, nogil=True)
def _sift_up(ids, pri, pos, i):
    while i > 0:
        parent = (i - 1) >> 1
        if pri[parent] >= pri[i]:
            break
        _swap(ids, pri, pos, i, parent)
        i = parent


@numba.njit(cache=True, nogil=True)
def _sift_down(ids, pri, pos, size, i):
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        big = left
        if left + 1 < size and pri[left + 1] > pri[left]:
            big = left + 1
        if pri[i] >= pri[big]:
            break
        _swap(ids, pri, pos, i, big)
        i = big


@numba.njit(cache=True, nogil=True)
def _queue(ids, pri, pos, counts, move, priority):
    """Queue ``move`` with ``priority``, or raise its priority if it is queued lower."""
    i = pos[move]
    if i >= 0:
        if priority > pri[i]:
            pri[i] = priority
            _sift_up(ids, pri, pos, i)
        return
    i = counts[_SIZE]
    counts[_SIZE] = i + 1
    ids[i] = move
    pri[i] = priority
    pos[move] = i
    _sift_up(ids, pri, pos, i)


@numba.njit(cache=True, nogil=True)
def _pop(ids, pri, pos, counts):
    """Remove and return the queued move of the largest priority."""
    top = ids[0]
    pos[top] = -1
    last = counts[_SIZE] - 1
    counts[_SIZE] = last
    if last > 0:
        ids[0] = ids[last]
        pri[0] = pri[last]
        pos[ids[0]] = 0
        _sift_down(ids, pri, pos, last, 0)
    return top


# ---------------------------------------------------------------- the model
@numba.njit(cache=True, nogil=True)
def _unlink(m, move, target):
    prev, nxt = m.pred_prev[move], m.pred_next[move]
    if prev >= 0:
        m.pred_next[prev] = nxt
    else:
        m.pred_head[target] = nxt
    if nxt >= 0:
        m.pred_prev[nxt] = prev
    m.pred_prev[move] = -1
    m.pred_next[move] = -1


@numba.njit(cache=True, nogil=True)
def record(m, s, a, s2, r, offset=0.0, scale=0.0):
    """Record the transition ``(s, a) → s2`` (or :data:`TERMINAL`) with reward ``r`` and shaping
    ``offset + μ·scale`` (``s2 = UNKNOWN`` forgets the move); keeps the predecessor lists in step."""
    n_actions = m.next.shape[1]
    move = s * n_actions + a
    old = m.next[s, a]
    m.reward[s, a] = r
    m.offset[s, a] = offset
    m.scale[s, a] = scale
    if old == s2:
        return
    if old >= 0:
        _unlink(m, move, old)
    m.next[s, a] = s2
    if s2 >= 0:
        head = m.pred_head[s2]
        m.pred_next[move] = head
        m.pred_prev[move] = -1
        if head >= 0:
            m.pred_prev[head] = move
        m.pred_head[s2] = move


@numba.njit(cache=True, nogil=True)
def max_q(q, s):
    """``max_b q[s, b]``."""
    best = q[s, 0]
    for b in range(1, q.shape[1]):
        if q[s, b] > best:
            best = q[s, b]
    return best


#: :func:`sb3_iql.engine.rules.shaped_reward` as the kernels inline it (of :class:`ShapingTables`' entries)
shaped_reward = numba.njit(cache=True, nogil=True, inline="always")(_shaped_reward)


@numba.njit(cache=True, nogil=True)
def _target(q, reward, nxt, s, a, gamma, has_shaping, offset, scale, mu):
    """The full backup's target of the known move ``(s, a)`` (``offset``/``scale``: the model's)."""
    r = reward[s, a]
    if has_shaping:
        r = shaped_reward(r, offset[s, a], scale[s, a], mu)
    s2 = nxt[s, a]
    if s2 >= 0:
        r += gamma * max_q(q, s2)
    return r


@numba.njit(cache=True, nogil=True)
def queue_move(q, m, s, a, gamma, has_shaping, mu, theta):
    """Queue the known move ``(s, a)`` if its Bellman error exceeds ``theta``."""
    if m.next[s, a] == UNKNOWN:
        return
    err = abs(_target(q, m.reward, m.next, s, a, gamma, has_shaping, m.offset, m.scale, mu) - q[s, a])
    if err > theta:
        _queue(m.heap_id, m.heap_pri, m.heap_pos, m.counts, s * q.shape[1] + a, err)


@numba.njit(cache=True, nogil=True)
def sweep(q, m, n, gamma, has_shaping, mu, theta):
    """Up to ``n`` full backups, largest error first; returns how many were taken."""
    n_actions = q.shape[1]
    ids, pri, pos, counts = m.heap_id, m.heap_pri, m.heap_pos, m.counts
    reward, nxt, pred_head, pred_next = m.reward, m.next, m.pred_head, m.pred_next
    offset, scale = m.offset, m.scale
    done = 0
    while done < n and counts[_SIZE] > 0:
        move = _pop(ids, pri, pos, counts)
        s = move // n_actions
        a = move - s * n_actions
        if nxt[s, a] == UNKNOWN:  # forgotten while queued (a re-opened move): nothing to back up
            continue
        before = max_q(q, s)
        q[s, a] = _target(q, reward, nxt, s, a, gamma, has_shaping, offset, scale, mu)
        done += 1
        value = max_q(q, s)
        if value == before:
            continue
        # the predecessors' targets r' + γ·value changed: moves that stay in s (collisions) are backed
        # up at once, without the queue; then the other predecessors are queued with the final value
        p = pred_head[s]
        while p >= 0:
            if p // n_actions == s:
                pa = p - s * n_actions
                q[s, pa] = _target(q, reward, nxt, s, pa, gamma, has_shaping, offset, scale, mu)
                done += 1
            p = pred_next[p]
        value = max_q(q, s)
        p = pred_head[s]
        while p >= 0:
            ps = p // n_actions
            pa = p - ps * n_actions
            r = reward[ps, pa]
            if has_shaping:
                r = shaped_reward(r, offset[ps, pa], scale[ps, pa], mu)
            err = abs(r + gamma * value - q[ps, pa])
            if err > theta:
                _queue(ids, pri, pos, counts, p, err)
            p = pred_next[p]
    counts[_BACKUPS] += done
    return done


@numba.njit(cache=True, nogil=True)
def plan_step(q, m, s, a, s2, r, n, gamma, shaping, mu, theta):
    """After a real step ``(s, a) → s2`` (``TERMINAL`` if it terminated) with unshaped reward ``r``
    and the shaping it ran on (:class:`ShapingTables`, weight ``mu``): record it, queue it, sweep up
    to ``n`` backups; returns the backups taken."""
    if shaping.active:
        record(m, s, a, s2, r, shaping.offset[s, a], shaping.scale[s, a])
    else:
        record(m, s, a, s2, r)
    queue_move(q, m, s, a, gamma, shaping.active, mu, theta)
    return sweep(q, m, n, gamma, shaping.active, mu, theta)


@numba.njit(cache=True, nogil=True)
def queue_all(q, m, gamma, has_shaping, mu, theta):
    """Queue every known move whose Bellman error exceeds ``theta`` (after the table or the model
    changed outside the sweep: a map change). The moves are scanned as :func:`queue_move` would,
    in the same order (so the same heap), on the model's arrays unpacked once: a call per move with
    the record costs ~20× the scan (a noticed learner with planning runs this after every detection)."""
    heap = (m.heap_id, m.heap_pri, m.heap_pos, m.counts)
    _queue_all(q, m.next, m.reward, m.offset, m.scale, heap, gamma, has_shaping, mu, theta)


@numba.njit(cache=True, nogil=True)
def _queue_all(q, nxt, reward, offset, scale, heap, gamma, has_shaping, mu, theta):
    """Queue every known move whose Bellman error is over ``theta``; ``heap``: the model's
    ``(heap_id, heap_pri, heap_pos, counts)``, unpacked once (a record read per move is ~20× slower)."""
    ids, pri, pos, counts = heap
    n_actions = q.shape[1]
    for s in range(q.shape[0]):
        for a in range(n_actions):
            s2 = nxt[s, a]
            if s2 == UNKNOWN:
                continue
            r = reward[s, a]  # _target's operations, in its order (the same rounding)
            if has_shaping:
                r = shaped_reward(r, offset[s, a], scale[s, a], mu)
            if s2 >= 0:
                r += gamma * max_q(q, s2)
            err = abs(r - q[s, a])
            if err > theta:
                _queue(ids, pri, pos, counts, s * n_actions + a, err)


def planning_budget(value: int | str) -> int:
    """The kernel's backups per real step for ``planning_steps``: an int ``0 <= n <`` :data:`UNTIL_EMPTY`
    or ``"all"`` (until the queue is empty: :data:`UNTIL_EMPTY`; ``"auto"`` is resolved before, against the
    env: :func:`~sb3_iql.engine.planning.effective_planning_steps`)."""
    if isinstance(value, str) and value == "all":
        return int(UNTIL_EMPTY)
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ValueError(f"planning_steps must be 'all', 'auto' or an integer >= 0, got {value!r:.60}")
    if value >= UNTIL_EMPTY:  # the kernels count backups in int64
        raise ValueError(
            f"planning_steps must be below {int(UNTIL_EMPTY):,} (the kernels count in int64; 'all' plans until "
            f"the queue is empty), got {value!r:.60}"
        )
    return int(value)


def record_told(m: SweepArrays, shaping: tuple[np.ndarray, np.ndarray] | None, told: Any) -> int:
    """Record a change the learner was told of in its model; returns the moves told.

    :param shaping: the ``(offset, scale)`` tables of the map the learner now believes (the told moves are
        recorded with them); None: no shaping.
    :param told: ``(old next_state, new next_state, new reward, new blocked, goal)``: every move whose next
        state differs between the two versions (the moves into and out of the changed cells) enters the
        model as told, except the moves of cells that have no move left (new obstacles: the learner is
        never there, and a state whose every move stays in place has no finite value at γ = 1).
    """
    old_next, new_next, new_reward, new_blocked, goal = told
    walled = np.asarray(new_blocked).all(axis=1).reshape(-1)
    n_told = 0
    for s, a in np.argwhere((old_next != new_next) & ~walled[:, None]).tolist():
        s2 = int(new_next[s, a])
        shaped = (float(shaping[0][s, a]), float(shaping[1][s, a])) if shaping is not None else (0.0, 0.0)
        record(m, s, a, TERMINAL if s2 == goal else s2, float(np.float32(new_reward[s, a])), *shaped)
        n_told += 1
    return n_told
