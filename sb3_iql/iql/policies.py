"""Tabular Q policy: a Q-table kept as a torch buffer so SB3's ``save``/``load`` store it."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import FlattenExtractor


def _saved_policy_class(path: Any) -> type | None:
    """The policy class stored in an SB3 zip (only its ``data`` entry is read); None if unreadable."""
    import io
    import json
    import zipfile
    from pathlib import Path

    from stable_baselines3.common.save_util import json_to_data

    try:
        if isinstance(path, io.IOBase):
            start = path.tell()
            with zipfile.ZipFile(path) as archive:
                data = json.loads(archive.read("data"))
            path.seek(start)
        else:
            p = Path(path)
            p = p if p.exists() or p.suffix == ".zip" else p.with_name(p.name + ".zip")
            with zipfile.ZipFile(p) as archive:
                data = json.loads(archive.read("data"))
        policy = json_to_data(json.dumps({"policy_class": data["policy_class"]}))["policy_class"]
    except Exception:  # not a zip, no data, an unpicklable class: SB3's own load reports it
        return None
    return policy if isinstance(policy, type) else None


def _incomplete_zip(path: Any) -> str | None:
    """What a zip file at ``path`` lacks of SB3's model format (None: complete, or not a zip at all)."""
    import io
    import json
    import zipfile
    from pathlib import Path

    if isinstance(path, io.IOBase):
        return None
    p = Path(path)
    p = p if p.exists() or p.suffix == ".zip" else p.with_name(p.name + ".zip")
    if not zipfile.is_zipfile(p):
        return None  # SB3's own load says what it is
    try:
        with zipfile.ZipFile(p) as archive:
            names = set(archive.namelist())
            if "data" not in names:
                return "no 'data' entry (the model's settings)"
            json.loads(archive.read("data"))
    except (zipfile.BadZipFile, OSError) as exc:
        return f"unreadable ({exc})"
    except ValueError:
        return "its 'data' entry is not valid JSON (cut short?)"
    if "policy.pth" not in names:
        return "no 'policy.pth' entry (the Q-table)"
    return None


def check_saved_policy(path: Any, algo: str = "IQL") -> None:
    """Raise a one-line ``ValueError`` if the SB3 zip at ``path`` was not saved by a tabular algorithm.

    ``IQL.load`` of a DQN or PPO zip otherwise fails deep inside SB3 with ``TypeError ...
    unexpected keyword argument 'q_init'``.
    """
    problem = _incomplete_zip(path)
    if problem:
        raise ValueError(f"{path}: not a complete SB3 model zip: {problem}")
    policy = _saved_policy_class(path)
    if policy is None or issubclass(policy, TabularQPolicy):
        return
    module = policy.__module__
    part = module.split(".")[1] if module.startswith("stable_baselines3.") else ""
    algo_of = part.upper() if part and part != "common" else None  # common policies: PPO, A2C, ...
    hint = f"{algo_of}.load" if algo_of else "e.g. PPO.load or A2C.load"
    raise ValueError(
        f"{path}: saved by another algorithm ({algo_of or 'policy'} {module}.{policy.__name__}), not {algo}; "
        f"load it with the algorithm that saved it ({hint})"
    )


def check_tabular_spaces(observation_space: spaces.Space, action_space: spaces.Space, algo: str = "IQL") -> None:
    """Raise a clear ``ValueError`` unless both spaces are ``Discrete``."""
    for what, space in (("observation", observation_space), ("action", action_space)):
        if not isinstance(space, spaces.Discrete):
            raise ValueError(
                f"{algo} is tabular and needs Discrete observation and action spaces; "
                f"the {what} space is {space}. For other spaces use a deep algorithm such as "
                "stable_baselines3.DQN (discrete actions) or PPO."
            )


