"""Whether numba's on-disk cache of the package's kernels is cold, read from the cache files alone.

The engine's kernels are compiled with ``cache=True``: the first process that calls one compiles it
(about 40 s for a tabular learner's kernels and 25 s more for PACO's on a 2-core machine, docs/install.md)
and writes an index
(``*.nbi``) and the machine code (``*.nbc``) next to the module, in its ``__pycache__`` (or under
``NUMBA_CACHE_DIR``); every later process loads them in milliseconds. This module only looks at those
files (it imports neither numba nor the engine), so a command can say, before the silent compile
starts, that it is coming (:func:`compile_note`).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

#: the package's modules with ``cache=True`` kernels, relative to the package folder
KERNEL_MODULES = (
    "engine/kernel.py",
    "engine/exact.py",
    "engine/sweeping.py",
    "engine/colony.py",
    "grid/astar_kernels.py",
)
#: what every tabular learner compiles (the kernel calls the planners' functions and A* measures the map)
CORE = ("engine/kernel.py", "engine/exact.py", "engine/sweeping.py", "grid/astar_kernels.py")
#: what a learner with PACO's warm start compiles besides
PACO = ("engine/colony.py",)
#: what a grid env alone compiles (its A* optimum), for an algorithm of its own (DQN, PPO)
ENV = ("grid/astar_kernels.py",)
PACKAGE = Path(__file__).resolve().parents[1]


def _cache_folders(module: Path) -> list[Path]:
    """Where numba keeps ``module``'s cache: ``NUMBA_CACHE_DIR`` (mirroring the module's folder) if set,
    else the ``__pycache__`` beside it."""
    folders = []
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:  # numba's own sub-folder name: the module's folder name and the SHA-1 of its absolute path
        parent = os.path.dirname(os.path.abspath(module))
        folders.append(Path(user) / f"{os.path.basename(parent)}_{hashlib.sha1(parent.encode()).hexdigest()}")
    folders.append(module.parent / "__pycache__")
    return folders


def cold_modules(package: Path | None = None, modules: tuple[str, ...] = KERNEL_MODULES) -> list[str]:
    """The kernel modules of ``modules`` whose cache is missing or older than their source: the next call of
    one of their kernels compiles it first.

    :param package: the package folder (default :data:`PACKAGE`; tests pass a copy of it).
    :param modules: which of :data:`KERNEL_MODULES` the caller will run (:data:`CORE`, :data:`PACO`, ...).
    """
    package = PACKAGE if package is None else package
    cold = []
    for name in modules:
        module = package / name
        if not module.exists():
            continue
        built = module.stat().st_mtime
        index = [p for f in _cache_folders(module) for p in f.glob(f"{module.stem}.*.nbi")]
        if not any(p.stat().st_mtime >= built for p in index):
            cold.append(name)
    return cold


def compile_note(package: Path | None = None, modules: tuple[str, ...] = KERNEL_MODULES) -> str | None:
    """One line to print before a command's first kernel call while the cache of ``modules`` is cold, else None."""
    cold = cold_modules(package, modules)
    if not cold:
        return None
    which = ", ".join(Path(c).stem for c in cold)
    return (
        f"compiling the engine's numba kernels ({which}): first run only, about 40 s for a learner's kernels "
        "and 25 s for PACO's on 2 cores; later runs load them"
    )
