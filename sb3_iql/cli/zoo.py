"""rl_zoo3 with Improved Q-learning registered: ``python -m sb3_iql.cli.zoo train|enjoy ...`` (``sb3-iql zoo ...``).

``train`` and ``enjoy`` are rl_zoo3's own entry points (same flags, same ``logs/<algo>/<env>_<n>``
layout); this module only registers ``iql`` (:class:`~sb3_iql.IQL`, tabular Improved Q-learning, not
Implicit Q-Learning) and ``ql`` (:class:`QL`, plain Q-learning) in
``rl_zoo3.ALGOS`` and their optuna samplers in ``rl_zoo3.hyperparams_opt`` before rl_zoo3 builds
its parser, and checks the YAML entry first, so a bad config is one clear line. Without ``-conf``,
``train`` uses the config shipped in the package (:func:`config_path`, the repository's
``zoo_configs/``) for ``iql`` and ``ql``, and for another algorithm when that config has an entry
for the env; otherwise rl_zoo3 uses its own ``hyperparams/<algo>.yml``, as it does by itself.
``enjoy`` reads ``-f logs`` unless told otherwise and plays grid envs without rendering.
"""

from __future__ import annotations

import argparse
import collections.abc
import contextlib
import difflib
import functools
import inspect
import os
import re
import socket
import sys
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml

from sb3_iql.iql import IQL
from sb3_iql.iql.uch import DISTANCES

#: keys rl_zoo3 consumes itself before constructing the model
ZOO_KEYS = {"n_timesteps", "n_envs", "env_wrapper", "vec_env_wrapper", "callback", "env_kwargs", "normalize"}
ZOO_KEYS |= {"frame_stack", "monitor_kwargs", "noise_type", "noise_std"}
#: constructor arguments rl_zoo3 passes from the command line
RESERVED = {"env": "--env", "seed": "--seed", "verbose": "--verbose", "device": "--device", "tensorboard_log": "-tb"}
EVAL_KEYS = {"policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs"}  # strings rl_zoo3 eval()s
SCHEDULE_KEYS = {"learning_rate", "clip_range", "clip_range_vf", "delta_std"}  # "lin_<float>" strings
TABULAR = ("iql", "ql")


class ZooConfigError(ValueError):
    """A zoo config or command line that rl_zoo3 would reject deep inside (one-line message)."""


class QL(IQL):
    """Plain Q-learning (the paper's variant a): :class:`~sb3_iql.IQL` without PACO, UCH and planning by
    default (model-free, as the paper's learners are)."""

    def __init__(self, policy: Any = "TabularQPolicy", env: Any = None, warm_start: Any = None, **kwargs: Any) -> None:
        kwargs.setdefault("reward_shaping", None)
        kwargs.setdefault("planning_steps", 0)
        super().__init__(policy, env, warm_start=warm_start, **kwargs)

    def learn(self, *args: Any, **kwargs: Any) -> QL:
        """As :meth:`IQL.learn`; TensorBoard runs are named ``QL_<n>``."""
        kwargs.setdefault("tb_log_name", "QL")
        return super().learn(*args, **kwargs)


# ---------------------------------------------------------------------- optuna samplers
def _sample_tabular(trial: Any) -> dict[str, Any]:
    trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")  # which process ran it
    return {
        "learning_rate": trial.suggest_float("learning_rate", 0.05, 1.0, log=True),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True),
        "q_init": trial.suggest_float("q_init", -5.0, 10.0),
        "exploration_initial_eps": trial.suggest_float("exploration_initial_eps", 0.0, 0.5),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.1),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.05, 0.5),
    }


def convert_iql_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Optuna's raw trial params → IQL keyword arguments (rl_zoo3's ``HYPERPARAMS_CONVERTER``)."""
    out = dict(sampled_params)
    out["gamma"] = 1.0 - out.pop("one_minus_gamma")
    paco = {key: out.pop(key) for key in ("n_ants", "n_iterations") if key in out}
    if paco:
        out["paco_kwargs"] = paco
    return out


def sample_ql_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Plain Q-learning: α, γ, ``q_init`` and the ε schedule."""
    return convert_iql_params(_sample_tabular(trial))


