"""The second red-team pass (issue 21), one row per attack: real results folders edited on disk,
real command lines, real processes stopped with a real SIGINT. Nothing is mocked.

A new attack is one row of a table: :data:`FOLDER_ATTACKS` (an edit of a results folder and what
``plot`` must say), :data:`CLI_ATTACKS` (a command line and its one error line) or
:data:`API_ATTACKS` (a Python call and the one line naming its argument).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from sb3_iql import IQL, GridEnv
from sb3_iql.cli.commands import main
from sb3_iql.experiments.store import JSONL
from sb3_iql.grid.maps import GridMap, load_builtin_map

CLI = [sys.executable, "-m", "sb3_iql.cli.commands"]
TINY = ["--seeds", "2", "--timesteps", "3000", "--jobs", "1"]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real results folder: S10, variants a and c (two UCH distances), 2 seeds."""
    out = tmp_path_factory.mktemp("attacks") / "results"
    argv = ["compare", "--maps", "S10", "--variants", "a,c", "--distances", "euclidean,chebyshev", *TINY]
    assert main([*argv, "--out", str(out)]) == 0
    return out


# ---------------------------------------------------------------------------------------------- folder edits
def _lines(folder: Path) -> list[str]:
    return (folder / JSONL).read_text().splitlines()


def _insert(folder: Path, line: str) -> int:
    """Insert ``line`` in the middle of cells.jsonl; its 1-based line number."""
    lines = _lines(folder)
    at = len(lines) // 2
    lines.insert(at, line)
    (folder / JSONL).write_text("\n".join(lines) + "\n")
    return at + 1


def forged(**fields: object) -> Callable[[Path], int]:
    """A record of seed 4 (not in the folder) with ``fields`` changed, in the middle of cells.jsonl."""

    def edit(folder: Path) -> int:
        rec = json.loads(_lines(folder)[0])
        key = rec["key"].rsplit("/", 1)[0] + "/4"
        rec |= {"key": key, "seed": 4, "id": f"{key}@{rec['settings_id']}"}
        return _insert(folder, json.dumps(rec | fields))

    return edit


def nested(folder: Path) -> int:
    depth = 100_000
    return _insert(folder, "[" * depth + "]" * depth)


def curves(**arrays: np.ndarray) -> Callable[[Path], int]:
    def edit(folder: Path) -> int:
        path = sorted((folder / "curves").iterdir())[0]
        with np.load(path) as npz:
            data = {k: npz[k] for k in npz.files}
        with open(path, "wb") as fh:
            np.savez(fh, **(data | {k: v(len(data["returns"])) for k, v in arrays.items()}))  # type: ignore[operator]
        return 0

    return edit


def edited_map(folder: Path) -> int:
    path = next((folder / "maps").iterdir())
    gm = GridMap.from_file(path)
    grid = gm.grid.copy()
    grid[0, 0] = 1  # a corner far from the path: the map stays solvable, its digest does not
    path.write_text(GridMap(grid, gm.start, gm.goal, name=gm.name).to_text())
    return 0


# (attack, the edit, exit code of plot, what its one stderr line says; {LINE}: the edited line)
FOLDER_ATTACKS = [
    ("algo contradicts the key", forged(algo="xyz"), 0, "line {LINE}: field 'algo': 'xyz' contradicts the key"),
    ("map contradicts the key", forged(map="S99"), 0, "line {LINE}: field 'map': 'S99' contradicts the key"),
    ("variant contradicts the key", forged(variant="z"), 0, "field 'variant': 'z' contradicts the key"),
    ("label of another variant", forged(label="d) IQL"), 0, "field 'label': 'd) IQL' is not the key's label"),
    ("ratio is text", forged(ratio="x"), 0, "line {LINE}: field 'ratio': expected a finite number, got 'x'"),
    ("eta is text", forged(eta="abc"), 0, "field 'eta': expected a finite number, got 'abc'"),
    ("eta is NaN", forged(eta=math.nan), 0, "field 'eta': expected a finite number, got nan"),
    ("eta is inf", forged(eta=math.inf), 0, "field 'eta': expected a finite number, got inf"),
    ("timesteps is text", forged(timesteps="many"), 0, "field 'timesteps': expected a finite number, got 'many'"),
    ("a list for a scalar", forged(d=[1, 2]), 0, "field 'd': expected a finite number, got [1, 2]"),
    ("a flag that is a number", forged(converged=3), 0, "field 'converged': expected true or false, got 3"),
    ("a digest that is a path", forged(settings={"map_digest": "../../x"}), 0, "'settings.map_digest': expected"),
    ("an empty object", lambda folder: _insert(folder, "{}"), 0, "line {LINE}: not a cell record: no 'key'"),
    ("100,000-deep nesting", nested, 0, "line {LINE}: nested too deeply to be a cell record"),
    ("all-NaN returns", curves(returns=lambda n: np.full(n, np.nan)), 2, "'returns' holds"),
    ("2-D curve array", curves(lengths=lambda n: np.ones((n, 2))), 2, "'lengths' has 2 dimensions, expected 1"),
    ("edited map file", edited_map, 2, "the map is not the one of its digest"),
]


