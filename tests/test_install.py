"""A non-editable install (a built wheel in a fresh venv) can make every env.

Offline and fast: the wheel is built from a copy of the source tree (``pip wheel --no-deps``,
without build isolation when the installed setuptools can build wheels), installed by the running
pip with ``--python VENV --no-deps --no-index`` into a fresh venv that has no pip of its own, and
the dependencies are borrowed from the running interpreter through a ``.pth`` file *path* line.
Path lines do not process the ``.pth`` files inside that directory, so the editable finder of a
development install stays inactive and ``sb3_iql`` can only come from the wheel; the check script
runs with ``python -I`` from an empty directory to make sure.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import re
import shutil
import subprocess
import sys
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
DEPENDENCIES = ("gymnasium", "numpy", "stable_baselines3", "torch", "rich", "tensorboard")

CHECK = r"""
import json, sys
import gymnasium as gym

assert "sb3_iql" not in sys.modules
env = gym.make("sb3_iql:GridS20-v0")  # the module prefix imports the package, which registers
import sb3_iql
from sb3_iql.maps import builtin_map_path

out = {"module": sb3_iql.__file__, "map": str(builtin_map_path("S30")), "sys_path": sys.path, "envs": {}}
for env_id, kwargs in [
    ("GridS10-v0", {}),
    ("GridS20-v0", {}),
    ("GridS30-v0", {}),
    ("GridRandom-v0", {"size": 8, "seed": 3}),
    ("Grid-v0", {"grid_map": str(builtin_map_path("S10"))}),
]:
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=0)
    env.step(0)
    out["envs"][env_id] = [int(obs), int(env.observation_space.n), float(env.unwrapped.optimal_length)]
print(json.dumps(out))
"""


def can_build_without_isolation() -> bool:
    """setuptools >= 70.1 builds wheels by itself; older ones need the ``wheel`` package.

    Otherwise pip builds in an isolated env with the ``build-system.requires`` fetched from the
    configured index (a local one on this machine, so still offline).
    """
    try:
        version = importlib.metadata.version("setuptools")
    except importlib.metadata.PackageNotFoundError:
        return False
    major_minor = tuple(int(p) for p in re.findall(r"\d+", version)[:2])
    return major_minor >= (70, 1) or importlib.util.find_spec("wheel") is not None


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    assert (REPO / "pyproject.toml").is_file() and (REPO / "sb3_iql").is_dir(), f"{REPO} is not the project root"
    root = tmp_path_factory.mktemp("install")
    src = root / "src"
    shutil.copytree(REPO, src, ignore=GENERATED)
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--disable-pip-version-check", "-q"]
    if can_build_without_isolation():
        cmd.append("--no-build-isolation")  # offline: build with the setuptools we already have
    out = subprocess.run([*cmd, str(src), "-w", str(root / "wheelhouse")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    (whl,) = (root / "wheelhouse").glob("sb3_iql-*.whl")
    return whl


def test_wheel_contains_package_and_maps(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in (
        "sb3_iql/__init__.py",
        "sb3_iql/py.typed",
        "sb3_iql/maps.py",
        "sb3_iql/envs/grid_env.py",
        "sb3_iql/maps_data/__init__.py",
        "sb3_iql/maps_data/S10.txt",
        "sb3_iql/maps_data/S20.txt",
        "sb3_iql/maps_data/S30.txt",
    ):
        assert required in names, f"{required} missing from {wheel.name}"
    assert not any(n.startswith(("tests/", "envs/", "benchmarks/")) for n in names)
    for name in ("S10", "S20", "S30"):
        assert (
            zipfile.ZipFile(wheel).read(f"sb3_iql/maps_data/{name}.txt") == (REPO / "envs" / f"{name}.txt").read_bytes()
        )


def test_wheel_in_a_fresh_venv_makes_every_env(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=60)
    python = venv / "bin" / "python"
    install = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(python),
            "install",
            "--no-deps",
            "--no-index",
            "--no-cache-dir",
            "--disable-pip-version-check",
            "-q",
            str(wheel),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert install.returncode == 0, install.stdout + install.stderr
    purelib = Path(
        subprocess.run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    assert (purelib / "sb3_iql" / "maps_data" / "S20.txt").is_file()
    # borrow the dependencies (written after the install so pip never sees the editable sb3-iql)
    dep_dirs = []
    for name in DEPENDENCIES:
        spec = importlib.util.find_spec(name)
        assert spec is not None and spec.origin, f"dependency {name} is not installed"
        parent = str(Path(spec.origin).resolve().parents[1])
        if parent not in dep_dirs:
            dep_dirs.append(parent)
    (purelib / "_sb3_iql_test_deps.pth").write_text("\n".join(dep_dirs) + "\n")

    run_dir = tmp_path / "empty"
    run_dir.mkdir()
    out = subprocess.run([str(python), "-I", "-c", CHECK], cwd=run_dir, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(result["module"]).resolve().is_relative_to(purelib.resolve()), result["module"]
    assert Path(result["map"]).resolve().is_relative_to(purelib.resolve()), result["map"]
    assert not any(p and Path(p).resolve() == REPO for p in result["sys_path"])
    envs = result["envs"]
    assert set(envs) == {"GridS10-v0", "GridS20-v0", "GridS30-v0", "GridRandom-v0", "Grid-v0"}
    assert envs["GridS10-v0"][:2] == [90, 100]
    assert envs["GridS20-v0"][:2] == [380, 400]
    assert envs["GridS30-v0"][:2] == [870, 900]
    assert envs["GridS30-v0"][2] == pytest.approx(52.14213562373095, abs=1e-9)
    assert envs["GridRandom-v0"][:2] == [0, 64]
    assert envs["Grid-v0"] == envs["GridS10-v0"]
