"""A wrapper that logs every real transition a learner makes, for tests that check its model against it."""

from __future__ import annotations

import gymnasium as gym


class StepLog(gym.Wrapper):
    """Every real transition ``(s, a, s', terminated)``, appended to ``log`` (a new list unless one is given,
    so that one log can span several envs)."""

    def __init__(self, env: gym.Env, log: list[tuple[int, int, int, bool]] | None = None) -> None:
        super().__init__(env)
        self.log: list[tuple[int, int, int, bool]] = [] if log is None else log
        self._s = -1

    def reset(self, **kwargs):  # type: ignore[no-untyped-def]
        obs, info = self.env.reset(**kwargs)
        self._s = int(obs)
        return obs, info

    def step(self, action):  # type: ignore[no-untyped-def]
        obs, r, term, trunc, info = self.env.step(action)
        self.log.append((self._s, int(action), int(obs), bool(term)))
        self._s = int(obs)
        return obs, r, term, trunc, info
