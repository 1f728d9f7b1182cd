"""The built wheel as a user installs it: a fresh venv with the declared dependencies only.

The wheel is built from a copy of the source tree (``pip wheel``, with build isolation, as for a
user) and installed into a fresh ``python -m venv`` (no system site packages) with
``pip install -c constraints.txt`` — the constraints only pin versions (torch to this machine's
CPU build), they add no package. Every command runs from a folder outside the repository with an
environment stripped of the dev venv (no ``PYTHONPATH``, the dev venv off ``PATH``), and the
first check is that ``sb3_iql`` and its dependencies come from the fresh venv.

One venv serves the module: the core first, whose documented commands (``demo``, ``train``,
``compare``) run before any extra is installed; then ``[plots]`` (``plot``), ``[zoo]``
(``zoo train``/``enjoy``) and ``[cluster]`` (``compare --dask-scheduler``) are added in turn and
their commands run right after. pip's cache makes the installs fast after the first run; the
first needs the network for whatever the cache lacks (CI reaches PyPI).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
GENERATED = shutil.ignore_patterns(
    ".git",
    ".venv",
    "venv",
    "build",
    "dist",
    "*.egg-info",
    "__pycache__",
    ".pytest_cache",
    ".mypy_cache",
    ".ruff_cache",
    ".hypothesis",
    "runs",
    "logs",
    "results",
    "*.zip",
)
INSTALL_TIMEOUT = 1200  # seconds; a first run with an empty pip cache downloads ~400 MB
EXTRAS_PACKAGES = {"plots": "matplotlib", "zoo": "rl_zoo3", "cluster": "distributed"}

CHECK = r"""
import importlib.resources, importlib.util, json, sys, sysconfig
import gymnasium as gym

env = gym.make("sb3_iql:GridS20-v0")  # the module prefix imports the package, which registers
import scipy, sb3_iql, stable_baselines3, torch, tqdm
from sb3_iql.grid.maps import builtin_map_path

out = {
    "purelib": sysconfig.get_path("purelib"),
    "prefix": sys.prefix,
    "sys_path": sys.path,
    "modules": {m.__name__: m.__file__ for m in (sb3_iql, gym, stable_baselines3, torch, scipy, tqdm)},
    "torch": torch.__version__,
    "map": str(builtin_map_path("S30")),
    "zoo_config": str(importlib.resources.files("sb3_iql.zoo_configs").joinpath("iql.yml")),
    "extras": {name: importlib.util.find_spec(name) is not None for name in sys.argv[1:]},
    "envs": {},
}
for env_id, kwargs in [("GridS10-v0", {}), ("GridS30-v0", {}), ("GridRandom-v0", {"size": 8, "seed": 3})]:
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=0)
    out["envs"][env_id] = [int(obs), int(env.observation_space.n), float(env.unwrapped.optimal_length)]
