"""The compiled Q-learning engine: IQL's exact algorithm on a grid's transition tables, in numba.

:func:`train_table` trains one Q-table in place with exactly the algorithm of
:meth:`IQL.learn <sb3_iql.IQL.learn>` on a single grid env (``DummyVecEnv`` semantics): the same
ε-greedy with the same uniform stream and tie rule, the same float32 reward buffer, TD update and
shaping tables. It knows nothing of SB3: its inputs are arrays (:class:`GridTables`), numbers
(:class:`LearnSettings`) and a :class:`StopRule`; both ``IQL.learn``'s compiled path and
:func:`sb3_iql.iql.many_seeds.run_batch` call it.

Memory is bounded whatever ``total_timesteps`` is: the kernel writes each episode's results into
buffers of at most :data:`FLUSH_EPISODES` episodes; when they are full their episodes are fed to the
caller's trackers (exact d, settled rule, time to the optimum) and to the run's records, which keep
every episode up to ``keep_episodes`` and then every ``stride``-th one (:mod:`sb3_iql.utils.episode_sample`). The
kernel runs in chunks of at most ``chunk_steps`` steps so that a caller can show progress between
them.

After every episode (and once before the first) the engine can play the *greedy check*
(:func:`greedy_check`): the deterministic greedy path of the current table (lowest action index on
ties) from the start, its length, an identifier of its cells, and the largest Bellman residual
``|r' + γ max Q(s', ·) − Q(s, a)|`` along it (``r'`` the shaped reward the update uses). It feeds the
``"settled"`` stopping rule (:mod:`sb3_iql.common.metrics`) and the time-to-optimum measurement.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from sb3_iql.engine.sweeping import (
    TERMINAL,
    UNKNOWN,
    SweepArrays,
    after_change,
    new_model,
    plan_step,
    planning_budget,
    record,
)
from sb3_iql.engine.sweeping import max_q as _max_q
from sb3_iql.utils.episode_sample import DEFAULT_LIMIT, EpisodeSample, check_limit

#: stopping rules of the kernel: none, the paper's d (W equal successful episodes), settled
STOP_RULES = {"none": 0, "paper": 1, "settled": 2}

# indices of the kernel's integer and float state vectors (resumable between chunks)
_S, _T_EP, _COLL, _N_EP, _STREAK, _STEPS, _TD_COUNT, _SET_STREAK, _STOPPED, _LAST_ID, _LAST_LEN, _LAST_OK = range(12)
_MARK, _EP_TD_COUNT = 12, 13
# a pause (not a stop): 1 = an episode boundary at which a map change is due, 2 = a transition that
# differs from the learner's belief (the step's state, action and observed next state are kept)
_PAUSE, _DET_S, _DET_A, _DET_S2 = 14, 15, 16, 17
_EP_BACKUPS = 18  # planning backups of the running episode
_BASE = 19  # the episode held in slot 0 of the per-episode buffers (they are flushed when full)
_N_ISTATE = 20
_RET, _EPS, _TD_SUM, _LAST_GLEN, _EP_TD_SUM = range(5)
_N_FSTATE = 5

#: the planner argument of a kernel run without planning
_NO_PLANNER = new_model(1, 1)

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
def greedy_check(
    q, next_state, reward, cost, blocked, goal, start, max_len, gamma, has_shaping, offset, scale, mu, stamp, mark
):
    """The deterministic greedy path of ``q`` from ``start``: ``(success, length, path_id, residual)``.

    Follows ``argmax_a Q(s, a)`` (lowest index on ties) for at most ``max_len`` moves. It fails at a
    blocked move (a deterministic policy would repeat it forever), at a revisited cell (a cycle) or
    when ``max_len`` runs out. ``length`` sums the move costs, ``path_id`` is an FNV-1a hash of the
    visited states, ``residual`` the largest ``|r' + γ max Q(s', ·) − Q(s, a)|`` along the path
    (no bootstrap at the goal). ``stamp`` is an int64 scratch array of one entry per state; ``mark``
    must differ between calls (cells stamped ``mark`` count as visited).
    """
    s = start
    h = _FNV_OFFSET
    length = 0.0
    resid = 0.0
    stamp[s] = mark
    for _ in range(max_len):
        a = _argmax_low(q, s)
        if blocked[s, a]:
            return False, length, np.int64(h), resid
        s2 = next_state[s, a]
        r = np.float64(np.float32(reward[s, a]))
        if has_shaping:
            r = r + offset[s, a] + mu * scale[s, a]
        if s2 != goal:
            r += gamma * _max_q(q, s2)
        res = abs(r - q[s, a])
        if res > resid:
            resid = res
        length += cost[s, a]
        h = (h ^ np.uint64(s2)) * _FNV_PRIME
        if s2 == goal:
            return True, length, np.int64(h), resid
        if stamp[s2] == mark:
            return False, length, np.int64(h), resid
        stamp[s2] = mark
        s = s2
    return False, length, np.int64(h), resid


@numba.njit(cache=True, nogil=True)
def _learn_kernel(
    q,  # (S, A) float64, updated in place
    rng,  # np.random.Generator
    next_state,  # (S, A) int64
    reward,  # (S, A) float64: the env's reward of each transition
    cost,  # (S, A) float64: the move's length
    blocked,  # (S, A) bool
    goal,
    start,
    max_steps,
    total_timesteps,
    step_limit,  # return once this many steps are done (a chunk)
    lr,
    gamma,
    eps_initial,
    eps_final,
    eps_fraction,
    eps_decay,  # <= 0: linear schedule over timesteps
    learning_starts,
    has_shaping,
    offset,  # (S, A) float64: RewardShaping.offset
    scale,  # (S, A) float64: RewardShaping.scale
    mu_table,  # (capacity + 1,) μ(t) of the episodes base, base + 1, ...
    window,
    stop_rule,  # 0 none, 1 paper, 2 settled
    tolerance,  # settled: largest Bellman residual along the greedy path
    track_greedy,  # play the greedy check after every episode
    pause_episode,  # pause at the end of an episode once this many episodes are done (a map change)
    pause_step,  # ... or once this many steps are done
    detect,  # pause after a step whose next state differs from belief_next (an unnoticed change)
    belief_next,  # (S, A) int64: the next state the learner expects (read only when detect)
    istate,  # int64 state (see the _* indices), resumable
    fstate,  # float64 state
    stamp,  # (S,) int64 scratch of greedy_check
    ep_len,  # (capacity,) int64 out: slot i is episode base + i
    ep_ret,  # float64 out: the unshaped return
    ep_success,  # bool out
    ep_collisions,  # int64 out
    ep_td_sum,  # float64 out: Σ|TD| of the episode's updates
    ep_td_count,  # int64 out
    g_ok,  # bool out: the greedy check after the episode reached the goal
    g_len,  # float64 out
    g_id,  # int64 out
    g_resid,  # float64 out
    plan_n,  # planning backups after each real step (0: none; sb3_iql.engine.sweeping)
    plan_theta,  # smallest Bellman error queued for a backup
    planner,  # SweepArrays: the learner's model and queue (read only when plan_n > 0)
    ep_backups,  # int64 out: planning backups of the episode
):
    n_actions = q.shape[1]
    capacity = ep_len.shape[0]
    s = istate[_S]
    t_ep = istate[_T_EP]
    coll = istate[_COLL]
    n_ep = istate[_N_EP]
    streak = istate[_STREAK]
    steps = istate[_STEPS]
    td_count = istate[_TD_COUNT]
    set_streak = istate[_SET_STREAK]
    last_id = istate[_LAST_ID]
    last_len = istate[_LAST_LEN]
    last_ok = istate[_LAST_OK] != 0
    mark = istate[_MARK]
    ep_tdn = istate[_EP_TD_COUNT]
    ep_bk = istate[_EP_BACKUPS]
    base = istate[_BASE]
    ret = fstate[_RET]
    eps = fstate[_EPS]
    td_sum = fstate[_TD_SUM]
    last_glen = fstate[_LAST_GLEN]
    ep_tds = fstate[_EP_TD_SUM]
    constant_eps = eps_decay > 0.0 or eps_initial == eps_final
    need_greedy = track_greedy or stop_rule == 2
    mu = mu_table[min(n_ep - base, mu_table.shape[0] - 1)]
    ties = np.empty(n_actions, dtype=np.int64)
    stopped = False
    pause = 0
    while steps < total_timesteps and steps < step_limit and n_ep - base < capacity:
        # ---- action: IQL._select_actions
        if steps < learning_starts or (eps > 0.0 and rng.random() < eps):
            a = int(rng.random() * n_actions)
        else:
            best = _max_q(q, s)
            k = 0
            for b in range(n_actions):
                if q[s, b] == best:
                    ties[k] = b
                    k += 1
            a = ties[0] if k == 1 else ties[int(rng.random() * k)]
        # ---- env step: GridEnv.step
        s2 = next_state[s, a]
        r_env = reward[s, a]
        r = np.float64(np.float32(r_env))  # DummyVecEnv's float32 reward buffer
        t_ep += 1
        ret += r_env
        if blocked[s, a]:
            coll += 1
        terminated = s2 == goal
        truncated = (t_ep >= max_steps) and not terminated
        steps += 1
        done = terminated or truncated
        if done:
            # Monitor's episode (IQL._track_first_env_episode, before the callbacks)
            slot = n_ep - base
            ep_len[slot] = t_ep
            ep_ret[slot] = ret
            ep_success[slot] = terminated
            ep_collisions[slot] = coll
            same = terminated and last_ok and last_len == t_ep
            streak = streak + 1 if same else (1 if terminated else 0)
            last_len = t_ep
            last_ok = terminated
            if need_greedy:
                mark += 1
                ok, glen, gid, gres = greedy_check(
                    q, next_state, reward, cost, blocked, goal, start, max_steps, gamma, has_shaping, offset,
                    scale, mu, stamp, mark,
                )  # fmt: skip
                g_ok[slot], g_len[slot], g_id[slot], g_resid[slot] = ok, glen, gid, gres
                same_path = ok and set_streak > 0 and gid == last_id and glen == last_glen
                set_streak = set_streak + 1 if same_path else (1 if ok else 0)
                last_id, last_glen = gid, glen
            n_ep += 1
            paper_holds = stop_rule == 1 and streak >= window
            settled_holds = stop_rule == 2 and set_streak >= window and g_resid[slot] <= tolerance
            if paper_holds or settled_holds:
                stopped = True
            if stopped:  # StopTrainingOnConvergence stops before this step's update
                ep_td_sum[slot] = ep_tds
                ep_td_count[slot] = ep_tdn
                ep_backups[slot] = ep_bk
                break
        # ---- TD update (after the callbacks in IQL.learn)
        if steps > learning_starts:
            if not done:
                s_boot = s2
            elif truncated:
                s_boot = s2  # terminal_observation
            else:
                s_boot = -1
            r_seen = r
            if has_shaping:
                r = r + offset[s, a] + mu * scale[s, a]
            if s_boot >= 0:
                r += gamma * _max_q(q, s_boot)
            td = r - q[s, a]
            q[s, a] += lr * td
            td_sum += abs(td)
            td_count += 1
            ep_tds += abs(td)
            ep_tdn += 1
            if plan_n > 0:  # prioritized sweeping on the learner's own model
                s_model = s_boot if s_boot >= 0 else TERMINAL
                ep_bk += plan_step(
                    q, planner, s, a, s_model, r_seen, plan_n, gamma, has_shaping, offset, scale, mu, plan_theta
                )
        if detect and s2 != belief_next[s, a]:
            pause |= 2
            istate[_DET_S], istate[_DET_A], istate[_DET_S2] = s, a, s2
        if not constant_eps:
            progress = 1.0 - steps / total_timesteps
            if (1 - progress) > eps_fraction:
                eps = eps_final
            else:
                eps = eps_initial + (1 - progress) * (eps_final - eps_initial) / eps_fraction
        if done:
            ep_td_sum[n_ep - 1 - base] = ep_tds
            ep_td_count[n_ep - 1 - base] = ep_tdn
            ep_backups[n_ep - 1 - base] = ep_bk
            ep_tds = 0.0
            ep_tdn = 0
            ep_bk = 0
            if eps_decay > 0.0:
                eps = max(eps_final, eps_initial * math.pow(eps_decay, float(n_ep)))
            mu = mu_table[min(n_ep - base, mu_table.shape[0] - 1)]
            s = start
            t_ep = 0
            ret = 0.0
            coll = 0
            if n_ep >= pause_episode or steps >= pause_step:
                pause |= 1
        else:
            s = s2
        if pause:
            break
    istate[_PAUSE] = pause
    istate[_S] = s
    istate[_T_EP] = t_ep
    istate[_COLL] = coll
    istate[_N_EP] = n_ep
    istate[_STREAK] = streak
    istate[_STEPS] = steps
    istate[_TD_COUNT] = td_count
    istate[_SET_STREAK] = set_streak
    istate[_STOPPED] = 1 if stopped else 0
    istate[_LAST_ID] = last_id
    istate[_LAST_LEN] = last_len
    istate[_LAST_OK] = 1 if last_ok else 0
    istate[_MARK] = mark
    istate[_EP_TD_COUNT] = ep_tdn
    istate[_EP_BACKUPS] = ep_bk
    fstate[_RET] = ret
    fstate[_EPS] = eps
    fstate[_TD_SUM] = td_sum
    fstate[_LAST_GLEN] = last_glen
    fstate[_EP_TD_SUM] = ep_tds


@dataclass(frozen=True)
class GridTables:
    """A deterministic grid env as the kernel sees it (all ``(S, A)`` arrays are C-contiguous).

    :param next_state: int64 next state of each move (the same state when blocked).
    :param reward: the env's reward of each move (``−cost``, plus the goal bonus on moves into the goal).
    :param cost: the move's Euclidean length (what ``path_length`` sums).
    :param blocked: whether the move collides.
    :param start: the start state.
    :param goal: the goal state.
    :param max_steps: the env's truncation horizon.
    """

    next_state: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    blocked: np.ndarray
    start: int
    goal: int
    max_steps: int

    @classmethod
    def from_env(cls, grid: Any) -> GridTables:
        """The tables of a :class:`~sb3_iql.GridEnv` (its move tables, goal bonus and horizon)."""
        t = grid.tables
        into_goal = t.next_state == grid.goal_state
        reward = -t.cost + np.where(into_goal & ~t.blocked, grid.goal_reward, 0.0)
        return cls(
            np.ascontiguousarray(t.next_state, dtype=np.int64),
            np.ascontiguousarray(reward, dtype=np.float64),
            np.ascontiguousarray(t.cost, dtype=np.float64),
            np.ascontiguousarray(t.blocked, dtype=np.bool_),
            int(grid.start_state),
            int(grid.goal_state),
            int(grid.max_steps),
        )


@dataclass(frozen=True)
class LearnSettings:
    """IQL's learning settings as numbers (``eps_decay = 0``: the linear schedule over timesteps)."""

    learning_rate: float
    gamma: float
    eps_initial: float = 0.0
    eps_final: float = 0.0
    eps_fraction: float = 0.1
    eps_decay: float = 0.0
    learning_starts: int = 0
    #: planning backups after each real step (0: none; :data:`~sb3_iql.engine.sweeping.UNTIL_EMPTY`)
    planning_steps: int = 0
    #: smallest Bellman error a planning backup is queued for
    planning_threshold: float = 1e-9

    @classmethod
    def from_model(cls, model: Any) -> LearnSettings:
        """The settings of an :class:`~sb3_iql.IQL` model (its learning rate must be a constant)."""
        if callable(model.learning_rate):
            raise ValueError("the compiled engine needs a constant learning_rate; use IQL.learn for schedules")
        return cls(
            float(model.learning_rate),
            float(model.gamma),
            float(model.exploration_initial_eps),
            float(model.exploration_final_eps),
            float(model.exploration_fraction),
            float(model.exploration_decay or 0.0),
            int(model.learning_starts),
            planning_budget(getattr(model, "planning_steps", 0)),
            float(getattr(model, "planning_threshold", 1e-9)),
        )


