"""Fault injection on real ``sb3-iql compare`` processes and real files: kills, concurrent writers,
a write error and worker processes whose parent is killed. Nothing is mocked."""

from __future__ import annotations

import contextlib
import json
import os
import random
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from sb3_iql.experiments.cells import cell_ids, make_cells
from sb3_iql.experiments.reports import summarize
from sb3_iql.experiments.store import JSONL, Store, record_id

pytestmark = pytest.mark.slow
CLI = [sys.executable, "-m", "sb3_iql.cli.commands"]


def _compare(out: Path, *args: str) -> list[str]:
    return [*CLI, "compare", "--maps", "S10", "--jobs", "1", "--out", str(out), *args]


def _lines(out: Path) -> tuple[bytes, list[dict], int]:
    """The raw bytes of cells.jsonl, its valid records in order and its number of torn lines."""
    data = (out / JSONL).read_bytes()
    records, torn = [], 0
    for raw in data.split(b"\n"):
        if raw.strip():
            try:
                records.append(json.loads(raw))
            except ValueError:
                torn += 1
    return data, records, torn


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results folder of one real tiny run (S10, seed 0, variant a, 500 steps)."""
    out = tmp_path_factory.mktemp("first") / "results"
    tiny = _compare(out, "--seeds", "1", "--variants", "a", "--timesteps", "500")
    subprocess.run(tiny, check=True, capture_output=True)
    return out


def _prefill(first_run: Path, out: Path, n: int) -> bytes:
    """``out``: the first run's folder plus ``n`` earlier records, its cell cloned to seeds 1000, 1001, ..."""
    shutil.copytree(first_run, out)
    template = json.loads((out / JSONL).read_bytes().splitlines()[0])
    lines = []
    for seed in range(1000, 1000 + n):
        key = template["key"].rsplit("/", 1)[0] + f"/{seed}"
        rec = template | {"key": key, "seed": seed, "id": f"{key}@{template['settings_id']}"}
        lines.append(json.dumps(rec) + "\n")
    with open(out / JSONL, "a") as fh:
        fh.write("".join(lines))
    return (out / JSONL).read_bytes()


