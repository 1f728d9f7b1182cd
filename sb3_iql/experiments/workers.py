"""Where compare cells run: in this process, in joblib (loky) worker processes, or on a dask cluster.

Worker processes end with their parent: each loky worker runs :func:`exit_with_parent` as its
initializer, a daemon thread that exits the worker as soon as the process that started it is gone
(a ``SIGKILL``\\ ed ``sb3-iql compare`` leaves no worker computing cells nobody will store).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

#: seconds to wait for a dask scheduler before giving up (``--dask-timeout``)
DASK_TIMEOUT = 10.0
_WATCH_INTERVAL = 0.2


def exit_with_parent(parent_pid: int, interval: float = _WATCH_INTERVAL) -> None:
    """Exit this process (``os._exit``) within ``interval`` seconds of ``parent_pid`` ending.

    Watches ``os.getppid()``: a process whose parent dies is re-parented at once (zombie or not),
    so this works whatever killed the parent. Portable (no ``prctl``) and cheap: one system call
    per interval in a daemon thread, which runs while the cell's numba or torch code holds no GIL.
    """
    direct = os.getppid() == parent_pid

    def parent_gone() -> bool:
        if direct:
            return os.getppid() != parent_pid
        try:  # started through an intermediate process: watch the pid itself
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        return False

    def watch() -> None:
        while not parent_gone():
            time.sleep(interval)
        os._exit(1)

    if parent_gone():
        os._exit(1)
    threading.Thread(target=watch, name="sb3-iql-exit-with-parent", daemon=True).start()


def dask_client(address: str, timeout: float = DASK_TIMEOUT) -> Any:
    """A ``distributed.Client`` of the scheduler at ``address``.

    :raises ValueError: one line naming the address when no scheduler answers within ``timeout`` s.
    """
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("--dask-scheduler needs the cluster extra: pip install 'sb3-iql[cluster]'") from None
    if not timeout > 0:
        raise ValueError(f"the dask timeout must be a positive number of seconds, got {timeout!r}")
    try:
        return Client(address, timeout=f"{timeout}s")
    except (ValueError, TypeError) as exc:
        raise ValueError(f"dask scheduler {address!r} is not an address ({exc}); use tcp://HOST:PORT") from None
    except (OSError, TimeoutError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(
            f"dask scheduler {address!r}: no scheduler answered within {timeout:g} s ({reason}); "
            "check the address (tcp://HOST:PORT) or raise --dask-timeout"
        ) from None


def run_parallel(
    fn: Callable[..., dict[str, Any]],
    items: Iterable[Any],
    config: dict[str, Any],
    jobs: int,
    scheduler: str | Any | None = None,
    dask_timeout: float = DASK_TIMEOUT,
) -> Iterator[dict[str, Any]]:
    """``fn(item, config)`` for every item, yielded as each finishes (any order).

    :param jobs: worker processes (1: this process); ignored with a scheduler.
    :param scheduler: a dask scheduler address or a ``distributed.Client``.
    :param dask_timeout: seconds to wait for the scheduler at ``scheduler``.
    """
    items = list(items)
    if scheduler is not None:
        from distributed import Client, as_completed

        client = scheduler if isinstance(scheduler, Client) else dask_client(scheduler, dask_timeout)
        try:
            futures = [
                client.submit(fn, it, config, key=f"cell-{getattr(it, 'key', i)}", pure=False)
                for i, it in enumerate(items)
            ]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            if not isinstance(scheduler, Client):
                client.close()
    elif jobs == 1 or len(items) <= 1:
        yield from (fn(it, config) for it in items)
    else:
        from joblib import Parallel, delayed

        parallel = Parallel(
            n_jobs=jobs,
            return_as="generator_unordered",
            backend="loky",
            initializer=exit_with_parent,
            initargs=(os.getpid(),),
        )
        yield from parallel(delayed(fn)(it, config) for it in items)