print(json.dumps(out))
"""


class Venv:
    """A fresh venv with the wheel installed, and a clean way to run commands in it."""

    def __init__(self, root: Path, wheel: Path, constraints: Path) -> None:
        self.root, self.wheel, self.constraints = root / "venv", wheel, constraints
        self.work = root / "work"  # every command runs here, outside the repository
        self.work.mkdir()
        self.extras: list[str] = []
        self.bin = self.root / "bin"
        self.python = self.bin / "python"
        self.env = self._clean_env()
        # from the dev venv's interpreter, venv builds on the base installation: no dev packages
        subprocess.run([sys.executable, "-m", "venv", str(self.root)], check=True, timeout=120, env=self.env)

    def _clean_env(self) -> dict[str, str]:
        """os.environ without anything that would let the dev venv leak in."""
        dev_bin = str(Path(sys.prefix) / "bin")
        env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "PYTEST"))}
        path = [p for p in env.get("PATH", "").split(os.pathsep) if p and Path(p).resolve() != Path(dev_bin).resolve()]
        env.update(PATH=os.pathsep.join([str(self.bin), *path]), VIRTUAL_ENV=str(self.root), PYTHONNOUSERSITE="1")
        env.update(MPLBACKEND="Agg", PYTHONUNBUFFERED="1", COLUMNS="200")
        return env

    def run(self, *args: str, timeout: float = 300, check: bool = True) -> subprocess.CompletedProcess:
        """Run a command of the venv (``sb3-iql``, ``python``, ``dask``) in :attr:`work`."""
        cmd = [str(self.bin / args[0]), *args[1:]]
        out = subprocess.run(cmd, cwd=self.work, env=self.env, capture_output=True, text=True, timeout=timeout)
        tail = f"{out.stdout[-4000:]}\n{out.stderr[-4000:]}"
        assert out.returncode == 0 or not check, f"{' '.join(args[:3])} failed ({out.returncode}):\n{tail}"
        return out

    def install(self, extra: str | None = None) -> None:
        """``pip install -c constraints.txt WHEEL[extra]`` (the core without ``extra``), then ``pip check``."""
        target = f"{self.wheel}[{extra}]" if extra else str(self.wheel)
        self.run("python", "-m", "pip", "install", "-q", "-c", str(self.constraints), target, timeout=INSTALL_TIMEOUT)
        self.run("python", "-m", "pip", "check")
        if extra:
            self.extras.append(extra)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    assert (REPO / "pyproject.toml").is_file() and (REPO / "sb3_iql").is_dir(), f"{REPO} is not the project root"
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=GENERATED)
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(src), "-w", str(root / "dist")]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    (whl,) = (root / "dist").glob("sb3_iql-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Venv:
    venv = Venv(tmp_path_factory.mktemp("user"), wheel, REPO / "constraints.txt")
    venv.install()
    return venv


def test_wheel_contains_package_maps_and_zoo_configs(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"sb3_iql/maps_data/{n}.txt": REPO / "envs" / f"{n}.txt" for n in ("S10", "S20", "S30")}
    shipped |= {f"sb3_iql/zoo_configs/{p.name}": p for p in (REPO / "zoo_configs").glob("*.yml")}
    assert len(shipped) == 3 + 4
    for required in ("sb3_iql/__init__.py", "sb3_iql/py.typed", "sb3_iql/cli/zoo.py", "sb3_iql/maps_data/__init__.py"):
        assert required in names, f"{required} missing from {wheel.name}"
    for name, source in shipped.items():
        assert zipfile.ZipFile(wheel).read(name) == source.read_bytes(), name
    assert not any(n.startswith(("tests/", "envs/", "zoo_configs/", "benchmarks/")) for n in names)


def test_core_install_runs_demo_train_compare(venv):
    """``pip install sb3-iql``: demo, train (progress bar) and compare (scipy's t) work."""
    assert not venv.extras, "the core commands must run before any extra is installed"
    assert not venv.work.resolve().is_relative_to(REPO)
    cfg = (venv.root / "pyvenv.cfg").read_text()
    assert "include-system-site-packages = false" in cfg

    info = json.loads(venv.run("python", "-c", CHECK, *EXTRAS_PACKAGES.values()).stdout.strip().splitlines()[-1])
    purelib = Path(info["purelib"]).resolve()
    assert purelib.is_relative_to(venv.root.resolve())
    for name, origin in info["modules"].items():
        assert Path(origin).resolve().is_relative_to(purelib), f"{name} comes from {origin}, not the fresh venv"
    for where in (info["map"], info["zoo_config"]):
        assert Path(where).resolve().is_relative_to(purelib / "sb3_iql"), where
    assert not any(p and Path(p).resolve().is_relative_to(REPO) for p in info["sys_path"]), info["sys_path"]
    assert not any(p and Path(p).resolve().is_relative_to(Path(sys.prefix).resolve()) for p in info["sys_path"])
    assert info["torch"].endswith("+cpu"), info["torch"]  # constraints.txt's CPU build, not CUDA
    assert info["extras"] == dict.fromkeys(EXTRAS_PACKAGES.values(), False)  # the declared core only
    assert info["envs"]["GridS10-v0"][:2] == [90, 100]
    assert info["envs"]["GridS30-v0"] == [870, 900, pytest.approx(52.14213562373095, abs=1e-9)]
    assert info["envs"]["GridRandom-v0"][:2] == [0, 64]

    demo = venv.run("sb3-iql", "demo", "--env", "GridS10-v0", "--timesteps", "20000")
    assert "Paper metrics and costs on GridS10-v0" in demo.stdout and "The greedy path of IQL's defaults" in demo.stdout
    assert (venv.work / "results" / "iql_greedy_path.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    train = venv.run("sb3-iql", "train", "S10", "--timesteps", "5000", "--save", "iql_s10")
    assert "greedy / optimal" in train.stdout and (venv.work / "iql_s10.zip").is_file()
    dqn = venv.run("sb3-iql", "train", "S10", "--algo", "dqn", "--timesteps", "500", "--tensorboard-log", "runs")
    assert "env steps" in dqn.stdout and list((venv.work / "runs").rglob("events.out.tfevents.*"))

    compare = ["compare", "--maps", "S10", "--seeds", "2", "--variants", "a,d", "--timesteps", "5000"]
    venv.run("sb3-iql", *compare, "--deep", "dqn", "--deep-seeds", "1", "--deep-steps", "500", "--jobs", "2")
    summary = (venv.work / "results" / "summary.md").read_text()
    assert "scipy.stats.t" in summary and "S10" in summary

    plot = venv.run("sb3-iql", "plot", "--results", "results", "--out", "figures", check=False)
    assert plot.returncode == 2 and "pip install 'sb3-iql[plots]'" in plot.stderr, plot.stderr
    assert "Traceback" not in plot.stderr


def test_plots_extra_runs_plot(venv):
    venv.install("plots")
    if not (venv.work / "results" / "cells.jsonl").is_file():  # this test run alone
        venv.run("sb3-iql", "compare", "--maps", "S10", "--seeds", "2", "--variants", "a,d", "--timesteps", "5000")
    out = venv.run("sb3-iql", "plot", "--results", "results", "--out", "figures")
    for name in ("paths.png", "curves.png", "d_bars.png"):
        figure = venv.work / "figures" / name
        assert str(figure.relative_to(venv.work)) in out.stdout or str(figure) in out.stdout
        assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_zoo_extra_runs_zoo_train_and_enjoy(venv):
    """No ``-conf``: iql uses the config shipped in the wheel; dqn on CartPole-v1 rl_zoo3's own."""
    venv.install("zoo")
    assert not (venv.work / "zoo_configs").exists()
    common = ["-f", "logs", "--seed", "0", "--num-threads", "1"]
    train = venv.run("sb3-iql", "zoo", "train", "--algo", "iql", "--env", "GridS10-v0", "-n", "3000", *common)
    shipped = venv.run(
        "python", "-c", "from sb3_iql.cli.zoo import config_path; print(config_path('iql'))"
    ).stdout.strip()
    assert Path(shipped).is_relative_to(venv.root) and f"Using the config {shipped}" in train.stdout
    assert (venv.work / "logs" / "iql" / "GridS10-v0_1" / "GridS10-v0.zip").is_file()
    enjoy = venv.run("sb3-iql", "zoo", "enjoy", "--algo", "iql", "--env", "GridS10-v0", "-f", "logs", "-n", "60")
    assert "Success rate: 100.00%" in enjoy.stdout and "Mean episode length: 11.00 +/- 0.00" in enjoy.stdout

    dqn = venv.run("sb3-iql", "zoo", "train", "--algo", "dqn", "--env", "CartPole-v1", "-n", "300", *common)
    assert "Using the config" not in dqn.stdout
    assert (venv.work / "logs" / "dqn" / "CartPole-v1_1" / "CartPole-v1.zip").is_file()


def _scheduler_address(scheduler_file: Path, timeout: float = 60.0) -> str:
    """The address a ``dask scheduler --scheduler-file`` writes once it listens."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            return str(json.loads(scheduler_file.read_text())["address"])
        except (OSError, ValueError, KeyError):  # not written (completely) yet
            time.sleep(0.1)
    raise AssertionError(f"the dask scheduler wrote no {scheduler_file.name} in {timeout:.0f} s")


def test_cluster_extra_runs_compare_on_a_dask_scheduler(venv):
    """``compare --dask-scheduler``: a scheduler and a worker of the venv's own ``dask`` command."""
    venv.install("cluster")
    scheduler_file = venv.work / "scheduler.json"
    procs, logs = [], []
    try:
        for args in (
            ["dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"],
            ["dask", "worker", "--no-nanny", "--nthreads", "1", "--no-dashboard"],
        ):
            cmd = [str(venv.bin / args[0]), *args[1:], "--scheduler-file", str(scheduler_file)]
            logs.append((venv.work / f"{args[1]}.log").open("w"))
            procs.append(subprocess.Popen(cmd, cwd=venv.work, env=venv.env, stdout=logs[-1], stderr=subprocess.STDOUT))
            address = _scheduler_address(scheduler_file)
        compare = ["compare", "--maps", "S10", "--seeds", "2", "--variants", "a", "--timesteps", "3000"]
        venv.run("sb3-iql", *compare, "--out", "results_dask", "--dask-scheduler", address)
        assert len((venv.work / "results_dask" / "cells.csv").read_text().splitlines()) == 1 + 2
    finally:
        for proc in reversed(procs):
            proc.terminate()
            proc.wait(timeout=60)
        for log in logs:
            log.close()
