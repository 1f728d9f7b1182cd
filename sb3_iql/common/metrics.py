"""The paper's evaluation metrics (§3.3, eq. 9), as pure numpy functions.

A *trial* is a training episode. Over a window of ``W`` consecutive episodes (paper: 10):

* ``d``: the 1-based index of the first episode that opens a window of ``W`` episodes which
  all reach the goal and whose lengths have standard deviation 0 (all equal). A window of
  truncated episodes also has standard deviation 0, so only successful episodes count.
* ``η = d + W``: the trial at which that steady state is established (the paper's tables always
  have ``η − d = 10``).
* ``e``: the mean (unshaped) return of the ``W`` episodes of that window.

``J`` (eq. 9) compares an improved algorithm (2) with the original (1):
``J = mean((η1 − η2)/η1, (d1 − d2)/d1, (e2 − e1)/|e1|) · 100 %``. The paper prints the last term
as ``(e1 − e2)/e2``; its own Table 12 only follows from Tables 9–11 with ``(e2 − e1)/|e1|``
(10×10: 15.29 %, 16.33 %, 7.23 % → 12.95 %).

**The paper's d does not mean converged.** Ten equal successful episodes can happen while the
table is still changing (the values along the path keep falling and an alternative becomes greedy
later): plain Q-learning "converged" by d with greedy paths 4–13 % above the optimum on 64×64 and
128×128 maps. The **settled** rule (:func:`settled_episode`, :class:`ConvergenceTracker`) is what the
stopping callbacks use by default. After every training episode the learner's deterministic greedy
path is played from the start (the *greedy check*, :func:`sb3_iql.engine.greedy_check`); the rule
holds at an episode when

* the greedy paths of the last ``W`` checks are the same path (same cells, same length) and reach
  the goal, and
* the largest Bellman residual ``|r' + γ max_a' Q(s', a') − Q(s, a)|`` along the latest greedy path
  is at most ``tolerance`` (``r'``: the reward the update uses, shaping included).

Why that certifies the path: with a deterministic env and an optimistic table (every entry at least
its true value, which Q-learning keeps once it holds), a greedy path whose values equal its own
return (residuals 0) has a return no alternative can beat, since every alternative's true value is
at most its optimistic entry, which is below the path's. A residual ``δ`` per step bounds the error
by the sum of the residuals along the path. The paper's Table 7 lists a "convergence target" of
0.25; ``preset="paper"`` reads it as this tolerance, which its own stopping rule (the paper's d)
never reads: inert there (``IQL.inert_settings()``).

``time_to_optimum`` measures (with an exact planner's optimum, for measurement only) the first step
after which the greedy path stays optimal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from sb3_iql.engine.records import EPISODE_FIELDS, GREEDY_FIELDS, GreedyCheck
from sb3_iql.engine.rules import paper_continues, paper_holds, settled_continues, settled_holds, streak_after
from sb3_iql.engine.settings import CONVERGENCE_RULES
from sb3_iql.utils.episode_sample import DEFAULT_LIMIT, EpisodeSample


@dataclass(frozen=True)
class Convergence:
    """Result of :func:`convergence`; ``eta``, ``d`` and ``e`` are ``None`` if not converged."""

    eta: int | None
    d: int | None
    e: float | None
    window: int
    n_episodes: int
    #: episodes before the stretch measured: 0, or on a changing map the 0-based episode at which the
    #: last map change took effect (``eta`` and ``d`` still count from the start of training)
    since: int = 0

    @property
    def converged(self) -> bool:
        return self.d is not None


def convergence(
    episode_lengths: Sequence[int] | np.ndarray,
    episode_returns: Sequence[float] | np.ndarray,
    window: int = 10,
    successes: Sequence[bool] | np.ndarray | None = None,
    since: int = 0,
) -> Convergence:
    """The paper's ``η``, ``d`` and ``e`` of a sequence of training episodes.

    :param episode_lengths: steps of each episode, in training order.
    :param episode_returns: unshaped return of each episode.
    :param window: ``W``, the number of consecutive identical successful episodes required.
    :param successes: whether each episode reached the goal; ``None`` treats every episode as
        successful (use it only when truncated episodes are impossible or already removed).
    :param since: measure only the episodes from this 0-based index on (a changing map: the last
        change's episode, :func:`last_change`); ``eta`` and ``d`` still count from episode 1.
    """
    if since:
        lengths, returns = np.asarray(episode_lengths)[since:], np.asarray(episode_returns)[since:]
        ok_tail = None if successes is None else np.asarray(successes)[since:]
        tail = convergence(lengths, returns, window, ok_tail)
        if tail.d is None or tail.eta is None:
            return Convergence(None, None, None, window, tail.n_episodes + since, since)
        return Convergence(tail.eta + since, tail.d + since, tail.e, window, tail.n_episodes + since, since)
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    lengths = np.asarray(episode_lengths, dtype=np.int64)
    returns = np.asarray(episode_returns, dtype=np.float64)
    if lengths.shape != returns.shape or lengths.ndim != 1:
        raise ValueError(
            f"episode_lengths and episode_returns must be 1-D of equal length, got {lengths.shape} and {returns.shape}"
        )
    ok = np.ones(len(lengths), dtype=bool) if successes is None else np.asarray(successes, dtype=bool)
    if ok.shape != lengths.shape:
        raise ValueError(f"successes must have the shape of episode_lengths, got {ok.shape}")
    tracker = ConvergenceTracker(window, greedy_checks=False)  # the rule as every engine applies it
    tracker.extend(lengths, returns, ok)
    if tracker.result is None:
        return Convergence(None, None, None, window, len(lengths))
    return replace(tracker.result, n_episodes=len(lengths))


#: the settled rule's default tolerance on the largest Bellman residual along the greedy path
DEFAULT_TOLERANCE = 1e-3


class ConvergenceTracker:
    """Incremental :func:`convergence` (the paper's d) and settled rule for a stream of episodes
    (O(1) per episode, O(W) state: exact for a run of any length).

    The episodes and greedy checks seen are kept in :attr:`history` and :attr:`checks`
    (:class:`~sb3_iql.utils.episode_sample.EpisodeSample`: every one up to ``keep_episodes``, then every
    ``stride``-th); the rules never read them.

    :param window: ``W`` of the paper's rule (and of the settled rule, unless ``settled_window`` is given).
    :param tolerance: the settled rule's largest Bellman residual along the greedy path.
    :param version: the map version the first episode runs on.
    :param keep_episodes: episodes kept in full in :attr:`history` before it decimates (None: all).
    :param greedy_checks: use the greedy checks it is given (False: the paper's rule alone, as a
        stopping callback of that rule, which never plays them).
    :param settled_window: ``W`` of the settled rule (None: ``window``); 1 for a learner whose single greedy
        check certifies its path (``IQL.settled_window``).
    """

    def __init__(
        self,
        window: int = 10,
        tolerance: float = DEFAULT_TOLERANCE,
        version: int = 0,
        keep_episodes: int | None = DEFAULT_LIMIT,
        greedy_checks: bool = True,
        settled_window: int | None = None,
    ) -> None:
        if window < 1 or (settled_window is not None and settled_window < 1):
            raise ValueError(f"window must be >= 1, got {window}, {settled_window}")
        if not (tolerance >= 0 and np.isfinite(tolerance)):
            raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance}")
        self.window = window
        self.settled_window = window if settled_window is None else int(settled_window)
        self.tolerance = float(tolerance)
        self.greedy_checks = bool(greedy_checks)
        #: the episodes seen and the greedy checks: fields of the per-episode record (``EPISODE_FIELDS``)
        self.history = EpisodeSample(_HISTORY_FIELDS, keep_episodes, 0)
        self.checks = EpisodeSample(_CHECK_FIELDS, keep_episodes, 0)
        self._streak = 0
        self._settled_streak = 0
        self._last_len, self._last_ok = 0, False  # the previous episode of this stretch (False: none)
        self._last_check: GreedyCheck | None = None
        self._recent = np.zeros(0)  # the last W returns
        self.result: Convergence | None = None
        #: 1-based episode at which the settled rule first held (None: not yet)
        self.settled: int | None = None
        #: 0-based episode from which the rules are measured (:meth:`restart`), and its map version
        self.since = 0
        self.version = int(version)

    def __setstate__(self, state: dict) -> None:
        """Unpickle, upgrading a tracker saved with its history in lists (before it was bounded) or under the
        record's names before it had one vocabulary (``ok``; the checks' ``ok``, ``length``, ``id``, ``res``)."""
        if "history" in state:
            state["history"].rename({"ok": "success"})
            state["checks"].rename(dict(zip(("ok", "length", "id", "res"), GREEDY_FIELDS, strict=True)))
        else:
            lengths, returns = state.pop("lengths"), state.pop("returns")
            successes, greedy = state.pop("successes"), state.pop("greedy")
            fresh = ConvergenceTracker(state["window"], state["tolerance"], state.get("version", 0))
            ok = np.array(successes, bool)
            fresh.history.extend(
                {"length": np.array(lengths, np.int64), "ret": np.array(returns, float), "success": ok}
            )
            if greedy:
                cols = list(zip(*greedy, strict=True))
                named = zip(_CHECK_FIELDS.items(), cols, strict=True)
                fresh.checks.extend({k: np.array(c, dtype=dtype) for (k, dtype), c in named})
            since, w = int(state.get("since", 0)), int(state["window"])
            in_stretch = len(lengths) > since
            state |= {
                "history": fresh.history,
                "checks": fresh.checks,
                "greedy_checks": True,
                "_last_len": int(lengths[-1]) if in_stretch else 0,
                "_last_ok": bool(successes[-1]) if in_stretch else False,
                "_last_check": GreedyCheck(*greedy[-1]) if greedy else None,
                "_recent": np.array(returns[max(since, len(returns) - w) :], dtype=float),
            }
        last = state.get("_last_check")
        if last is not None and not isinstance(last, GreedyCheck):  # pickled while it was a plain tuple
            state["_last_check"] = GreedyCheck(*last)
        state.setdefault("settled_window", state["window"])  # pickled before the settled rule had its own
        self.__dict__.update(state)

    @property
    def n_episodes(self) -> int:
        """Episodes seen."""
        return self.history.n_episodes

    @property
    def lengths(self) -> np.ndarray:
        """The kept episodes' lengths (every episode's while :attr:`history` is complete)."""
        return self.history["length"]

    @property
    def returns(self) -> np.ndarray:
        return self.history["ret"]

    @property
    def successes(self) -> np.ndarray:
        return self.history["success"]

    @property
    def greedy(self) -> list[GreedyCheck]:
        """The kept greedy checks."""
        columns = (self.checks[name].tolist() for name in GREEDY_FIELDS)
        return [GreedyCheck(*check) for check in zip(*columns, strict=True)]

    def restart(self, version: int = 0) -> None:
        """Measure both rules afresh from the next episode (a map change took effect there): the
        episodes before it stay recorded, ``result`` and ``settled`` are forgotten until they hold
        again on episodes from here on. Episode numbers still count from the start of training."""
        self.since, self.version = self.n_episodes, int(version)
        self._streak = self._settled_streak = 0
        self._last_ok = False
        self._recent = np.zeros(0)
        self.result, self.settled = None, None

    def holds(self, rule: str) -> bool:
        """Whether ``rule`` (``"paper"`` or ``"settled"``) holds after the latest episode."""
        if rule == "paper":
            return bool(paper_holds(self._streak, self.window))
        if rule == "settled":
            last = self._last_check
            return last is not None and bool(
                settled_holds(self._settled_streak, self.settled_window, last.residual, self.tolerance)
            )
        raise ValueError(f"unknown stopping rule {rule!r}; valid: {', '.join(CONVERGENCE_RULES)}")

    def add(
        self, length: int, ret: float, success: bool, greedy: GreedyCheck | None = None, version: int | None = None
    ) -> Convergence | None:
        """Record one episode (and the greedy check after it, for the settled rule); returns the
        paper's :class:`Convergence` once (the first time it converges). ``version``: the map
        version the episode ran on; a new one :meth:`restart` s both rules first."""
        if version is not None and version != self.version:
            self.restart(version)
        length, ret, success = int(length), float(ret), bool(success)
        same = bool(paper_continues(self._last_ok, self._last_len, success, length))
        self._streak = streak_after(self._streak, same, success)
        self._last_len, self._last_ok = length, success
        self.history.append((length, ret, success))
        self._recent = np.append(self._recent[1 - self.window :] if self.window > 1 else self._recent[:0], ret)
        n = self.n_episodes
        if greedy is not None and self.greedy_checks:
            check = GreedyCheck.of(greedy)
            last = self._last_check
            prev_ok = self._settled_streak > 0
            same_path = last is not None and bool(
                settled_continues(prev_ok, last.path_id, last.length, check.success, check.path_id, check.length)
            )
            self._settled_streak = streak_after(self._settled_streak, same_path, check.success)
            self._last_check = check
            self.checks.append(check)
            if self.settled is None and self.holds("settled"):
                self.settled = n
        if self.result is None and self.holds("paper"):
            k = n - self.window
            self.result = Convergence(
                eta=k + 1 + self.window,
                d=k + 1,
                e=float(np.mean(self._recent)),
                window=self.window,
                n_episodes=n,
                since=self.since,
            )
            return self.result
        return None

    def extend(
        self,
        lengths: np.ndarray,
        returns: np.ndarray,
        successes: np.ndarray,
        greedy: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """:meth:`add` for many episodes at once (vectorised; the same state afterwards).

        :param greedy: the greedy checks' ``(success, length, id, residual)`` arrays, or None.
        """
        lengths = np.asarray(lengths, dtype=np.int64)
        ok = np.asarray(successes, dtype=bool)
        m = len(lengths)
        if m == 0:
            return
        base, w = self.n_episodes, self.window
        rets = np.asarray(returns, dtype=np.float64)
        # each episode's predecessor: the last one seen, then the block's own
        prev_ok, prev_len = _preceded(self._last_ok, ok), _preceded(self._last_len, lengths)
        streak = _streaks(ok, paper_continues(prev_ok, prev_len, ok, lengths), self._streak)
        recent = np.concatenate([self._recent, rets])
        hits = np.flatnonzero(paper_holds(streak, w))
        if len(hits) and self.result is None:
            i = int(hits[0])
            k = i + 1 - w  # the window's first episode, in this block (< 0: it began in an earlier one)
            at = len(self._recent)
            self.result = Convergence(
                eta=base + i + 2,
                d=base + k + 1,
                e=float(np.mean(recent[at + k : at + i + 1])),
                window=w,
                n_episodes=base + i + 1,
                since=self.since,
            )
        self.history.extend({"length": lengths, "ret": rets, "success": ok})
        self._streak, self._last_len, self._last_ok = int(streak[-1]), int(lengths[-1]), bool(ok[-1])
        self._recent = recent[-w:]
        if greedy is not None and self.greedy_checks:
            self._extend_checks(base, greedy)

    def _extend_checks(self, base: int, greedy: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> None:
        """The settled rule over the greedy checks after the episodes ``base + 1, ...`` (:meth:`extend`)."""
        success, length, path_id, residual = (
            np.asarray(values, dtype=EPISODE_FIELDS[name]) for values, name in zip(greedy, GREEDY_FIELDS, strict=True)
        )
        last = self._last_check if self._settled_streak > 0 else None  # None: no successful check before the block
        first = (True, last.path_id, last.length) if last is not None else (False, 0, 0.0)
        prev_ok, prev_id, prev_len = (_preceded(f, v) for f, v in zip(first, (success, path_id, length), strict=True))
        same_path = settled_continues(prev_ok, prev_id, prev_len, success, path_id, length)
        settled_streak = _streaks(success, same_path, self._settled_streak)
        self._settled_streak = int(settled_streak[-1])
        self._last_check = GreedyCheck.of((success[-1], length[-1], path_id[-1], residual[-1]))
        self.checks.extend(dict(zip(GREEDY_FIELDS, (success, length, path_id, residual), strict=True)))
        hold = np.flatnonzero(settled_holds(settled_streak, self.settled_window, residual, self.tolerance))
        if len(hold) and self.settled is None:
            self.settled = base + int(hold[0]) + 1

    def extend_run(
        self,
        lengths: np.ndarray,
        returns: np.ndarray,
        successes: np.ndarray,
        greedy: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
        switches: Sequence[tuple[int, int, int]] = (),
        first_episode: int = 0,
    ) -> None:
        """:meth:`extend` for a run on a changing map: :meth:`restart` at each of its ``switches``
        (``(episode, step, new version)``, the episodes counted within the run, whose episode
        ``first_episode`` is the first of these)."""
        n = len(lengths)
        due = [(int(ep) - first_episode, int(v)) for ep, _, v in switches if 0 <= int(ep) - first_episode <= n]
        edges = [0, *(ep for ep, _ in due), n]
        versions = [self.version, *(v for _, v in due)]
        for k in range(len(versions)):
            lo, hi = edges[k], edges[k + 1]
            if k and lo == n:  # a change after the last episode: the next episode restarts
                break
            if k:
                self.restart(versions[k])
            part = None if greedy is None else (greedy[0][lo:hi], greedy[1][lo:hi], greedy[2][lo:hi], greedy[3][lo:hi])
            self.extend(lengths[lo:hi], returns[lo:hi], successes[lo:hi], part)

    @property
    def converged(self) -> bool:
        return self.result is not None


#: the fields of a tracker's :attr:`~ConvergenceTracker.history` and :attr:`~ConvergenceTracker.checks`
_HISTORY_FIELDS = {name: EPISODE_FIELDS[name] for name in ("length", "ret", "success")}
_CHECK_FIELDS = {name: EPISODE_FIELDS[name] for name in GREEDY_FIELDS}


def _preceded(first: object, values: np.ndarray) -> np.ndarray:
    """Each value's predecessor in a block: ``first`` (the last one before the block), then the block's own."""
    return np.concatenate([np.asarray([first], dtype=values.dtype), values[:-1]])


def _streaks(ok: np.ndarray, continues: np.ndarray, carry: int = 0) -> np.ndarray:
    """:func:`~sb3_iql.engine.rules.streak_after` over a block: ``streak[i] = streak[i-1] + 1`` where ``ok[i]``
    and ``continues[i]``, 1 where only ``ok[i]``, else 0, with ``streak[-1] = carry`` (vectorised)."""
    index = np.arange(len(ok))
    start = np.maximum.accumulate(np.where(ok & ~continues, index, -1))
    return np.where(ok, np.where(start >= 0, index - start + 1, index + 1 + carry), 0)


def settled_episode(
    greedy_success: Sequence[bool] | np.ndarray,
    greedy_length: Sequence[float] | np.ndarray,
    greedy_path_id: Sequence[int] | np.ndarray,
    greedy_residual: Sequence[float] | np.ndarray,
    window: int = 10,
    tolerance: float = DEFAULT_TOLERANCE,
    since: int = 0,
) -> int | None:
    """The 1-based episode at which the settled rule first holds on recorded greedy checks (one per
    episode, taken after it), or None. The same rule as :class:`ConvergenceTracker` and the kernel.

    :param since: look only from this 0-based episode on (a changing map: :func:`last_change`).
    """
    tracker = ConvergenceTracker(window, tolerance)
    checks = zip(greedy_success, greedy_length, greedy_path_id, greedy_residual, strict=True)
    for i, check in enumerate(checks):
        if i < since:
            continue
        tracker.add(0, 0.0, False, GreedyCheck.of(check))
        if tracker.settled is not None:
            return tracker.settled + since
    return None


def last_change(switches: Sequence[tuple[int, int, int]]) -> int:
    """The 0-based episode at which the last map change took effect (0: none), from a run's
    ``(episode, step, new version)`` switches (``Episodes.extra["switches"]``)."""
    return int(switches[-1][0]) if switches else 0


def is_optimal(length: float, optimal: float) -> bool:
    """Whether a path ``length`` equals the ``optimal`` one (relative tolerance 1e-9: sums of 1 and
    √2 in another order)."""
    return bool(abs(length - optimal) <= 1e-9 * max(1.0, abs(optimal)))


def time_to_optimum(
    greedy_success: Sequence[bool] | np.ndarray,
    greedy_length: Sequence[float] | np.ndarray,
    episode_lengths: Sequence[int] | np.ndarray,
    optimal: float,
    initial_optimal: bool = False,
) -> tuple[int, int] | None:
    """``(episodes, env steps)`` after which the greedy path stays optimal until the end, or None if the
    last greedy check is not optimal. ``(0, 0)``: optimal from the initial table on.

    :param greedy_success: the greedy check after each episode reached the goal.
    :param greedy_length: its length.
    :param episode_lengths: the training episodes' steps (to count env steps).
    :param optimal: the optimal length (an exact planner's, for measurement only).
    :param initial_optimal: whether the table's greedy path was optimal before training.
    """
    ok = np.array(
        [bool(s) and is_optimal(float(g), optimal) for s, g in zip(greedy_success, greedy_length, strict=True)]
    )
    if len(ok) == 0:
        return (0, 0) if initial_optimal else None
    if not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    if len(bad) == 0:
        if initial_optimal:
            return 0, 0
        k = 1  # optimal from the first check on
    else:
        k = int(bad[-1]) + 2  # the check after episode bad+1 was the last non-optimal one
    return k, int(np.sum(np.asarray(episode_lengths, dtype=np.int64)[:k]))


def improvement_index(baseline: Convergence | Sequence[float], improved: Convergence | Sequence[float]) -> float:
    """The paper's ``J`` (eq. 9, sign of the return term corrected) in percent.

    Each argument is a :class:`Convergence` or an ``(eta, d, e)`` triple.
    """

    def triple(x: Convergence | Sequence[float]) -> tuple[float, float, float]:
        if isinstance(x, Convergence):
            if not x.converged:
                raise ValueError("improvement_index needs converged runs (d is None)")
            return float(x.eta), float(x.d), float(x.e)  # type: ignore[arg-type]
        eta, d, e = x
        return float(eta), float(d), float(e)

    eta1, d1, e1 = triple(baseline)
    eta2, d2, e2 = triple(improved)
    if eta1 == 0 or d1 == 0 or e1 == 0:
        raise ValueError("baseline eta, d and e must be non-zero")
    terms = ((eta1 - eta2) / eta1, (d1 - d2) / d1, (e2 - e1) / abs(e1))
    return float(np.mean(terms) * 100.0)
