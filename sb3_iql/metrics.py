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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Convergence:
    """Result of :func:`convergence`; ``eta``, ``d`` and ``e`` are ``None`` if not converged."""

    eta: int | None
    d: int | None
    e: float | None
    window: int
    n_episodes: int

    @property
    def converged(self) -> bool:
        return self.d is not None

    def as_dict(self) -> dict[str, float | int | None]:
        return {
            "eta": self.eta,
            "d": self.d,
            "e": self.e,
            "window": self.window,
            "n_episodes": self.n_episodes,
        }


def convergence(
    episode_lengths: Sequence[int] | np.ndarray,
    episode_returns: Sequence[float] | np.ndarray,
    window: int = 10,
    successes: Sequence[bool] | np.ndarray | None = None,
) -> Convergence:
    """The paper's ``η``, ``d`` and ``e`` of a sequence of training episodes.

    :param episode_lengths: steps of each episode, in training order.
    :param episode_returns: unshaped return of each episode.
    :param window: ``W``, the number of consecutive identical successful episodes required.
    :param successes: whether each episode reached the goal; ``None`` treats every episode as
        successful (use it only when truncated episodes are impossible or already removed).
    """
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
    n = len(lengths)
    if n >= window:
        # run[i]: episode i is successful and has the same length as episode i-1 (and it succeeded)
        same = np.zeros(n, dtype=bool)
        same[1:] = (lengths[1:] == lengths[:-1]) & ok[1:] & ok[:-1]
        # a window starting at k needs ok[k] and same[k+1 .. k+W-1]
        if window == 1:
            starts = np.flatnonzero(ok)
        else:
            streak = np.convolve(same.astype(np.int64), np.ones(window - 1, dtype=np.int64), mode="valid")
            # streak[j] = sum(same[j : j+W-1]); window at k uses same[k+1 : k+W] = streak[k+1]
            cand = np.flatnonzero(streak[1:] == window - 1)
            cand = cand[cand + window <= n]
            starts = cand[ok[cand]]
        if len(starts):
            k = int(starts[0])
            return Convergence(
                eta=k + 1 + window,
                d=k + 1,
                e=float(returns[k : k + window].mean()),
                window=window,
                n_episodes=n,
            )
    return Convergence(None, None, None, window, n)


class ConvergenceTracker:
    """Incremental :func:`convergence` for a stream of episodes (O(1) per episode)."""

    def __init__(self, window: int = 10) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.window = window
        self.lengths: list[int] = []
        self.returns: list[float] = []
        self.successes: list[bool] = []
        self._streak = 0
        self.result: Convergence | None = None

    def add(self, length: int, ret: float, success: bool) -> Convergence | None:
        """Record one episode; returns the :class:`Convergence` once (the first time it converges)."""
        prev_ok = bool(self.successes[-1]) if self.successes else False
        same = bool(success) and prev_ok and self.lengths[-1] == length
        self.lengths.append(int(length))
        self.returns.append(float(ret))
        self.successes.append(bool(success))
        self._streak = self._streak + 1 if same else (1 if success else 0)
        if self.result is None and self._streak >= self.window:
            n = len(self.lengths)
            k = n - self.window
            self.result = Convergence(
                eta=k + 1 + self.window,
                d=k + 1,
                e=float(np.mean(self.returns[k:])),
                window=self.window,
                n_episodes=n,
            )
            return self.result
        return None

    @property
    def converged(self) -> bool:
        return self.result is not None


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