@pytest.mark.parametrize(
    ("edit", "code", "expected"), [a[1:] for a in FOLDER_ATTACKS], ids=[a[0] for a in FOLDER_ATTACKS]
)
def test_an_edited_results_folder_is_one_line_never_a_traceback(
    edit: Callable[[Path], int], code: int, expected: str, results: Path, tmp_path: Path, capsys
) -> None:
    folder = tmp_path / "results"
    shutil.copytree(results, folder)
    line = edit(folder)
    got, _, err = _run(["plot", "--results", str(folder), "--out", str(tmp_path / "fig")], capsys)
    assert got == code, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert expected.format(LINE=line) in err
    if code == 0:  # the record is skipped, counted in the note, and the figures drawn without it
        assert err.startswith(f"note: {folder / JSONL}: skipped 1 record(s)")
        assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == ["curves.png", "d_bars.png", "paths.png"]


def test_a_forged_record_never_becomes_a_summary_row(results: Path, tmp_path: Path, capsys) -> None:
    folder = tmp_path / "results"
    shutil.copytree(results, folder)
    forged(algo="xyz")(folder)
    argv = ["compare", "--maps", "S10", "--variants", "a", *TINY, "--out", str(folder)]
    code, out, _ = _run(argv, capsys)
    assert code == 0 and "note: " in out and "skipped 1 record(s)" in out
    summary = (folder / "summary.md").read_text()
    assert summary.count("| a) Q-learning |") == 1 and "XYZ" not in summary


def test_two_settings_or_two_maps_of_one_name_are_never_pooled(results: Path, tmp_path: Path, capsys) -> None:
    folder = tmp_path / "two"
    shutil.copytree(results, folder)
    argv = ["compare", "--maps", "S10", "--variants", "a", "--seeds", "2", "--jobs", "1", "--out", str(folder)]
    assert main([*argv, "--timesteps", "4000"]) == 0
    ids = sorted({json.loads(line)["settings_id"] for line in _lines(folder) if "/iql/a/" in line})
    assert len(ids) == 2
    code, _, err = _run(["plot", "--results", str(folder), "--settings", ",".join(ids), "--out", str(tmp_path)], capsys)
    assert code == 2 and any(f"has cells of two settings ids, {a} and {b}" in err for a, b in (ids, ids[::-1])), err
    assert len(err.strip().splitlines()) == 1
    arenas = tmp_path / "arenas"  # two different maps, both named arena, of two algorithms
    s10 = load_builtin_map("S10")
    for sub, variant, block in (("m1", "a", False), ("m2", "b", True)):
        grid = s10.grid.copy()
        grid[0, 0] = int(block)
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "arena.txt").write_text(GridMap(grid, s10.start, s10.goal).to_text())
        argv = ["compare", "--map", str(tmp_path / sub / "arena.txt"), "--variants", variant, *TINY]
        assert main([*argv, "--out", str(arenas)]) == 0
    code, _, err = _run(["plot", "--results", str(arenas), "--out", str(tmp_path / "fig")], capsys)
    assert code == 2 and "two different maps are named 'arena' (map digests" in err, err


# ---------------------------------------------------------------------------------------------- command lines
def _npy(tmp_path: Path) -> str:
    grid = np.zeros((4, 4))
    grid[1, 1], grid[2, 2] = 0.5, -1
    np.save(tmp_path / "half.npy", grid)
    return str(tmp_path / "half.npy")