class TabularQPolicy(BasePolicy):
    """Greedy policy over a Q-table of shape ``(n_states, n_actions)``.

    The table is the float64 buffer ``q_table`` (in ``state_dict``, so SB3 stores it with
    ``torch.save`` and loads it with ``weights_only=True``). :attr:`q_values` is a numpy view of it
    sharing memory: writes through either are seen by both.

    Deterministic actions are ``argmax_a Q(s, a)`` with ties broken towards the *lowest* action
    index (``numpy.argmax``), so ``predict(..., deterministic=True)`` is reproducible.

    :param observation_space: a ``Discrete`` space (the states).
    :param action_space: a ``Discrete`` space.
    :param lr_schedule: unused (kept for SB3's policy signature).
    :param q_init: initial value of every entry.
    """

    q_table: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any = None,
        q_init: float = 0.0,
        **kwargs: Any,
    ) -> None:
        check_tabular_spaces(observation_space, action_space)
        super().__init__(observation_space, action_space, features_extractor_class=FlattenExtractor, **kwargs)
        assert isinstance(observation_space, spaces.Discrete) and isinstance(action_space, spaces.Discrete)
        self.n_states = int(observation_space.n)
        self.n_actions = int(action_space.n)
        self.obs_start = int(observation_space.start)
        self.action_start = int(action_space.start)
        self.q_init = float(q_init)
        self.register_buffer(
            "q_table",
            th.full((self.n_states, self.n_actions), self.q_init, dtype=th.float64),
            persistent=True,
        )
        self._refresh_view()

    def _refresh_view(self) -> None:
        self.q_values: np.ndarray = self.q_table.numpy()

    def _load_from_state_dict(self, *args: Any, **kwargs: Any) -> None:
        super()._load_from_state_dict(*args, **kwargs)
        self._refresh_view()

    def _apply(self, fn: Any, *args: Any, **kwargs: Any) -> TabularQPolicy:
        out = super()._apply(fn, *args, **kwargs)
        self._refresh_view()
        return out

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(q_init=self.q_init)
        return data

    # ------------------------------------------------------------------ inference
    def obs_indices(self, observation: Any) -> tuple[np.ndarray, bool]:
        """Validate observations; return them as 0-based row indices and whether they are a batch."""
        obs = np.asarray(observation)
        if obs.ndim > 1:
            raise ValueError(
                f"Unexpected observation shape {obs.shape} for a Discrete({self.n_states}) space; use () or (n_envs,)"
            )
        if obs.dtype.kind not in "iu":
            if obs.dtype.kind == "f" and np.all(np.mod(obs, 1) == 0):
                obs = obs.astype(np.int64)
            else:
                raise ValueError(f"observations of a Discrete space must be integers, got {observation!r}")
        idx = obs.reshape(-1).astype(np.int64) - self.obs_start
        outside = (idx < 0) | (idx >= self.n_states)
        if outside.any():
            raise ValueError(
                f"observation {obs.reshape(-1)[outside][0]} is outside the observation space "
                f"Discrete({self.n_states}, start={self.obs_start})"
            )
        return idx, obs.ndim == 1

    def greedy(self, idx: np.ndarray) -> np.ndarray:
        """Greedy actions (lowest index on ties) for 0-based state indices."""
        return self.q_values[idx].argmax(axis=1) + self.action_start

    def predict(
        self,
        observation: Any,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy actions; numpy only (no torch call). Shapes as SB3: ``()`` for one observation,
        ``(n,)`` for a batch."""
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(
                "You passed the (obs, info) tuple of a gymnasium reset() to predict(); pass the observation only"
            )
        idx, batched = self.obs_indices(observation)
        actions = self.greedy(idx)
        return (actions if batched else actions.reshape(())), state

    def _predict(self, observation: th.Tensor | dict[str, th.Tensor], deterministic: bool = True) -> th.Tensor:
        """Torch path (SB3's ``BasePolicy.predict`` one-hot encodes Discrete observations)."""
        assert isinstance(observation, th.Tensor)
        obs = observation.argmax(dim=-1) if observation.dim() > 1 else observation.long() - self.obs_start
        return self.q_table[obs.reshape(-1)].argmax(dim=1) + self.action_start

    def forward(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic)


class TableModel:
    """The deterministic policy of a bare Q-table, with ``predict`` as SB3 models have it
    (lowest action index on ties), e.g. for :func:`sb3_iql.common.callbacks.greedy_rollout`."""

    def __init__(self, q_table: np.ndarray) -> None:
        self.q_table = q_table

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.asarray(self.q_table[int(obs)].argmax()), None