@dataclass(frozen=True)
class StopRule:
    """When the kernel stops: ``"none"``, ``"paper"`` (the paper's d: ``window`` equal successful
    episodes) or ``"settled"`` (the greedy path unchanged over ``window`` greedy checks and its largest
    Bellman residual at most ``tolerance``; see :mod:`sb3_iql.common.metrics`)."""

    rule: str = "none"
    window: int = 10
    tolerance: float = 1e-3

    def __post_init__(self) -> None:
        if self.rule not in STOP_RULES:
            raise ValueError(f"unknown stopping rule {self.rule!r}; valid: {', '.join(STOP_RULES)}")
        if int(self.window) != self.window or self.window < 1:
            raise ValueError(f"window must be a positive integer, got {self.window!r}")
        if not (isinstance(self.tolerance, int | float) and self.tolerance >= 0 and math.isfinite(self.tolerance)):
            raise ValueError(f"tolerance must be a finite number >= 0, got {self.tolerance!r}")


@dataclass
class Episodes:
    """Per-episode results of :func:`train_table` (arrays of the episodes run, in order).

    ``greedy_*`` hold the greedy check after each episode (empty unless it was played);
    ``initial_greedy`` is the check of the table before training, ``(success, length, id, residual)``.
    """

    lengths: np.ndarray
    returns: np.ndarray
    successes: np.ndarray
    collisions: np.ndarray
    td_sums: np.ndarray
    td_counts: np.ndarray
    greedy_success: np.ndarray
    greedy_length: np.ndarray
    greedy_id: np.ndarray
    greedy_residual: np.ndarray
    timesteps: int
    stopped: bool
    td_sum: float
    td_count: int
    exploration_rate: float
    initial_greedy: tuple[bool, float, int, float] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    #: planning backups of each episode (zeros without planning)
    backups: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: env steps at the end of each episode (counted from the run's start)
    ends: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: the arrays hold every ``stride``-th episode (1: all; :class:`~sb3_iql.utils.episode_sample.EpisodeSample`)
    stride: int = 1
    #: episodes run and planning backups taken (None: the arrays' own counts)
    episodes_run: int | None = None
    backups_run: int | None = None
    #: the last episodes' ``len``, ``ret`` and ``ok`` in full, whatever the stride
    tail: dict[str, np.ndarray] = field(default_factory=dict)
    #: the run's ``tds`` (Σ|TD|), ``tdn`` (TD updates) and ``bk`` (backups) up to each entry's episode
    running: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_episodes(self) -> int:
        return len(self.lengths) if self.episodes_run is None else self.episodes_run

    @property
    def complete(self) -> bool:
        """The arrays hold every episode (not decimated)."""
        return self.stride == 1

    @property
    def episode_index(self) -> np.ndarray:
        """The 0-based episode of each entry of the arrays."""
        return np.arange(len(self.lengths), dtype=np.int64) * self.stride

    @property
    def total_backups(self) -> int:
        """Planning backups over the whole run (beside :attr:`timesteps`, the env steps)."""
        return int(self.backups.sum()) if self.backups_run is None else self.backups_run


_BUFFERS = (
    ("len", np.int64),
    ("ret", np.float64),
    ("ok", np.bool_),
    ("coll", np.int64),
    ("tds", np.float64),
    ("tdn", np.int64),
    ("g_ok", np.bool_),
    ("g_len", np.float64),
    ("g_id", np.int64),
    ("g_res", np.float64),
    ("bk", np.int64),
)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation now (Linux ``MemAvailable``; elsewhere the free
    physical pages), or None where neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _check_room(capacity: int, limit: int | None, done: int, total: int) -> None:
    """Refuse, with one clear line, to grow the records to ``capacity`` episodes when the new buffers
    would not fit in ``limit`` bytes (half of it: the old buffers live while they are copied)."""
    need = capacity * EPISODE_BYTES
    if limit is not None and need > limit // 2:
        raise MemoryError(
            f"the per-episode records of {capacity:,} episodes need {need / 1e9:.2f} GB, more than the "
            f"{limit / 2e9:.2f} GB that can be spared (after {done:,} of {total:,} steps): train with a smaller "
            "total_timesteps or a stopping rule; the Q-table keeps what was learned so far"
        )


#: fields of the records a run keeps: the kernel's buffers, and at each episode's end the run's env
#: steps, Σ|TD|, TD updates and planning backups so far
_SAMPLE_FIELDS = {**dict(_BUFFERS), "end": np.int64, "tds_cum": np.float64, "tdn_cum": np.int64, "bk_cum": np.int64}
#: episodes the kernel's buffers hold before they are flushed into the records (≈ 5 MB)
FLUSH_EPISODES = 1 << 16
#: bytes of the records of one episode
EPISODE_BYTES = sum(np.dtype(dtype).itemsize for dtype in _SAMPLE_FIELDS.values())


def _grow(buffers: dict[str, np.ndarray], capacity: int) -> dict[str, np.ndarray]:
    out = {}
    for name, dtype in _BUFFERS:
        new = np.zeros(capacity, dtype=dtype)
        old = buffers.get(name)
        if old is not None:
            new[: len(old)] = old
        out[name] = new
    return out


def train_table(
    q: np.ndarray,
    rng: np.random.Generator,
    tables: GridTables,
    settings: LearnSettings,
    total_timesteps: int,
    shaping: Any = None,
    stop: StopRule | None = None,
    track_greedy: bool = False,
    chunk_steps: int = 1 << 24,
    progress: Callable[[int, int], None] | None = None,
    initial_capacity: int = 1024,
    versions: Any = None,
    handler: Any = None,
    episode_offset: int = 0,
    memory_limit: int | None = None,
    planner: SweepArrays | None = None,
    keep_episodes: int | None = DEFAULT_LIMIT,
    trackers: Sequence[Any] = (),
    watch: Any = None,
) -> Episodes:
    """Train ``q`` in place for up to ``total_timesteps`` steps (or until ``stop`` fires).

    :param q: the ``(S, A)`` float64 C-contiguous table.
    :param rng: the learner's generator (``np.random.default_rng(seed)``): its stream is the model's.
    :param tables: the grid (:class:`GridTables`).
    :param settings: the learning settings (:class:`LearnSettings`).
    :param total_timesteps: the step budget (any size: memory is bounded by ``keep_episodes``).
    :param shaping: a :class:`~sb3_iql.iql.uch.RewardShaping` (``offset``, ``scale``, ``mu(t)``) or None.
    :param stop: the stopping rule (default: none).
    :param track_greedy: play the greedy check after every episode even when the rule does not need it.
    :param chunk_steps: steps per kernel call; ``progress(steps_done, total)`` is called after each.
    :param initial_capacity: episodes the buffers hold before they first double.
    :param versions: a changing map (:class:`~sb3_iql.engine.versions.VersionedTables`): ``tables`` is
        ignored, the kernel runs on the current version's tables (and shaping tables) and switches at
        the episode boundaries where changes are due; ``stop`` only applies once no change is left.
    :param handler: the learner's :class:`~sb3_iql.engine.versions.ChangeHandler` (told of each
        switch; with ``handler.detect``, paused after every transition that contradicts its belief).
    :param episode_offset: episodes already run by this learner (μ(t) continues from there).
    :param memory_limit: bytes the per-episode records may take (None: the memory available when they
        grow, :func:`available_memory`); a run that would need more stops with a ``MemoryError``
        (``q`` keeps what was learned) instead of exhausting the machine.
    :param planner: the learner's model (:func:`~sb3_iql.engine.sweeping.new_model`), updated in place;
        needed when ``settings.planning_steps > 0`` (prioritized sweeping after every real step).
    :param keep_episodes: per-episode records kept in full (the returned :class:`Episodes`' arrays);
        past that many episodes they are decimated (:class:`~sb3_iql.utils.episode_sample.EpisodeSample`), so a run
        of any budget holds bounded memory. None: keep every episode (``memory_limit`` guards it).
    :param trackers: :class:`~sb3_iql.common.metrics.ConvergenceTracker` s fed every episode in order (with
        the restarts of a changing map): exact d and settled rule whatever the records keep.
    :param watch: an :class:`~sb3_iql.common.recovery.OptimumWatch` fed every episode's greedy check (exact
        time to the optimum); needs the greedy checks (``track_greedy`` or the settled rule).
    """
    if int(chunk_steps) != chunk_steps or chunk_steps < 1:
        raise ValueError(f"chunk_steps must be a positive integer, got {chunk_steps!r}")
    if int(initial_capacity) != initial_capacity or initial_capacity < 1:
        raise ValueError(f"initial_capacity must be a positive integer, got {initial_capacity!r}")
    if versions is not None:
        tables = versions.tables[versions.version]
    if q.dtype != np.float64 or not q.flags.c_contiguous or q.shape != tables.next_state.shape:
        raise ValueError(f"q must be a C-contiguous float64 array of shape {tables.next_state.shape}")
    total = int(total_timesteps)
    plan_n = int(settings.planning_steps)
    if plan_n < 0:
        raise ValueError(f"planning_steps must be >= 0, got {plan_n}")
    if plan_n > 0 and (planner is None or planner.next.shape != q.shape):
        raise ValueError(f"planning_steps > 0 needs a planner (sweeping.new_model) of shape {q.shape}")
    if planner is None:
        planner = _NO_PLANNER
    theta = float(settings.planning_threshold)
    stop = stop or StopRule()
    has_shaping = shaping is not None
    offset = np.ascontiguousarray(shaping.offset) if has_shaping else np.zeros((1, 1))
    scale = np.ascontiguousarray(shaping.scale) if has_shaping else np.zeros((1, 1))
    version = 0 if versions is None else int(versions.version)
    if versions is not None and has_shaping and versions.shaping_of(version) is not None:
        offset, scale = versions.shaping_of(version)
    detect = handler is not None and bool(handler.detect)
    belief = np.ascontiguousarray(handler.belief_next, dtype=np.int64) if detect else np.zeros((1, 1), np.int64)
    never = np.iinfo(np.int64).max // 4
    istate = np.zeros(_N_ISTATE, dtype=np.int64)
    fstate = np.zeros(_N_FSTATE, dtype=np.float64)
    istate[_S] = tables.start
    fstate[_EPS] = settings.eps_initial
    stamp = np.zeros(q.shape[0], dtype=np.int64)
    initial = None
    if track_greedy or stop.rule == "settled":
        mu0 = shaping.mu(int(episode_offset)) if has_shaping else 0.0
        istate[_MARK] = 1
        ok, glen, gid, gres = greedy_check(
            q, tables.next_state, tables.reward, tables.cost, tables.blocked, tables.goal, tables.start,
            tables.max_steps, settings.gamma, has_shaping, offset, scale, mu0, stamp, 1,
        )  # fmt: skip
        initial = (bool(ok), float(glen), int(gid), float(gres))
    keep = check_limit(keep_episodes)
    greedy = track_greedy or stop.rule == "settled"
    if watch is not None and not greedy:
        raise ValueError("an OptimumWatch needs the greedy checks: track_greedy=True or the settled rule")
    sample = EpisodeSample(_SAMPLE_FIELDS, keep)
    capacity = max(1, int(initial_capacity))
    buffers = _grow({}, capacity)
    mu_table, mu_from = np.zeros(1), -1
    done_steps = 0
    base = 0  # episodes already flushed into the sample
    run = {"end": 0, "bk_cum": 0, "tds_cum": 0.0, "tdn_cum": 0}  # totals of the flushed episodes

    def flush(last: bool = False) -> None:
        n_new = int(istate[_N_EP]) - base
        if n_new <= 0 and not last:  # the last one still tells the trackers of a change after the last episode
            return
        if keep is None:
            _check_room(sample.n_episodes + n_new, memory_limit if memory_limit is not None else available_memory(),
                        done_steps, total)  # fmt: skip
        block = {k: v[:n_new] for k, v in buffers.items()}
        block["ret"] = np.round(block["ret"], 6)  # Monitor rounds episode returns to 6 decimals
        for total_name, name in (("end", "len"), ("bk_cum", "bk"), ("tds_cum", "tds"), ("tdn_cum", "tdn")):
            block[total_name] = run[total_name] + np.cumsum(block[name])
            run[total_name] = block[total_name][-1] if n_new else run[total_name]
        switches = versions.switches if versions is not None else ()
        checks = (block["g_ok"], block["g_len"], block["g_id"], block["g_res"]) if greedy else None
        for tracker in trackers:
            tracker.extend_run(block["len"], block["ret"], block["ok"], checks, switches, first_episode=base)
        if watch is not None:
            watch.extend(block["g_ok"], block["g_len"], block["len"], block["bk"], switches, first_episode=base)
        sample.extend(block)

    offset_ep = int(episode_offset)
    detections: list[tuple[int, int, int, int, int]] = []
    reopening = handler is not None and bool(getattr(handler, "reopening", False))
    seen = int(handler.episodes) if reopening else 0  # the handler's episodes before this run
    while True:
        if len(mu_table) < capacity + 1 or mu_from != base:
            mu_table, mu_from = _mu_table(shaping, offset_ep + base, capacity + 1), base
        limit = min(total, done_steps + int(chunk_steps))
        pause_ep, pause_step = never, never
        rule = STOP_RULES[stop.rule]
        if versions is not None:
            pause_ep, pause_step = versions.pause_points(version, int(istate[_N_EP]), done_steps)
            rule = rule if version >= versions.last else 0  # no stopping before the last change
        if reopening:  # a noticed learner's next re-opening round (sb3_iql.changing.adapter.MapAdapter.reopen)
            pause_ep = min(pause_ep, max(int(istate[_N_EP]), int(handler.next_reopen) - seen))
            rule = rule if handler.may_stop else 0
        _learn_kernel(
            q, rng, tables.next_state, tables.reward, tables.cost, tables.blocked, tables.goal, tables.start,
            tables.max_steps, total, limit, settings.learning_rate, settings.gamma, settings.eps_initial,
            settings.eps_final, settings.eps_fraction, settings.eps_decay, settings.learning_starts, has_shaping,
            offset, scale, mu_table, stop.window, rule, float(stop.tolerance), bool(track_greedy), pause_ep,
            pause_step, detect, belief, istate, fstate, stamp, buffers["len"], buffers["ret"], buffers["ok"],
            buffers["coll"], buffers["tds"], buffers["tdn"], buffers["g_ok"], buffers["g_len"], buffers["g_id"],
            buffers["g_res"], plan_n, float(settings.planning_threshold), planner, buffers["bk"],
        )  # fmt: skip
        done_steps = int(istate[_STEPS])
        pause = int(istate[_PAUSE])
        istate[_PAUSE] = 0
        if pause & 2:  # the learner reacts to the transition first: it happened on the old version
            n_ep_now = int(istate[_N_EP])
            episode = n_ep_now - 1 if istate[_T_EP] == 0 else n_ep_now
            detections.append((episode, done_steps, int(istate[_DET_S]), int(istate[_DET_A]), int(istate[_DET_S2])))
            handler.on_detect(q, int(istate[_DET_S]), int(istate[_DET_A]), int(istate[_DET_S2]))
            belief = np.ascontiguousarray(handler.belief_next, dtype=np.int64)
            _forget_untried(planner if plan_n > 0 else None, handler)
            if plan_n > 0:
                mu_now = float(mu_table[min(int(istate[_N_EP]) - base, len(mu_table) - 1)])
                after_change(q, planner, settings.gamma, (offset, scale) if has_shaping else None, mu_now, theta)
        if reopening:  # the stopping episode is not counted: the step loop stops before its end's bookkeeping
            handler.episodes = seen + int(istate[_N_EP]) - (1 if istate[_STOPPED] else 0)
        new = version if versions is None or not pause & 1 else versions.due(version, int(istate[_N_EP]), done_steps)
        if new != version:
            old_tables = tables
            if handler is not None:
                handler.on_change(q, version, new)
                if detect:
                    belief = np.ascontiguousarray(handler.belief_next, dtype=np.int64)
            version = new
            versions.switches.append((int(istate[_N_EP]), done_steps, version))
            # both stopping rules start afresh on the new map (ConvergenceTracker.restart)
            istate[_STREAK] = istate[_SET_STREAK] = istate[_LAST_OK] = 0
            tables = versions.tables[version]
            if has_shaping and versions.shaping_of(version) is not None:
                offset, scale = versions.shaping_of(version)
            if plan_n > 0 and handler is not None:
                told = None
                if told_of(handler):
                    told = (old_tables.next_state, tables.next_state, tables.reward, tables.blocked, tables.goal)
                mu_now = float(mu_table[min(int(istate[_N_EP]) - base, len(mu_table) - 1)])
                shp = (offset, scale) if has_shaping else None
                after_change(q, planner, settings.gamma, shp, mu_now, theta, told)
        if pause & 1 and reopening and handler.episodes >= handler.next_reopen:
            mu_now = float(mu_table[min(int(istate[_N_EP]) - base, len(mu_table) - 1)])
            belief = reopen_round(
                q, handler, planner if plan_n > 0 else None, settings, (offset, scale) if has_shaping else None, mu_now
            )
        if progress is not None and not pause:
            progress(done_steps, total)
        if istate[_STOPPED] or done_steps >= total:
            break
        if istate[_N_EP] - base >= capacity:
            if capacity < FLUSH_EPISODES:
                capacity *= 2
                buffers = _grow(buffers, capacity)
            else:  # the buffers are full: their episodes go to the trackers and the sample
                flush()
                base = int(istate[_N_EP])
                istate[_BASE] = base
    flush(last=True)
    cut = {k: sample[k] for k in sample.fields}
    if not greedy:
        for k in ("g_ok", "g_len", "g_id", "g_res"):
            cut[k] = cut[k][:0]
    return Episodes(
        lengths=cut["len"],
        returns=cut["ret"],
        successes=cut["ok"],
        collisions=cut["coll"],
        td_sums=cut["tds"],
        td_counts=cut["tdn"],
        greedy_success=cut["g_ok"],
        greedy_length=cut["g_len"],
        greedy_id=cut["g_id"],
        greedy_residual=cut["g_res"],
        timesteps=done_steps,
        stopped=bool(istate[_STOPPED]),
        td_sum=float(fstate[_TD_SUM]),
        td_count=int(istate[_TD_COUNT]),
        exploration_rate=float(fstate[_EPS]),
        initial_greedy=initial,
        extra=_extra(versions, version, handler, detections),
        backups=cut["bk"],
        ends=cut["end"],
        stride=sample.stride,
        episodes_run=sample.n_episodes,
        backups_run=int(run["bk_cum"]),
        running={k: cut[k + "_cum"] for k in ("tds", "tdn", "bk")},
        tail={k: sample.last(k) for k in ("len", "ret", "ok")},
    )


def reopen_round(
    q: np.ndarray,
    handler: Any,
    planner: SweepArrays | None,
    settings: LearnSettings,
    shaping: tuple[np.ndarray, np.ndarray] | None,
    mu: float,
) -> np.ndarray:
    """A noticed learner's re-opening round (:meth:`sb3_iql.changing.adapter.MapAdapter.reopen`): its planning
    model forgets the moves whose outcome is untried again, and the sweep is seeded. The new belief."""
    handler.reopen(q)
    _forget_untried(planner, handler)
    if planner is not None:
        after_change(q, planner, settings.gamma, shaping, mu, float(settings.planning_threshold))
    return np.ascontiguousarray(handler.belief_next, dtype=np.int64)


def _forget_untried(planner: SweepArrays | None, handler: Any) -> None:
    """The planning model (if any) forgets the moves the handler made untried; the list is drained
    either way."""
    take = getattr(handler, "take_untried", None)
    for s, a in take() if take is not None else ():
        if planner is not None:
            record(planner, s, a, UNKNOWN, 0.0)


def told_of(handler: Any) -> bool:
    """Whether a change handler is given each new map (a ``"told"`` learner), not left to notice it."""
    return getattr(handler, "knowledge", None) == "told"


def _extra(versions: Any, version: int, handler: Any, detections: list) -> dict[str, Any]:
    """``Episodes.extra`` of a changing map: the final ``version``, the ``switches`` (episode, step, new
    version) and the learner's ``detections`` (episode, step, state, action, observed next state)."""
    out: dict[str, Any] = {}
    if versions is not None:
        out |= {"version": version, "switches": list(versions.switches)}
    if handler is not None:
        out["detections"] = detections
    return out


def _mu_table(shaping: Any, first: int, n: int) -> np.ndarray:
    """μ(t) for the episodes ``first .. first + n - 1`` (zeros without shaping)."""
    if shaping is None:
        return np.zeros(n)
    mu_array = getattr(shaping, "mu_array", None)
    if mu_array is not None:
        return np.ascontiguousarray(mu_array(np.arange(first, first + n)), dtype=np.float64)
    return np.array([shaping.mu(t) for t in range(first, first + n)], dtype=np.float64)