def sample_iql_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """IQL: Q-learning's parameters plus UCH's μ0 and distance and PACO's ants and iterations."""
    params = _sample_tabular(trial)
    params["mu0"] = trial.suggest_float("mu0", 1e-3, 10.0, log=True)
    params["distance"] = trial.suggest_categorical("distance", list(DISTANCES))
    params["n_ants"] = trial.suggest_int("n_ants", 8, 128, log=True)
    params["n_iterations"] = trial.suggest_int("n_iterations", 5, 80, log=True)
    return convert_iql_params(params)


def register() -> None:
    """Add ``iql`` and ``ql`` to rl_zoo3's algorithms, samplers and converters (idempotent)."""
    from rl_zoo3 import hyperparams_opt
    from rl_zoo3.utils import ALGOS

    ALGOS.update(iql=IQL, ql=QL)
    hyperparams_opt.HYPERPARAMS_SAMPLER.update(iql=sample_iql_params, ql=sample_ql_params)
    hyperparams_opt.HYPERPARAMS_CONVERTER.update(iql=convert_iql_params, ql=convert_iql_params)


# ---------------------------------------------------------------------- config checks
def _init_hints(cls: type) -> tuple[dict[str, inspect.Parameter], dict[str, Any]]:
    """Named constructor parameters (following ``**kwargs`` up the MRO) and their type hints."""
    params: dict[str, inspect.Parameter] = {}
    hints: dict[str, Any] = {}
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        sig = inspect.signature(klass.__init__)  # type: ignore[misc]
        for name, p in sig.parameters.items():
            if name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY):
                params.setdefault(name, p)
        init = inspect.unwrap(klass.__init__)  # type: ignore[misc]  # a decorated __init__: its own globals
        for name, hint in inspect.get_annotations(init).items():
            with contextlib.suppress(Exception):  # postponed (string) annotations; unresolvable: not checked
                hints.setdefault(name, eval(hint, init.__globals__) if isinstance(hint, str) else hint)
        if not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
            break
    return params, hints


def _type_ok(value: Any, hint: Any) -> bool:
    """Whether a YAML value fits an annotation (unknown kinds of annotation: yes)."""
    origin = typing.get_origin(hint) or hint
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(value, h) for h in typing.get_args(hint))
    if hint in (int, float):
        return isinstance(value, int | float if hint is float else int) and not isinstance(value, bool)
    kinds = {type(None): type(None), list: list | tuple, tuple: list | tuple, type: str | type, dict: dict}
    if origin in kinds or origin in (bool, str):
        return isinstance(value, kinds.get(origin, origin))
    if origin is collections.abc.Callable:
        return callable(value)
    return hint is Any or not isinstance(hint, type) or isinstance(value, hint)


def _type_name(hint: Any) -> str:
    name = re.sub(r"typing\.|collections\.abc\.|<class '([\w.]+)'>", r"\1", str(hint)).replace("NoneType", "None")
    return name.replace("Callable[[float], float]", "schedule")


def _float_hint(key: str, value: Any) -> str:
    """The ``!!float`` hint when a value is a string YAML did not read as a number (``1e-3``)."""
    try:
        float(value)
    except (TypeError, ValueError):
        return ""
    return f"; YAML reads {value!r} as a string: write `{key}: !!float {value}`" if isinstance(value, str) else ""


