"""The results store on real files: append-only, torn lines, duplicates, read-only reading, settings ids."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from sb3_iql.cli.commands import main
from sb3_iql.experiments import runner as ex
from sb3_iql.experiments.cells import Cell, cell_id, cell_settings, make_cells
from sb3_iql.experiments.reports import summarize
from sb3_iql.experiments.store import JSONL, Store, atomic_write, record_id, remove_stale_temps, settings_difference
from sb3_iql.grid.maps import GridMap

TINY = {"budget": {"S10": 800}, "deep_steps": 2000, "greedy_every": 1000}


def _record(seed: int, settings: str = "aaaaaaaaaaaa", **extra: object) -> dict:
    key = f"S10/iql/a/-/{seed}"
    rec = {"id": f"{key}@{settings}", "settings_id": settings, "key": key, "map": "S10", "algo": "iql"}
    rec |= {"variant": "a", "distance": "-", "seed": seed, "label": "a) Q-learning", "optimal_length": 13.9}
    return rec | {"seconds": 0.1, "greedy_success": True, "ratio": 1.0, "converged": False} | extra


def _tree(folder: Path) -> dict[str, tuple[int, int, str]]:
    """Every file below ``folder``: (size, mtime in ns, SHA-256)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = Path(root) / name
            st = p.stat()
            digest = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
            out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns, digest)
    return out


def test_append_only_torn_line_and_duplicates(tmp_path: Path) -> None:
    store = Store(tmp_path)
    assert store.add(_record(0, _curves={"lengths": [3, 2]}))
    jl = tmp_path / JSONL
    first = jl.read_bytes()
    with open(jl, "ab") as fh:
        fh.write(b'{"id": "S10/iql/a/-/1@aaaa", "key": "S1')  # a writer killed mid-line
    other = Store(tmp_path)
    assert list(other.records) == ["S10/iql/a/-/0@aaaaaaaaaaaa"]
    assert other.add(_record(1))  # closes the torn line with a newline, then appends
    assert not other.add(_record(1))  # already stored: not appended again
    assert not store.add(_record(1))  # another writer's cell, seen under the lock
    data = jl.read_bytes()
    assert data.startswith(first)
    lines = data.decode().splitlines()
    assert lines[1] == '{"id": "S10/iql/a/-/1@aaaa", "key": "S1' and json.loads(lines[2])["seed"] == 1
    again = Store(tmp_path, readonly=True)
    assert again.torn == 1 and len(again.records) == 2
    with open(jl, "a") as fh:  # a duplicate line (e.g. from an older version) counts once, the first wins
        fh.write(json.dumps(_record(0, ratio=2.0)) + "\n")
    assert Store(tmp_path, readonly=True).records["S10/iql/a/-/0@aaaaaaaaaaaa"]["ratio"] == 1.0
    assert np.array_equal(again.curves(again.records["S10/iql/a/-/0@aaaaaaaaaaaa"])["lengths"], [3, 2])


@pytest.mark.parametrize(
    ("line", "problem"),
    [
        ("{}", "line 2: not a cell record: no 'key'"),
        ("[1, 2]", "line 2: not a cell record (a JSON list"),
        ('{"key": 5}', "line 2: not a cell record: no 'map'"),
    ],
)
def test_a_malformed_record_is_skipped_and_noted_naming_file_and_line(tmp_path: Path, line: str, problem: str) -> None:
    Store(tmp_path).add(_record(0))
    with open(tmp_path / JSONL, "a") as fh:
        fh.write(line + "\n")
    store = Store(tmp_path, readonly=True)
    assert list(store.records) == ["S10/iql/a/-/0@aaaaaaaaaaaa"] and len(store.skipped) == 1
    assert str(store.note()).startswith(f"{tmp_path / JSONL}: skipped 1 record(s) that are not usable: {problem}")