def _wait_for(proc: subprocess.Popen, test, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        if test():
            return True
        time.sleep(0.001)
    return False


def _has_open(pid: int, path: Path) -> bool:
    try:
        return any(os.readlink(f"/proc/{pid}/fd/{fd}") == str(path) for fd in os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return False


#: A warm process that forks one ``sb3-iql compare`` per line it reads (``{"argv": [...], "log":
#: path}``) and prints the child's pid; the child writes its output to ``log`` and its exit code to
#: ``log.rc``. The children skip the interpreter's start-up and imports (seconds on this machine),
#: so 50 kills take seconds, and several children start within a millisecond of each other.
FORK_SERVER = r"""
import json, os, signal, sys, tempfile
import torch
torch.set_num_threads(1)
from sb3_iql.cli.commands import main
with tempfile.TemporaryDirectory() as warm:  # numba kernel, PACO, scipy and rich loaded once
    main(["compare", "--maps", "S10", "--seeds", "1", "--variants", "a,b", "--timesteps", "500", "--jobs", "1",
          "--out", warm])
signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # the kernel reaps the children
print("ready", flush=True)
for line in sys.stdin:
    job = json.loads(line)
    pid = os.fork()
    if pid == 0:
        log = os.open(job["log"] or os.devnull, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
        for fd in (1, 2):
            os.dup2(log, fd)
        code = main(job["argv"])
        sys.stdout.flush()
        if job["log"]:
            with open(job["log"] + ".rc", "w") as fh:
                fh.write(str(code))
        os._exit(code)
    print(pid, flush=True)
"""


class ForkServer:
    def __init__(self) -> None:
        pipes = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE, "text": True}
        self.proc = subprocess.Popen([sys.executable, "-c", FORK_SERVER], **pipes)  # type: ignore[call-overload]
        while self.proc.stdout.readline().strip() != "ready":  # the warm-up run's own output
            assert self.proc.poll() is None, "the fork server died"

    def start(self, argv: list[str], log: Path | None = None) -> int:
        """Fork a compare of ``argv``; its pid."""
        self.proc.stdin.write(json.dumps({"argv": argv, "log": str(log) if log else None}) + "\n")
        self.proc.stdin.flush()
        return int(self.proc.stdout.readline())


@pytest.fixture(scope="module")
def fork_server() -> Iterator[ForkServer]:
    server = ForkServer()
    yield server
    server.proc.kill()
    server.proc.wait()


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def _check_store(out: Path, before: bytes, kills: int) -> bytes:
    """Append-only: the file starts with what it held before; no cell twice; still readable."""
    now, records, torn = _lines(out)
    assert now.startswith(before), "bytes of cells.jsonl were rewritten"
    ids = [record_id(r) for r in records]
    assert len(ids) == len(set(ids)), "a cell was stored twice"
    assert torn <= kills
    Store(out, readonly=True)
    return now


@pytest.mark.skipif(not Path("/proc/self/fd").exists(), reason="watches /proc/<pid>/fd")
def test_sigkill_at_50_random_moments_loses_nothing(tmp_path: Path, first_run: Path, fork_server: ForkServer) -> None:
    out = tmp_path / "results"
    before = prefill = _prefill(first_run, out, 3000)
    argv = ["compare", "--maps", "S10", "--seeds", "120", "--variants", "a,b", "--timesteps", "1000"]
    argv += ["--jobs", "1", "--out", str(out)]
    jl = (out / JSONL).resolve()
    rng = random.Random(13)
    hits = 0
    for i in range(50):
        size, csv_mtime = jl.stat().st_size, (out / "cells.csv").stat().st_mtime_ns
        fresh = i % 10 == 0  # 5 of the 50: a new interpreter, killed anywhere from its start-up on
        if fresh:
            proc = subprocess.Popen([*CLI, *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            pid = proc.pid
        else:
            pid = fork_server.start(argv)

        def until(test, pid=pid) -> None:
            deadline = time.monotonic() + 30
            while not _gone(pid) and not test() and time.monotonic() < deadline:
                time.sleep(0.0005)

        mode = i % 3 if i < 42 else 3  # the end phase last: it lets a run finish its cells
        if fresh:
            time.sleep(rng.uniform(0, 3.0))
        elif mode == 0:  # from the start: path checks, cells, opening the store
            time.sleep(rng.uniform(0, 0.15))
        elif mode == 1:  # while the store is read and parsed (3,000 records)
            until(lambda pid=pid: _has_open(pid, jl))
            time.sleep(rng.uniform(0, 0.05))
        elif mode == 2:  # while cells are appended
            until(lambda size=size: jl.stat().st_size > size)
            time.sleep(rng.uniform(0, 0.03))
        else:  # while cells.csv is rebuilt at the end of a run and the summary written
            until(lambda m=csv_mtime: (out / "cells.csv").stat().st_mtime_ns != m)
            time.sleep(rng.uniform(0, 0.02))
        hits += proc.poll() is None if fresh else not _gone(pid)
        with contextlib.suppress(ProcessLookupError):  # it may have finished just now
            os.kill(pid, signal.SIGKILL)
        if fresh:
            proc.wait()
        while not _gone(pid):
            time.sleep(0.001)
        before = _check_store(out, before, i + 1)
    assert hits >= 45, f"only {hits} of the 50 kills hit a running compare"
    done = subprocess.run([*CLI, *argv], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert _check_store(out, before, 50).startswith(prefill)  # every earlier record, byte for byte
    ids = {record_id(r) for r in _lines(out)[1]}
    assert len(ids) == 3001 + 240  # the prefill (with its own run's cell) and the whole set, each once
    summary = json.loads((out / "summary.json").read_text())
    assert sorted((r["label"], r["n"]) for r in summary) == [("a) Q-learning", 120), ("b) QL + PACO", 120)]


def _summary_matches_store(out: Path, commands: dict[str, list[str]]) -> None:
    """summary.json is the summary, recomputed from the store, of the command named in summary.md."""
    md = (out / "summary.md").read_text()
    command = next(c for c in commands if f"Command: `{c}`" in md)
    variants = commands[command]
    config = {"budget": {"S10": 1000}, "deep_steps": 50_000, "greedy_every": 1000}
    ids = cell_ids(make_cells(["S10"], 12, variants), config)
    store = Store(out, readonly=True)
    expected = summarize(store.records[rid] for rid, _ in ids.values())
    assert (out / "summary.json").read_text() == json.dumps(expected, indent=1, default=float)


@pytest.mark.parametrize("variant_sets", [["a,b", "b,c"], ["a,b", "b,c", "c,a"]], ids=["two", "three"])
def test_concurrent_compares_on_one_folder_keep_the_union(
    tmp_path: Path, first_run: Path, fork_server: ForkServer, variant_sets: list[str]
) -> None:
    out = tmp_path / "results"
    _prefill(first_run, out, 200)
    before = (out / JSONL).read_bytes()
    commands = {f"run {i}": v.split(",") for i, v in enumerate(variant_sets)}
    logs = [tmp_path / f"run{i}.log" for i in range(len(variant_sets))]
    for i, (v, log) in enumerate(zip(variant_sets, logs, strict=True)):  # started within milliseconds
        argv = ["compare", "--maps", "S10", "--jobs", "1", "--out", str(out), "--seeds", "12", "--variants", v]
        fork_server.start([*argv, "--timesteps", "1000", "--command-line", f"run {i}"], log)
    deadline = time.monotonic() + 300
    while not all(Path(f"{log}.rc").exists() for log in logs) and time.monotonic() < deadline:
        time.sleep(0.05)
    computed = []
    for log in logs:
        assert Path(f"{log}.rc").read_text() == "0", log.read_text()
        counts = re.search(r"(\d+) cells run, (\d+) already done", log.read_text())
        assert counts and int(counts[1]) + int(counts[2]) == 24  # each cell of the command: run here or found done
        computed.append(int(counts[1]))
    now, records, torn = _lines(out)
    assert now.startswith(before) and torn == 0
    ids = [record_id(r) for r in records]
    assert len(ids) == len(set(ids)), "a cell was stored twice"
    union = {c.key for vs in variant_sets for c in make_cells(["S10"], 12, vs.split(","))}
    assert union <= {r["key"] for r in records}
    assert len(records) == 201 + len(union)  # prefill (and its own run) + the union, nothing else
    _summary_matches_store(out, commands)
    csv_rows = (out / "cells.csv").read_text().splitlines()
    assert len(csv_rows) == 1 + len(records)  # the last rebuild saw every record
    # they ran at the same time: between them they computed some cells twice, and stored each once
    assert sum(computed) > len(union), computed


def test_write_error_keeps_earlier_records_and_is_one_line(tmp_path: Path, first_run: Path) -> None:
    out = tmp_path / "results"
    before = _prefill(first_run, out, 11)
    limit = len(before) + 300  # the next line is cut after 300 bytes, then the file is "full"

    def small_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a core dump, as on a full disk
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    bigger = _compare(out, "--seeds", "3", "--variants", "a,b,c,d", "--timesteps", "1000")
    failed = subprocess.run(bigger, capture_output=True, text=True, preexec_fn=small_files)
    assert failed.returncode == 2
    err = failed.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("sb3-iql: error: cannot append to") and "cells.jsonl" in err and "intact" in err
    now, records, torn = _lines(out)
    assert now.startswith(before) and len(records) == 12 and torn == 1  # the cut line, skipped
    rerun = subprocess.run(bigger, capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr
    now, records, torn = _lines(out)
    assert now.startswith(before) and torn == 1
    assert len({record_id(r) for r in records}) == len(records) == 12 + 12


def test_workers_end_with_a_killed_compare(tmp_path: Path) -> None:
    psutil = pytest.importorskip("psutil")
    argv = [*CLI, "compare", "--maps", "S20", "--seeds", "6", "--variants", "a", "--jobs", "2", "--out", str(tmp_path)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parent = psutil.Process(proc.pid)

    def workers() -> list:
        return [c for c in parent.children(recursive=True) if "loky" in " ".join(c.cmdline())]

    assert _wait_for(proc, lambda: len(workers()) >= 2, timeout=60), "no worker processes started"
    time.sleep(1.0)  # the workers are computing cells
    children = parent.children(recursive=True)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 5
    alive = children
    while alive and time.monotonic() < deadline:
        alive = [c for c in alive if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
        time.sleep(0.05)
    for c in alive:  # do not leave them behind if the test fails
        c.kill()
    assert not alive, f"{len(alive)} processes outlived their killed parent by 5 s"