def load_entry(conf: str | Path, env_id: str) -> dict[str, Any]:
    """The hyperparameters of ``env_id`` in the YAML ``conf``, as rl_zoo3 picks them (or ``default``)."""
    path = Path(conf)
    if not path.is_file():
        raise ZooConfigError(f"config file not found: {conf}")
    try:
        data = yaml.safe_load(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ZooConfigError(f"{conf}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ZooConfigError(f"{conf}: cannot read it: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ZooConfigError(f"{conf}: invalid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise ZooConfigError(f"{conf}: expected a mapping of env ids to hyperparameters")
    entry = data.get(env_id, data.get("default"))
    if not isinstance(entry, dict):
        problem = "has no entry for" if entry is None else "has no mapping of hyperparameters for"
        raise ZooConfigError(f"{conf} {problem} {env_id} (it has: {', '.join(map(str, data))})")
    return dict(entry)


def _check_imports(where: str, key: str, value: Any, construct: bool) -> None:
    from rl_zoo3.utils import get_class_by_name

    for item in value if isinstance(value, list) else [] if value is None else [value]:
        name, kwargs = next(iter(item.items())) if isinstance(item, dict) and len(item) == 1 else (item, {})
        if not isinstance(name, str) or "." not in name or not isinstance(kwargs, dict):
            raise ZooConfigError(
                f"{where}: {key}: expected `module.Class` or {{module.Class: {{kwargs}}}}, got {item!r}"
            )
        try:
            cls = get_class_by_name(name)
            if construct:
                cls(**kwargs)
        except (ImportError, AttributeError, TypeError, ValueError) as exc:
            raise ZooConfigError(f"{where}: {key}: {name}: {type(exc).__name__}: {exc}") from None


def validate_config(
    conf: str | Path, algo: str, env_id: str, overrides: dict[str, Any] | None = None, env_kwargs: dict | None = None
) -> dict[str, Any]:
    """Check ``conf``'s entry for ``env_id`` against ``ALGOS[algo]``; raise :class:`ZooConfigError`.

    Checks the keys (rl_zoo3's own plus the constructor's arguments, with a suggestion for typos),
    the types from the constructor's annotations (with the ``!!float`` hint for ``1e-3`` strings),
    the callback and wrapper classes, and for ``iql``/``ql`` builds the model on the env once so
    IQL's own range checks speak. Returns the entry (with ``overrides`` applied).
    """
    from rl_zoo3.utils import ALGOS, SimpleLinearSchedule

    register()
    where = f"{conf}: {env_id}"
    hp = {**load_entry(conf, env_id), **(overrides or {})}
    params, hints = _init_hints(ALGOS[algo])
    for key, value in hp.items():
        if key in RESERVED:
            raise ZooConfigError(f"{where}: {key!r} is set by rl_zoo3 ({RESERVED[key]} on the command line)")
        if key in ZOO_KEYS:
            continue
        if key not in params:
            near = difflib.get_close_matches(key, [*params, *ZOO_KEYS], n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ZooConfigError(f"{where}: unknown hyperparameter {key!r} for {algo}{hint}")
        if isinstance(value, str) and (key in EVAL_KEYS or (key in SCHEDULE_KEYS and value.startswith("lin_"))):
            if key in SCHEDULE_KEYS and not _float_hint(key, value[4:]):
                raise ZooConfigError(f"{where}: {key}: a linear schedule is written lin_<initial value>, got {value!r}")
            continue
        if key in hints and not _type_ok(value, hints[key]):
            got = f"got {value!r} ({type(value).__name__}){_float_hint(key, value)}"
            raise ZooConfigError(f"{where}: {key}: expected {_type_name(hints[key])}, {got}")
    policy, aliases = hp.get("policy"), getattr(ALGOS[algo], "policy_aliases", {})
    if isinstance(policy, str) and "." not in policy and aliases and policy not in aliases:
        raise ZooConfigError(f"{where}: policy {policy!r} is not one of {algo}'s: {', '.join(aliases)}")
    if "n_timesteps" not in hp:
        raise ZooConfigError(f"{where}: n_timesteps is required")
    steps = hp["n_timesteps"]
    if isinstance(steps, bool) or not isinstance(steps, int | float) or steps <= 0:
        raise ZooConfigError(f"{where}: n_timesteps must be a positive number, got {steps!r}{_float_hint('n', steps)}")
    missing = [n for n, p in params.items() if p.default is p.empty and n not in hp and n not in RESERVED]
    if missing:
        raise ZooConfigError(f"{where}: missing required hyperparameter(s) {', '.join(missing)}")
    _check_imports(where, "callback", hp.get("callback"), construct=True)
    for key in ("env_wrapper", "vec_env_wrapper"):
        _check_imports(where, key, hp.get(key), construct=False)
    if algo in TABULAR:
        kwargs = {k: v for k, v in hp.items() if k not in ZOO_KEYS}
        if isinstance(kwargs.get("learning_rate"), str):
            kwargs["learning_rate"] = SimpleLinearSchedule(float(kwargs["learning_rate"].split("_")[1]))
        try:
            env = gym.make(env_id, **{**(hp.get("env_kwargs") or {}), **(env_kwargs or {})})
        except (TypeError, ValueError) as exc:
            raise ZooConfigError(f"{where}: env_kwargs: {exc}") from None
        try:
            ALGOS[algo](env=env, **kwargs)
        except (TypeError, ValueError) as exc:
            raise ZooConfigError(f"{where}: {exc}") from None
        finally:
            env.close()
    return hp


# ---------------------------------------------------------------------- entry point
def config_path(algo: str) -> Path | None:
    """The rl_zoo3 config of ``algo`` shipped in the package (``sb3_iql/zoo_configs/<algo>.yml``), or None.

    The wheel ships the repository's ``zoo_configs/`` folder as the package ``sb3_iql.zoo_configs``:
    ``iql.yml``, ``ql.yml``, ``dqn.yml`` and ``ppo.yml``, each for the grid envs.

    :param algo: an rl_zoo3 algorithm name (``iql``, ``ql``, ``dqn``, ...).
    :return: the file's path, or None if the package has no config for ``algo``.
    """
    from importlib.resources import files

    path = Path(str(files("sb3_iql.zoo_configs").joinpath(f"{algo}.yml")))
    return path if path.is_file() else None


def default_conf(algo: str, env_id: str) -> str | None:
    """The ``-conf`` of ``train`` when none is given (None: rl_zoo3's own ``hyperparams/<algo>.yml``).

    ``iql`` and ``ql`` always get the shipped config (rl_zoo3 has none for them); another algorithm
    gets it only if it has an entry for ``env_id`` (``--algo dqn --env GridS20-v0``), so that
    ``--algo dqn --env CartPole-v1`` trains with rl_zoo3's own hyperparameters, as rl_zoo3 does.

    :param algo: the ``--algo`` of the command line.
    :param env_id: the ``--env`` of the command line.
    """
    path = config_path(algo)
    if path is None:
        return None
    if algo in TABULAR:
        return str(path)
    entries = yaml.safe_load(path.read_text())
    return str(path) if isinstance(entries, dict) and env_id in entries else None


def _prepare(command: str, argv: list[str]) -> list[str]:
    """Check the command line and the config before rl_zoo3 sees them; the argv to hand it."""
    from rl_zoo3.utils import ALGOS, StoreDict, get_latest_run_id

    peek = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    peek.add_argument("--algo", default="ppo")
    peek.add_argument("--env", default="CartPole-v1")
    peek.add_argument("-conf", "--conf-file")
    peek.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict)
    peek.add_argument("--env-kwargs", nargs="+", action=StoreDict)
    peek.add_argument("--gym-packages", nargs="+", default=[])
    peek.add_argument("-f", "--folder", "--log-folder")
    peek.add_argument("--no-render", action="store_true")
    peek.add_argument("-h", "--help", action="store_true")
    peek.add_argument("-n", "--n-timesteps", default=None)
    args, _ = peek.parse_known_args(argv)
    if command == "train" and args.n_timesteps is not None:
        _check_n_timesteps(args.n_timesteps)
    if args.help:
        print(ALGOS_NOTE)
    if args.help or args.algo not in ALGOS:
        return argv  # rl_zoo3 prints its help or its own clear "invalid choice" error
    for module in args.gym_packages:
        __import__(module)
    if args.env not in gym.registry:
        near = difflib.get_close_matches(args.env, list(gym.registry), n=1)
        raise ZooConfigError(f"unknown env {args.env!r}" + (f" (did you mean {near[0]!r}?)" if near else ""))
    if command == "train":
        if args.conf_file is None:
            args.conf_file = default_conf(args.algo, args.env)
            if args.conf_file is None:
                return argv  # rl_zoo3 reads its own hyperparams/<algo>.yml, as it does without us
            print(f"Using the config {args.conf_file}")
            argv = [*argv, "-conf", args.conf_file]
        if not args.conf_file.endswith((".yml", ".yaml", ".py")) and Path(args.conf_file).exists():
            raise ZooConfigError(f"-conf {args.conf_file}: expected a .yml/.yaml or .py file (or a module name)")
        if args.conf_file.endswith((".yml", ".yaml")):
            validate_config(args.conf_file, args.algo, args.env, args.hyperparams, args.env_kwargs)
        return argv
    if args.folder is None:
        args.folder = "logs"
        argv = [*argv, "-f", "logs"]
    if get_latest_run_id(os.path.join(args.folder, args.algo), args.env) == 0:
        raise ZooConfigError(f"no trained {args.algo} model for {args.env} under {Path(args.folder) / args.algo}/")
    entry_point = str(gym.spec(args.env).entry_point)
    if not args.no_render and entry_point.startswith("sb3_iql") and "render_mode" not in (args.env_kwargs or {}):
        print(f"{args.env} has no 'human' render mode: playing with --no-render")
        argv = [*argv, "--no-render"]
    return argv


def _check_n_timesteps(text: str) -> None:
    """``-n``/``--n-timesteps``: rl_zoo3 takes any integer (-1, its default, means the config's; -5 trains
    anyway); a value given must be a positive step budget. Not an integer: rl_zoo3's own error."""
    from sb3_iql.utils.checks import MAX_TIMESTEPS

    try:
        steps = int(text)
    except ValueError:
        return
    if not 1 <= steps <= MAX_TIMESTEPS:
        raise ZooConfigError(
            f"-n/--n-timesteps must be a positive number of steps of at most {MAX_TIMESTEPS:.0e} (leave it out for "
            f"the config's n_timesteps), got {text!r}"
        )


ALGOS_NOTE = (
    "rl_zoo3 with two more algorithms: iql = sb3_iql.IQL (tabular Improved Q-learning after Liu et al. 2025, not "
    "Implicit Q-Learning; the shipped iql.yml is the paper's IQL: PACO warm start + UCH, planning_steps: 0, "
    "model-free) and ql = plain tabular Q-learning (model-free)"
)
USAGE = f"usage: python -m sb3_iql.cli.zoo {{train,enjoy}} [rl_zoo3 options]  (see `... train -h`)\n{ALGOS_NOTE}"


def main(argv: list[str] | None = None) -> int:
    """Run rl_zoo3's ``train`` (also ``--optimize``) or ``enjoy`` with ``iql``/``ql`` registered.

    :return: 0 on success, 2 on a bad command line or config (message on stderr).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("train", "enjoy"):
        print(USAGE, file=sys.stderr if argv and argv[0] not in ("-h", "--help") else sys.stdout)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    try:
        from rl_zoo3.enjoy import enjoy
        from rl_zoo3.train import train
    except ImportError as exc:
        print(f"sb3-iql zoo needs rl_zoo3 ({exc}): pip install 'sb3-iql[zoo]'", file=sys.stderr)
        return 2
    register()
    command = argv.pop(0)
    try:
        argv = _prepare(command, argv)
    except ZooConfigError as exc:
        print(f"sb3-iql zoo {command}: error: {exc}", file=sys.stderr)
        return 2
    saved = sys.argv
    sys.argv = [f"sb3-iql zoo {command}", *argv]  # rl_zoo3's parsers read sys.argv
    try:
        with _line_progress(command, sys.argv):
            (train if command == "train" else enjoy)()
    finally:
        sys.argv = saved
    return 0


@contextlib.contextmanager
def _line_progress(command: str, argv: list[str]) -> Iterator[None]:
    """``zoo train`` writing to a file or a pipe: progress as plain lines. rl_zoo3's ``--progress`` bar (SB3's
    ``ProgressBarCallback``) shows nothing there until training ends, so it is swapped for
    :class:`~sb3_iql.common.callbacks.LineProgressCallback` and turned on, for the run only."""
    from sb3_iql.common.callbacks import LineProgressCallback
    from sb3_iql.utils.progress import is_terminal

    if command != "train" or is_terminal() or any(a in ("-h", "--help") for a in argv):
        yield
        return
    from rl_zoo3 import exp_manager

    bar = exp_manager.ProgressBarCallback
    exp_manager.ProgressBarCallback = functools.partial(LineProgressCallback, "zoo train")  # type: ignore[misc,assignment]
    if "--progress" not in argv:
        argv.append("--progress")
    try:
        yield
    finally:
        exp_manager.ProgressBarCallback = bar  # type: ignore[misc]


if __name__ == "__main__":
    sys.exit(main())