# (argv, text of the one error line); {TMP} is the test's folder, {NPY} a map with 0.5 and -1
CLI_ATTACKS = [
    (["compare", "--maps", "S10", "--timesteps", "1e30"], "argument --timesteps: must be at most 1e+15 steps"),
    (["train", "S10", "--timesteps", "1e30"], "argument --timesteps: must be at most 1e+15 steps, got '1e30'"),
    (["train", "S10", "--timesteps", str(2**63)], "argument --timesteps: must be at most 1e+15 steps"),
    (["reproduce", "--timesteps", "1e19"], "argument --timesteps: must be at most 1e+15 steps"),
    (["train", "S10", "--save", "/proc/model"], "--save /proc/model.zip: its folder /proc: not writable"),
    (["train", "S10", "--save", "/proc/sub/model"], "its folder /proc/sub: /proc is not writable"),
    (["train", "--map", "{NPY}", "--start", "0,0", "--goal", "3,3"], "a .npy map must hold 0 (free) and 1 (obstacle)"),
]


@pytest.mark.parametrize(("argv", "expected"), CLI_ATTACKS, ids=[" ".join(a)[:50] for a, _ in CLI_ATTACKS])
def test_a_bad_command_line_is_one_line_before_any_work(argv: list[str], expected: str, tmp_path: Path, capsys) -> None:
    argv = [a.format(TMP=tmp_path, NPY=_npy(tmp_path)) for a in argv]
    t0 = time.perf_counter()
    code, _, err = _run(argv, capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert expected in err
    assert time.perf_counter() - t0 < 20  # refused before training


def test_compare_stop_none_runs_the_budget_and_distance_tags_survive_the_console(tmp_path: Path, capsys) -> None:
    argv = ["compare", "--maps", "S10", "--variants", "a,c", "--distances", "euclidean,chebyshev", "--stop", "none"]
    code, out, err = _run([*argv, *TINY, "--out", str(tmp_path)], capsys)
    assert code == 0, err
    assert "c) QL + UCH [euclidean]" in out and "c) QL + UCH [chebyshev]" in out  # not eaten as rich markup
    records = [json.loads(line) for line in _lines(tmp_path)]
    assert {r["timesteps"] for r in records} == {3000} and not any(r["stopped"] for r in records)


def test_a_cells_seconds_leave_out_the_process_start_up(tmp_path: Path) -> None:
    """A fresh process: numba's kernels load for the first cell, and its seconds must not show it."""
    argv = [*CLI, "compare", "--maps", "S10", "--variants", "a", "--seeds", "3", "--jobs", "1", "--out", str(tmp_path)]
    subprocess.run(argv, check=True, capture_output=True)
    records = [json.loads(line) for line in _lines(tmp_path)]
    assert max(r["seconds"] for r in records) < 1.0, [r["seconds"] for r in records]  # S10 QL: ~0.02 s a cell
    assert sum("warmup_seconds" in r for r in records) == 1  # reported apart, once per process


# ---------------------------------------------------------------------------------------------- Python API
def _zip(tmp_path: Path, how: str) -> Path:
    IQL("GridS10-v0").save(tmp_path / "good")
    with zipfile.ZipFile(tmp_path / "good.zip") as z:
        entries = {n: z.read(n) for n in z.namelist()}
    if how == "half data":
        entries["data"] = entries["data"][: len(entries["data"]) // 2]
    else:
        del entries["policy.pth"]
    with zipfile.ZipFile(tmp_path / "bad.zip", "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return tmp_path / "bad.zip"


def _schedule(changes: object) -> object:
    from sb3_iql.changing.changes import MapSchedule

    return MapSchedule(load_builtin_map("S10"), changes)  # type: ignore[arg-type]


def _change(at: int) -> object:
    from sb3_iql.changing.changes import MapChange

    return MapChange(block=[(1, 1)], at_episode=at)


def _batch(budget: float) -> object:
    return _run_batch(total_timesteps=budget)


def _run_batch(**kwargs: object) -> object:
    from sb3_iql.iql.many_seeds import run_batch

    return run_batch(**({"env": "GridS10-v0", "seeds": 1, "total_timesteps": 100} | kwargs))  # type: ignore[arg-type]


# (call(tmp_path), exception, what its one line says)
API_ATTACKS = [
    (lambda t: IQL("GridS10-v0").learn(math.nan), ValueError, "total_timesteps must be a non-negative integer"),
    (lambda t: IQL("GridS10-v0").learn(math.inf), ValueError, "total_timesteps must be a non-negative integer"),
    (lambda t: IQL("GridS10-v0", learning_starts=math.inf), ValueError, "learning_starts must be a non-negative"),
    (lambda t: IQL("GridS10-v0", convergence_window=math.inf), ValueError, "convergence_window must be a positive"),
    (lambda t: IQL("GridS10-v0", convergence_window=2.5), ValueError, "convergence_window must be a positive"),
    (lambda t: IQL("GridS10-v0", seed=1.5), ValueError, "seed must be a non-negative integer or None, got 1.5"),
    (lambda t: IQL("GridS10-v0", stats_window_size=math.inf), ValueError, "stats_window_size must be a positive"),
    (lambda t: _batch(1e30), ValueError, "total_timesteps must be at most 1e+15"),
    (lambda t: _run_batch(seeds=1.5), ValueError, "seeds must be a positive integer, got 1.5"),
    (lambda t: _run_batch(seeds=[1.5]), ValueError, "seeds must be non-negative integers, got 1.5 in [1.5]"),
    (lambda t: _run_batch(n_jobs=math.inf), ValueError, "n_jobs must be a positive integer, got inf"),
    (lambda t: GridEnv("S10", max_steps=math.inf), ValueError, "max_steps must be a positive integer, got inf"),
    (lambda t: GridEnv("S10", goal_reward="x"), ValueError, "goal_reward must be a finite number, got 'x'"),
    (lambda t: GridMap.random(2.5), ValueError, "size must be at least 2 × 2: an integer or a (rows, cols) pair"),
    (lambda t: _batch(math.nan), ValueError, "total_timesteps must be a positive integer, got nan"),
    (lambda t: _schedule(None), ValueError, "MapSchedule changes must be a list of MapChange, got None"),
    (lambda t: _change(10**30), ValueError, "MapChange at_episode must be at most"),
    (lambda t: IQL.load(_zip(t, "half data")), ValueError, "its 'data' entry is not valid JSON"),
    (lambda t: IQL.load(_zip(t, "no policy")), ValueError, "no 'policy.pth' entry (the Q-table)"),
]


@pytest.mark.parametrize(("call", "exc", "expected"), API_ATTACKS)
def test_a_bad_api_argument_is_one_line_naming_it(call: Callable, exc: type, expected: str, tmp_path: Path) -> None:
    with pytest.raises(exc) as info:
        call(tmp_path)
    assert expected in str(info.value) and len(str(info.value).splitlines()) == 1


def test_schedule_optima_use_the_envs_moves() -> None:
    from sb3_iql.changing.changes import MapChange, MapSchedule
    from sb3_iql.grid.astar import shortest_path

    s10 = load_builtin_map("S10")
    path = shortest_path(s10, connectivity=4)[1]
    sched = MapSchedule(s10, [MapChange(block=[path[len(path) // 2]], at_episode=5)])
    env = GridEnv(s10, connectivity=4, schedule=sched)
    four = [shortest_path(v, connectivity=4)[0] for v in sched.versions]
    assert list(env.schedule.optimal_lengths) == four  # type: ignore[union-attr]
    assert [env.version_tables(k).optimal_length for k in range(2)] == four
    assert list(sched.optimal_lengths) == [shortest_path(v)[0] for v in sched.versions]  # its own: 8 moves
    assert four[0] > sched.optimal_lengths[0]


# ---------------------------------------------------------------------------------------------- Ctrl-C
def _session(pid: int) -> list[int]:
    """Every live process of the session ``pid`` leads (zombies excluded)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == pid and fields[0] != "Z":
                out.append(int(entry))
    return out


def _started_workers(pid: int) -> int:
    """Worker processes of the session ``pid`` past their start-up: their initializer
    (:func:`~sb3_iql.experiments.workers.exit_with_parent`) has started its watch thread."""
    workers = [p for p in _session(pid) if p != pid]
    return sum(len(os.listdir(f"/proc/{p}/task")) >= 2 for p in workers if os.path.isdir(f"/proc/{p}/task"))


def _interrupt(proc: subprocess.Popen, ready: Callable[[], bool], timeout: float = 120) -> float:
    """Wait until ``ready()``, send SIGINT to the process group (as Ctrl-C does); seconds until it ended."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None and time.monotonic() < deadline, "the run ended or never got going"
        time.sleep(0.05)
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return time.monotonic() - t0


@pytest.fixture
def compiled_kernels() -> None:
    """numba's disk cache of the kernels, written before a subprocess is interrupted: a fresh clone (CI)
    has none, and a process compiling for a minute cannot stop within seconds; the attack is Ctrl-C
    during training, not during the one-time compile."""
    from sb3_iql.experiments.runner import warm_up

    warm_up(False)


@pytest.mark.slow
@pytest.mark.usefixtures("compiled_kernels")
def test_ctrl_c_on_compare_is_one_line_keeps_the_cells_and_leaves_no_process(tmp_path: Path) -> None:
    argv = [*CLI, "compare", "--maps", "S10", "--variants", "a", "--seeds", "6", "--jobs", "2", "--stop", "none"]
    log = tmp_path / "err"
    with open(log, "w") as err:
        proc = subprocess.Popen(
            [*argv, "--timesteps", "100000000", "--out", str(tmp_path / "r")],
            stdout=subprocess.DEVNULL, stderr=err, start_new_session=True,
        )  # fmt: skip
        seconds = _interrupt(proc, lambda: _started_workers(proc.pid) >= 2 and time.sleep(1) is None)
    text = log.read_text()
    assert seconds < 2.0 and proc.returncode == 130, (seconds, text)
    assert "Traceback" not in text and text.strip().splitlines()[-1].startswith("sb3-iql compare: interrupted; the")
    time.sleep(0.5)
    assert _session(proc.pid) == []  # no worker left
    if (tmp_path / "r" / JSONL).exists():  # what finished is kept, every line whole
        assert all(json.loads(line) for line in _lines(tmp_path / "r"))


BATCH = """
import signal, sys, time, warnings
warnings.simplefilter("always")
from sb3_iql.iql.many_seeds import BatchInterrupted, run_batch
handler = signal.getsignal(signal.SIGINT)
def note(*args):  # when the SIGINT came: the time to stop is measured from it, in this process
    global t0
    t0 = time.monotonic()
    handler(*args)
signal.signal(signal.SIGINT, note)
try:
    run_batch("GridS30-v0", [0, 1, 2], 10**12, stop_on_convergence=False, n_jobs=2)
except BatchInterrupted as exc:
    print(exc, len(exc.result.learners), f"{time.monotonic() - t0:.3f}", flush=True)
    sys.exit(130)
"""


@pytest.mark.slow
@pytest.mark.usefixtures("compiled_kernels")
def test_ctrl_c_stops_run_batch_threads_within_2_s_after_its_estimate(tmp_path: Path) -> None:
    out, err = tmp_path / "out", tmp_path / "err"
    with open(out, "w") as o, open(err, "w") as e:
        proc = subprocess.Popen([sys.executable, "-c", BATCH], stdout=o, stderr=e, start_new_session=True)
        seconds = _interrupt(proc, lambda: "run_batch: this 30×30 map" in err.read_text() and time.sleep(2) is None)
    text, stopped = out.read_text().strip().rsplit(" ", 1)
    # every thread stopped and the finished learners handed back within 2 s of the signal; the
    # interpreter's own exit (freeing numba, torch) comes on top: seconds on a loaded machine
    assert float(stopped) < 2.0 and seconds < 10 and proc.returncode == 130, (stopped, seconds, err.read_text())
    warning = err.read_text()  # the estimate came first, in one warning
    assert (
        "should take about" in warning
        and "min for the whole budget" in warning
        and "3 learners on 2 threads" in warning
    )
    assert text == "run_batch: interrupted; 0 of 3 learners had finished (kept in .result) 0"
    assert _session(proc.pid) == []


LONG = """
import warnings
warnings.simplefilter("always")
from sb3_iql.iql.many_seeds import run_batch
run_batch("GridS10-v0", [0], 10**12, stop_on_convergence=False, n_jobs=1)
"""


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024


@pytest.mark.slow
@pytest.mark.usefixtures("compiled_kernels")
def test_a_1e12_budget_without_a_stop_runs_in_bounded_memory(tmp_path: Path) -> None:
    """Issue 21 item 7: one learner on S10 runs millions of episodes a second; its records used to grow
    by ~0.2 GB a second until the memory guard stopped it. They are now decimated past keep_episodes:
    after the first seconds the process no longer grows."""
    err = tmp_path / "err"
    with open(err, "w") as e:
        proc = subprocess.Popen(
            [sys.executable, "-c", LONG], stdout=subprocess.DEVNULL, stderr=e, start_new_session=True
        )
        try:
            deadline = time.monotonic() + 120
            while "run_batch:" not in err.read_text():
                assert proc.poll() is None and time.monotonic() < deadline, err.read_text()
                time.sleep(0.05)
            time.sleep(3)
            before = _rss_mb(proc.pid)
            time.sleep(8)
            after = _rss_mb(proc.pid)
            assert proc.poll() is None  # still training: no MemoryError
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert after - before < 30, (before, after)