def test_readonly_store_and_atomic_writes_touch_nothing_else(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no such results folder"):
        Store(tmp_path / "missing", readonly=True)
    with pytest.raises(ValueError, match=r"no cells\.jsonl in"):
        Store(tmp_path, readonly=True)
    assert list(tmp_path.iterdir()) == []  # reading created nothing
    atomic_write(tmp_path / "a.txt", "one")
    stale = tmp_path / ".a.txt.999999999.abcd.tmp"  # left by a dead process
    stale.write_text("half")
    mine = tmp_path / f".a.txt.{os.getpid()}.abcd.tmp"
    mine.write_text("in progress")
    assert remove_stale_temps(tmp_path) == 1 and mine.exists() and not stale.exists()
    assert (tmp_path / "a.txt").read_text() == "one"


def test_plot_reads_and_never_writes_the_results(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "results"
    argv = ["compare", "--maps", "S10", "--seeds", "2", "--variants", "a,d", "--timesteps", "3000", "--jobs", "1"]
    assert main([*argv, "--out", str(out)]) == 0
    before = _tree(out)
    assert main(["plot", "--results", str(out), "--out", str(tmp_path / "fig")]) == 0
    assert _tree(out) == before  # no file written, created or touched (sizes, mtimes, hashes)
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == ["curves.png", "d_bars.png", "paths.png"]
    assert capsys.readouterr().err == ""


def test_settings_include_every_config_key_but_the_output() -> None:
    tab, deep = Cell("S10", "iql", "a", seed=3), Cell("S10", "dqn", seed=3)
    base = {"budget": {"S10": 1000}, "deep_steps": 2000, "greedy_every": 500, "tensorboard_log": None}
    ids = {c: cell_id(c, base) for c in (tab, deep)}
    assert ids[tab].startswith("S10/iql/a/-/3@")
    assert cell_id(Cell("S10", "dqn", seed=4), base).split("@")[1] == ids[deep].split("@")[1]  # seeds share settings
    assert cell_id(tab, base | {"tensorboard_log": "runs/"}) == ids[tab]  # where logs go changes nothing
    assert cell_id(tab, base | {"stop_rule": "tolerance", "tolerance": 0.01}) != ids[tab]  # a new setting counts
    assert cell_id(deep, base | {"stop_rule": "tolerance"}) != ids[deep]
    assert cell_id(tab, base | {"deep_steps": 9}) == ids[tab] and cell_id(deep, base | {"deep_steps": 9}) != ids[deep]
    assert cell_id(deep, base | {"budget": {"S10": 9}}) == ids[deep] and cell_id(tab, base | {"budget": {}}) != ids[tab]
    assert cell_id(tab, {"budget": {"S10": 200_000}}) == cell_id(tab, {})  # a default equals leaving it out
    s = cell_settings(deep, base)
    assert s["hparams"]["learning_rate"] == 1e-3 and s["versions"]["sb3_iql"] and s["map_digest"]
    moved = GridMap.from_file(Path(__file__).parent.parent / "envs" / "S10.txt", name="other")
    other = make_cells([moved], 1, "a")[0]
    assert cell_id(other, {}).split("@")[1] == cell_id(Cell("S10", "iql", "a"), {}).split("@")[1]  # content, not name
    assert settings_difference({"budget": 300, "x": {"y": 1}}, {"budget": 2000, "x": {}}) == (
        "budget: 300 → 2000; x.y: 1 → (unset)"
    )


def test_rerun_with_another_budget_computes_new_cells(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["compare", "--maps", "S10", "--seeds", "2", "--variants", "a", "--jobs", "1", "--out", str(tmp_path)]
    assert main([*argv, "--timesteps", "300"]) == 0
    assert main([*argv, "--timesteps", "2000"]) == 0
    text = capsys.readouterr().out
    assert "note: 2 stored cells of these keys were run with other settings (budget: 300 → 2000)" in text
    assert "2 cells run, 0 already done" in text.split("note:")[1]  # never reused
    store = Store(tmp_path, readonly=True)
    assert sorted(r["timesteps"] for r in store.records.values()) == [300, 300, 2000, 2000]
    new = summarize(r for r in store.records.values() if r["timesteps"] == 2000)
    assert (tmp_path / "summary.json").read_text() == json.dumps(new, indent=1, default=float)  # the new cells only
    assert main([*argv, "--timesteps", "2000"]) == 0
    assert "0 cells run, 2 already done" in capsys.readouterr().out
    assert main(["plot", "--results", str(tmp_path), "--out", str(tmp_path / "fig")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "has cells of 2 settings (budget: 300 → 2000)" in err and "--settings" in err
    assert main(["plot", "--results", str(tmp_path), "--out", str(tmp_path / "fig"), "--settings", "latest"]) == 0
    sid = next(iter(store.records.values()))["settings_id"]
    assert main(["plot", "--results", str(tmp_path), "--out", str(tmp_path / "f2"), "--settings", sid]) == 0


def test_api_resume_uses_the_ids(tmp_path: Path) -> None:
    cells = make_cells(["S10"], 2, "ab")
    store, n = ex.run_compare(cells, tmp_path, TINY, jobs=1)
    assert n == 4 and set(store.records) == {cell_id(c, TINY) for c in cells}
    assert all(record_id(r) == r["id"] == f"{r['key']}@{r['settings_id']}" for r in store.records.values())
    assert ex.run_compare(cells, tmp_path, TINY, jobs=1)[1] == 0
    assert ex.run_compare(cells, tmp_path, TINY | {"budget": {"S10": 900}}, jobs=1)[1] == 4
