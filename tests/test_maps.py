"""GridMap, its loaders (.txt, MovingAI .map/.scen, .npy, .png), their errors and the eq. 3 numbering."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sb3_iql import GridMap, shortest_path
from sb3_iql.grid.maps import builtin_map_names, builtin_map_path, load_builtin_map, read_scenarios
from sb3_iql.grid.moves import transition_tables

SMALL = """\
; a comment line
S..#
.#..
...G
"""
SMALL_GRID = [[0, 0, 0, 1], [0, 1, 0, 0], [0, 0, 0, 0]]


def where(path, line: int | None = None) -> str:
    """Regex prefix of an error message about ``path`` (and ``line``)."""
    return re.escape(str(path)) + (f", line {line}" if line is not None else "")


# ---------------------------------------------------------------------------- GridMap
def test_gridmap_basics():
    gm = GridMap(SMALL_GRID, (0, 0), (2, 3), name="small")
    assert gm.grid.dtype == np.uint8
    assert gm.grid.tolist() == SMALL_GRID
    assert not gm.grid.flags.writeable
    assert (gm.start, gm.goal, gm.shape, gm.n_rows, gm.n_cols, gm.n_states) == (
        (0, 0),
        (2, 3),
        (3, 4),
        3,
        4,
        12,
    )
    assert isinstance(gm.start[0], int)
    assert gm.to_state((2, 3)) == 11 == gm.goal_state
    assert gm.to_cell(6) == (1, 2)
    assert all(gm.to_cell(gm.to_state((r, c))) == (r, c) for r in range(3) for c in range(4))
    assert gm.start_state == 0
    assert "small" in repr(gm)
    with pytest.raises(ValueError, match="off the map"):
        gm.to_state((3, 0))
    with pytest.raises(ValueError, match="outside"):
        gm.to_cell(12)


def test_gridmap_accepts_bool_float_and_nonbinary_grids():
    a = GridMap(np.array(SMALL_GRID, dtype=bool), (0, 0), (2, 3))
    b = GridMap(np.array(SMALL_GRID, dtype=float) * 7, (0, 0), (2, 3))
    assert a == b == GridMap(SMALL_GRID, (0, 0), (2, 3))
    assert hash(a) == hash(b)
    assert a != GridMap(SMALL_GRID, (0, 0), (2, 2))
    assert a.with_endpoints(goal=(2, 2)) == GridMap(SMALL_GRID, (0, 0), (2, 2))


@pytest.mark.parametrize(
    ("grid", "start", "goal", "message"),
    [
        ([[0, 0], [0]], (0, 0), (1, 0), "not a rectangular array"),
        ([0, 0, 0], (0, 0), (0, 2), "must be 2-D"),
        (np.zeros((2, 2, 2)), (0, 0), (1, 1), "must be 2-D"),
        (np.zeros((0, 3)), (0, 0), (0, 1), "grid is empty"),
        ([["a", "b"], ["c", "d"]], (0, 0), (1, 1), "must hold numbers"),
        ([[0, np.nan], [0, 0]], (0, 0), (1, 1), "NaN"),
        ([[0, 0], [0, 0]], (0.5, 0), (1, 1), r"start must be a \(row, col\) pair of integers"),
        ([[0, 0], [0, 0]], 3, (1, 1), "start must be a"),
        ([[0, 0], [0, 0]], (0, 0), (1, 2), r"goal \(1, 2\) is off the map of shape \(2, 2\)"),
        ([[0, 0], [0, 0]], (-1, 0), (1, 1), r"start \(-1, 0\) is off the map"),
        ([[1, 0], [0, 0]], (0, 0), (1, 1), r"start \(0, 0\) is on an obstacle"),
        ([[0, 0], [0, 1]], (0, 0), (1, 1), r"goal \(1, 1\) is on an obstacle"),
        ([[0, 0], [0, 0]], (1, 1), (1, 1), "same cell"),
        ([[0, 1], [1, 0]], (0, 0), (1, 1), r"goal \(1, 1\) is unreachable from start \(0, 0\)"),
    ],
)
def test_gridmap_errors(grid, start, goal, message):
    with pytest.raises(ValueError, match=message):
        GridMap(grid, start, goal)


def test_unreachable_check_can_be_disabled():
    gm = GridMap([[0, 1], [1, 0]], (0, 0), (1, 1), check_reachable=False)
    assert shortest_path(gm) == (math.inf, [])


# ---------------------------------------------------------------------------- .txt
def test_txt_round_trip(write):
    p = write("small.txt", SMALL)
    gm = GridMap.from_file(p)
    assert gm.grid.tolist() == SMALL_GRID
    assert (gm.start, gm.goal, gm.name) == ((0, 0), (2, 3), "small")
    assert GridMap.from_text(gm.to_text()) == gm
    assert GridMap.from_file(p, name="other").name == "other"
    # start= / goal= override the S and G cells
    moved = GridMap.from_file(p, start=(2, 0), goal=(0, 2))
    assert (moved.start, moved.goal) == ((2, 0), (0, 2))
    assert moved.grid.tolist() == SMALL_GRID


def test_txt_crlf_blank_edges_and_trailing_spaces(write):
    text = "\r\n\r\n; header\r\nS..#  \r\n.#..\r\n...G\r\n\r\n"
    gm = GridMap.from_file(write("crlf.txt", text))
    assert gm == GridMap(SMALL_GRID, (0, 0), (2, 3))


@pytest.mark.parametrize(
    ("name", "text", "line", "message"),
    [
        ("ragged.txt", "; c\nS...\n...\n...G\n", 3, "ragged row: 3 characters, expected 4"),
        ("unknown.txt", "S...\n..x.\n...G\n", 2, r", column 3: unknown character 'x'"),
        ("tab.txt", "S...\n.\t..\n...G\n", 2, r", column 2: unknown character '\\t'"),
        ("blank.txt", "S...\n\n...G\n", 2, "blank line inside the map"),
    ],
)
def test_txt_errors_with_line(write, name, text, line, message):
    p = write(name, text)
    with pytest.raises(ValueError, match=where(p, line) + ".*" + message):
        GridMap.from_file(p)


@pytest.mark.parametrize(
    ("name", "text", "kwargs", "message"),
    [
        ("empty.txt", "", {}, "the file holds no map"),
        ("comments.txt", "; only\n; comments\n\n", {}, "the file holds no map"),
        ("nostart.txt", "....\n...G\n", {}, r"no start cell \('S'\) in the map"),
        ("nogoal.txt", "S...\n....\n", {}, r"no goal cell \('G'\) in the map"),
        ("twostarts.txt", "S...\n....\nS..G\n", {}, r"2 start cells \('S'\) on lines 1, 3; expected one"),
        ("twogoals.txt", ";\nS..G\n...G\n", {}, r"2 goal cells \('G'\) on lines 2, 3; expected one"),
        ("startwall.txt", "S.#.\n...G\n", {"start": (0, 2)}, r"start \(0, 2\) is on an obstacle"),
        ("goalwall.txt", "S.#.\n...G\n", {"goal": (0, 2)}, r"goal \(0, 2\) is on an obstacle"),
        (
            "startoff.txt",
            "S...\n...G\n",
            {"start": (5, 0)},
            r"start \(5, 0\) is off the map of shape \(2, 4\)",
        ),
        ("goaloff.txt", "S...\n...G\n", {"goal": (0, -1)}, r"goal \(0, -1\) is off the map"),
        ("walled.txt", "S.#.\n..#G\n", {}, r"goal \(1, 3\) is unreachable from start \(0, 0\)"),
        ("cut.txt", "S#..\n#...\n...G\n", {}, "unreachable"),
    ],
)
def test_txt_errors(write, name, text, kwargs, message):
    p = write(name, text)
    with pytest.raises(ValueError, match=where(p) + ": .*" + message):
        GridMap.from_file(p, **kwargs)


def test_file_level_errors(write, tmp_path):
    with pytest.raises(ValueError, match=where(tmp_path / "nope.txt") + ": no such map file"):
        GridMap.from_file(tmp_path / "nope.txt")
    p = write("grid.csv", "0,1\n")
    with pytest.raises(ValueError, match=where(p) + r": unknown map format '.csv'"):
        GridMap.from_file(p)
    p = write("latin1.txt", b"S..\n.\xe9.\n..G\n")
    with pytest.raises(ValueError, match=where(p) + ": not a UTF-8 text file"):
        GridMap.from_file(p)
    p = write("small.txt", SMALL)
    with pytest.raises(ValueError, match=where(p) + ": scen= is only meaningful for MovingAI .map"):
        GridMap.from_file(p, scen=p)


# ---------------------------------------------------------------------------- MovingAI .map / .scen
def movingai_map(rows: list[str], newline: str = "\n", height: int | None = None, width: int | None = None) -> str:
    h = len(rows) if height is None else height
    w = len(rows[0]) if width is None else width
    return newline.join(["type octile", f"height {h}", f"width {w}", "map", *rows]) + newline


def test_movingai_map_with_crlf_and_t_cells(write):
    rows = ["..T.", ".@..", "GS.W", "O..."]
    p = write("crlf.map", movingai_map(rows, newline="\r\n").encode())
    gm = GridMap.from_file(p, start=(0, 0), goal=(3, 3))
    assert gm.grid.tolist() == [[0, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 1], [1, 0, 0, 0]]
    assert gm.name == "crlf"
    scen = write(
        "crlf.scen",
        "version 1\r\n0\tcrlf.map\t4\t4\t1\t0\t2\t3\t5.41421356\r\n0\tcrlf.map\t4\t4\t0\t0\t0\t2\t2.00000000\r\n",
    )
    first = GridMap.from_file(p, scen=scen, index=0)
    assert (first.start, first.goal) == ((0, 1), (3, 2))  # x is the column, y the row
    # around the @ (corner cutting past it is not allowed): W, S, S, E, SE
    assert shortest_path(first)[0] == pytest.approx(4 + math.sqrt(2), abs=1e-9)
    second = GridMap.from_file(p, scen=scen, index=1)
    assert (second.start, second.goal) == ((0, 0), (2, 0))
    assert shortest_path(second)[0] == pytest.approx(2.0)


def test_real_movingai_files_load(movingai_dir):
    gm = GridMap.from_file(
        movingai_dir / "random-32-32-20.map", scen=movingai_dir / "random-32-32-20-random-1.scen", index=0
    )
    assert gm.shape == (32, 32)
    # scenario row 0 (CRLF file): 7  random-32-32-20.map  32 32  5 16  31 24  31.31370850
    assert (gm.start, gm.goal) == ((16, 5), (24, 31))
    # the single 'T' cell of random-32-32-20.map (line 22 = row 17, column 30) is an obstacle
    rows = (movingai_dir / "random-32-32-20.map").read_text().splitlines()[4:]
    assert rows[17][30] == "T" and gm.grid[17, 30] == 1
    expected = [[ch in "@OTW" for ch in row] for row in rows]
    assert gm.grid.astype(bool).tolist() == expected
    empty = GridMap.from_file(movingai_dir / "empty-16-16.map", start=(0, 0), goal=(15, 15))
    assert empty.grid.sum() == 0


def test_read_scenarios(movingai_dir):
    rows = read_scenarios(movingai_dir / "random-32-32-20-random-1.scen")
    assert len(rows) == 409
    assert rows[0] == {
        "map": "random-32-32-20.map",
        "width": 32,
        "height": 32,
        "start": (16, 5),
        "goal": (24, 31),
        "optimal_length": 31.3137085,
        "line": 2,
    }


@pytest.mark.parametrize(
    ("rows", "kwargs", "line", "message"),
    [
        (["....", ".X..", "...."], {}, 6, r", column 2: unknown MovingAI terrain 'X'"),
        (["....", "...", "...."], {}, 6, ": row has 3 characters, header says width 4"),
        (["....", "....", "...."], {"height": 2}, 7, ": more map rows than the header's height 2"),
    ],
)
def test_movingai_map_errors_with_line(write, rows, kwargs, line, message):
    p = write("bad.map", movingai_map(rows, **kwargs))
    with pytest.raises(ValueError, match=where(p, line) + message):
        GridMap.from_file(p, start=(0, 0), goal=(2, 3))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (movingai_map(["....", "...."], height=3), "header says height 3 but the file has 2 map rows"),
        ("type octile\nheight 2\nwidth 4\n....\n....\n", "not a MovingAI map: no 'map' line"),
        ("type octile\nwidth 4\nmap\n....\n", "MovingAI header lacks 'height'"),
        ("type octile\nheight two\nwidth 4\nmap\n....\n", "height/width are not integers"),
        ("", "not a MovingAI map"),
    ],
)
def test_movingai_map_errors(write, text, message):
    p = write("bad.map", text)
    with pytest.raises(ValueError, match=where(p) + ": .*" + message):
        GridMap.from_file(p, start=(0, 0), goal=(1, 3))


def test_movingai_endpoint_and_scenario_errors(write, movingai_dir):
    m = movingai_dir / "random-32-32-10.map"
    scen = movingai_dir / "random-32-32-10-random-1.scen"
    with pytest.raises(ValueError, match=where(m) + r": this format stores no start; pass start=\(row, col\)"):
        GridMap.from_file(m)
    with pytest.raises(ValueError, match=where(m) + ": this format stores no goal"):
        GridMap.from_file(m, start=(0, 0))
    with pytest.raises(ValueError, match=where(m) + ": give either scen= or start=/goal=, not both"):
        GridMap.from_file(m, scen=scen, start=(0, 0))
    for index in (461, 10_000, -1):
        with pytest.raises(
            ValueError, match=where(scen) + f": scenario index {index} out of range: the file has 461 rows"
        ):
            GridMap.from_file(m, scen=scen, index=index)
    other = movingai_dir / "empty-16-16-random-1.scen"
    with pytest.raises(
        ValueError, match=where(other, 2) + ": scenario is for a 16×16 map, but random-32-32-10.map is 32×32"
    ):
        GridMap.from_file(m, scen=other, index=0)
    p = write("short.scen", "version 1\n0\tx.map\t32\t32\t1\t2\n")
    with pytest.raises(ValueError, match=where(p, 2) + ": expected 9 fields, found 6"):
        GridMap.from_file(m, scen=p)
    p = write("text.scen", "version 1\n0\tx.map\t32\t32\ta\tb\tc\td\t1.0\n")
    with pytest.raises(ValueError, match=where(p, 2) + ": non-numeric scenario fields"):
        GridMap.from_file(m, scen=p)
    p = write("noversion.scen", "0\tx.map\t32\t32\t1\t2\t3\t4\t1.0\n")
    with pytest.raises(ValueError, match=where(p, 1) + ": not a MovingAI scenario file"):
        GridMap.from_file(m, scen=p)
    with pytest.raises(ValueError, match=r"missing\.scen: no such scenario file"):
        GridMap.from_file(m, scen=movingai_dir / "missing.scen")
    # a scenario whose start is an obstacle of this map
    blocked = next(zip(*np.nonzero(GridMap.from_file(m, scen=scen).grid), strict=True))
    r, c = (int(v) for v in blocked)
    p = write("blocked.scen", f"version 1\n0\trandom-32-32-10.map\t32\t32\t{c}\t{r}\t31\t31\t1.0\n")
    with pytest.raises(ValueError, match=where(m) + rf": start \({r}, {c}\) is on an obstacle"):
        GridMap.from_file(m, scen=p)


# ---------------------------------------------------------------------------- .npy and .png
def test_npy(tmp_path):
    p = tmp_path / "grid.npy"
    np.save(p, np.array(SMALL_GRID, dtype=np.int32))
    gm = GridMap.from_file(p, start=(0, 0), goal=(2, 3))
    assert gm == GridMap(SMALL_GRID, (0, 0), (2, 3))
    assert gm.name == "grid"
    with pytest.raises(ValueError, match=where(p) + r": this format stores no start; pass start="):
        GridMap.from_file(p, goal=(2, 3))
    with pytest.raises(ValueError, match=where(p) + r": start \(0, 3\) is on an obstacle"):
        GridMap.from_file(p, start=(0, 3), goal=(2, 3))
    with pytest.raises(ValueError, match=where(p) + r": goal \(3, 3\) is off the map"):
        GridMap.from_file(p, start=(0, 0), goal=(3, 3))


@pytest.mark.parametrize(
    ("array", "message"),
    [
        (np.zeros((2, 2, 2)), "grid must be 2-D"),
        (np.array([[0.0, np.inf], [0.0, 0.0]]), "NaN or infinite"),
        (np.array([[0, 1], [0, 0]], dtype=object), "not a readable .npy array"),
        (np.array([["a", "b"], ["c", "d"]]), "grid must hold numbers"),
    ],
)
def test_npy_errors(tmp_path, array, message):
    p = tmp_path / "bad.npy"
    np.save(p, array, allow_pickle=True)
    with pytest.raises(ValueError, match=where(p) + ": .*" + message):
        GridMap.from_file(p, start=(0, 0), goal=(1, 1))


def test_npy_garbage(write):
    p = write("garbage.npy", b"this is not numpy")
    with pytest.raises(ValueError, match=where(p) + ": not a readable .npy array"):
        GridMap.from_file(p, start=(0, 0), goal=(1, 1))


def test_png_written_with_pillow(tmp_path):
    from PIL import Image

    grid = np.array(SMALL_GRID, dtype=np.uint8)
    grey = np.where(grid == 1, 20, 235).astype(np.uint8)
    p = tmp_path / "grey.png"
    Image.fromarray(grey).save(p)
    with Image.open(p) as img:
        assert img.mode == "L"
    assert GridMap.from_file(p, start=(0, 0), goal=(2, 3)) == GridMap(SMALL_GRID, (0, 0), (2, 3))
    rgb = np.stack([np.where(grid == 1, v, 255 - v) for v in (10, 60, 30)], axis=-1).astype(np.uint8)
    p = tmp_path / "colour.png"
    Image.fromarray(rgb).save(p)
    gm = GridMap.from_file(p, start=(0, 0), goal=(2, 3))
    assert gm.grid.tolist() == SMALL_GRID and gm.name == "colour"
    with pytest.raises(ValueError, match=where(p) + r": goal \(0, 3\) is on an obstacle"):
        GridMap.from_file(p, start=(0, 0), goal=(0, 3))
    with pytest.raises(ValueError, match=where(p) + ": this format stores no start"):
        GridMap.from_file(p)


def _png(path: Path, grid: np.ndarray, mode: str) -> Path:
    """``grid`` (1 = obstacle) as a PNG of ``mode``: obstacles 31 % of white, free cells 69 %."""
    from PIL import Image

    dark, light = 0.31, 0.69
    level = np.where(grid == 1, dark, light)
    if mode == "1":
        img = Image.fromarray(grid == 0)
    elif mode == "L":
        img = Image.fromarray(np.round(level * 255).astype(np.uint8))
    elif mode == "I;16":
        img = Image.fromarray(np.round(level * 65535).astype(np.uint16))
    elif mode == "RGB":  # pure red (luminance 30 %) is dark, pure green (59 %) is light
        img = Image.fromarray(np.where(grid[..., None] == 1, [255, 0, 0], [0, 255, 0]).astype(np.uint8))
    elif mode in ("RGBA", "LA"):
        grey = np.round(level * 255).astype(np.uint8)
        alpha = np.full(grid.shape, 255, dtype=np.uint8)
        alpha[grid == 0] = np.where(np.arange(int((grid == 0).sum())) % 2, 255, 0)  # transparent = free
        grey[alpha == 0] = 0  # a transparent black pixel is still free
        chans = [grey, grey, grey, alpha] if mode == "RGBA" else [grey, alpha]
        img = Image.fromarray(np.stack(chans, axis=-1))
    else:  # "P": a two-colour palette
        img = Image.new("P", grid.shape[::-1])
        img.putpalette([79, 79, 79, 176, 176, 176])
        img.putdata((grid == 0).astype(np.uint8).reshape(-1).tolist())
    img.save(path)
    with Image.open(path) as back:
        assert back.mode == mode, back.mode
    return path


@pytest.mark.parametrize("mode", ["1", "L", "I;16", "RGB", "RGBA", "LA", "P"])
def test_png_any_mode_is_thresholded_on_its_own_range(tmp_path, mode):
    grid = np.array(SMALL_GRID, dtype=np.uint8)
    gm = GridMap.from_file(_png(tmp_path / f"map-{mode.replace(';', '')}.png", grid, mode), start=(0, 0), goal=(2, 3))
    assert gm.grid.tolist() == SMALL_GRID  # a 31 %-grey obstacle stays an obstacle, a 69 % cell stays free


def test_png_garbage(write):
    p = write("broken.png", b"\x89PNG\r\n\x1a\nnot really")
    with pytest.raises(ValueError, match=where(p) + ": not a readable image"):
        GridMap.from_file(p, start=(0, 0), goal=(1, 1))


# ---------------------------------------------------------------------------- GridMap.random
def test_random_maps():
    a = GridMap.random(15, 0.3, seed=4)
    assert a == GridMap.random(15, 0.3, seed=4)
    assert a != GridMap.random(15, 0.3, seed=5)
    assert (a.shape, a.start, a.goal) == ((15, 15), (0, 0), (14, 14))
    assert math.isfinite(shortest_path(a)[0])
    assert 0.15 < a.grid.mean() < 0.45
    assert GridMap.random((3, 7), 0.0, seed=0).grid.sum() == 0
    assert GridMap.random((3, 7), 0.2, seed=0).shape == (3, 7)


@given(
    size=st.tuples(st.integers(2, 15), st.integers(2, 15)),
    density=st.floats(0.0, 0.4, allow_nan=False),
    seed=st.integers(0, 2**32 - 1),
)
def test_random_maps_are_solvable_and_reproducible(size, density, seed):
    gm = GridMap.random(size, density, seed)
    assert gm.shape == size
    assert gm.grid[gm.start] == 0 and gm.grid[gm.goal] == 0
    assert math.isfinite(shortest_path(gm)[0])
    assert gm == GridMap.random(size, density, seed)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"size": 1}, "size must be at least 2"),
        ({"size": (5, 1)}, "size must be at least 2"),
        ({"size": 5, "obstacle_density": 1.0}, r"obstacle_density must be in \[0, 1\)"),
        ({"size": 5, "obstacle_density": -0.1}, "obstacle_density must be in"),
        ({"size": 10, "obstacle_density": 0.95, "seed": 0, "max_tries": 5}, "no solvable 10×10 map"),
    ],
)
def test_random_map_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GridMap.random(**kwargs)


# ---------------------------------------------------------------------------- eq. 3 numbering
def test_cell_numbering_matches_eq3_on_a_square_map():
    """Cells 1..h·v, bottom-to-top then left-to-right: x_c = ceil(c/h), y_c = mod(c, h) or h."""
    h = 10
    gm = GridMap(np.zeros((h, h)), (h - 1, 0), (0, h - 1))
    for c in range(1, h * h + 1):
        x, y = gm.cell_coords(c)
        assert x == math.ceil(c / h)
        assert y == (c % h or h)
        assert gm.cell_number(x, y) == c
    # bottom-to-top first: cell 1 is bottom-left, cell h top-left, cell h+1 next column's bottom
    assert gm.cell_coords(1) == (1, 1)
    assert gm.cell_coords(h) == (1, h)
    assert gm.cell_coords(h + 1) == (2, 1)
    assert gm.cell_coords(h * h) == (h, h)
    # paper (x, y) <-> (row, col) with row 0 at the top
    assert gm.xy_to_cell(1, 1) == (h - 1, 0) == gm.start
    assert gm.xy_to_cell(h, h) == (0, h - 1) == gm.goal
    for r in range(h):
        for col in range(h):
            assert gm.xy_to_cell(*gm.cell_to_xy((r, col))) == (r, col)
    # the number of the env's start (bottom-left) is 1 and of the goal (top-right) h·v
    assert gm.cell_number(*gm.cell_to_xy(gm.start)) == 1
    assert gm.cell_number(*gm.cell_to_xy(gm.goal)) == h * h


def test_cell_numbering_is_a_bijection_on_a_rectangular_map():
    gm = GridMap(np.zeros((3, 5)), (2, 0), (0, 4))  # 3 rows, 5 columns
    numbers = [gm.cell_number(x, y) for x in range(1, 6) for y in range(1, 4)]
    assert numbers == list(range(1, 16))  # bottom-to-top within a column, then the next column
    assert [gm.cell_coords(n) for n in (1, 3, 4, 15)] == [(1, 1), (1, 3), (2, 1), (5, 3)]


@pytest.mark.parametrize(("x", "y"), [(0, 1), (1, 0), (6, 1), (1, 4)])
def test_cell_number_out_of_range(x, y):
    gm = GridMap(np.zeros((3, 5)), (2, 0), (0, 4))
    with pytest.raises(ValueError, match="off the map"):
        gm.cell_number(x, y)


@pytest.mark.parametrize("number", [0, 16, -3])
def test_cell_coords_out_of_range(number):
    gm = GridMap(np.zeros((3, 5)), (2, 0), (0, 4))
    with pytest.raises(ValueError, match=r"outside \[1, 15\]"):
        gm.cell_coords(number)


# ---------------------------------------------------------------------------- built-in maps
# Pinned optimal lengths (8-connected, no corner cutting): a changed map must change these on purpose.
BUILTIN_OPTIMAL = {"S10": 13.899494936611667, "S20": 35.071067811865476, "S30": 52.14213562373095}


def test_builtin_map_names():
    from importlib.resources import files

    from sb3_iql.grid.maps import BUILTIN_MAP_NAMES, builtin_map_name

    assert builtin_map_names() == ["S10", "S20", "S30"]
    shipped = sorted(Path(str(e)).stem for e in files("sb3_iql.maps_data").iterdir() if str(e).endswith(".txt"))
    assert shipped == sorted(BUILTIN_MAP_NAMES)  # the one list of names is the list of the shipped files
    assert (builtin_map_name("s20"), builtin_map_name("S40"), builtin_map_name(None)) == ("S20", None, None)
    with pytest.raises(ValueError, match="no built-in map 'S40'; available: S10, S20, S30"):
        builtin_map_path("S40")


@pytest.mark.parametrize(("name", "optimal"), BUILTIN_OPTIMAL.items())
def test_builtin_maps(name, optimal):
    gm = load_builtin_map(name)
    n = int(name[1:])
    assert gm.shape == (n, n)
    assert gm.name == name
    assert (gm.start, gm.goal) == ((n - 1, 0), (0, n - 1))  # bottom-left to top-right
    length, cells = shortest_path(gm)
    assert length == pytest.approx(optimal, abs=1e-9)
    assert cells[0] == gm.start and cells[-1] == gm.goal
    assert GridMap.from_text(gm.to_text()) == gm


def test_builtin_maps_get_harder():
    """S10 has few obstacles, S20 more, S30 many (counted, not per cell)."""
    counts = [int(load_builtin_map(n).grid.sum()) for n in ("S10", "S20", "S30")]
    assert counts[0] < counts[1] < counts[2]
    assert load_builtin_map("S10").grid.mean() <= 0.15


def greedy_walk(gm: GridMap, max_steps: int = 1000) -> tuple[bool, tuple[int, int]]:
    """Straight-line walker: take the legal move that most reduces the Euclidean distance to the
    goal; stop in a local minimum (no legal move gets closer)."""
    tables = transition_tables(gm)
    s = gm.start_state

    def dist(state: int) -> float:
        r, c = gm.to_cell(state)
        return math.hypot(r - gm.goal[0], c - gm.goal[1])

    for _ in range(max_steps):
        if s == gm.goal_state:
            return True, gm.to_cell(s)
        nxt = min((int(t) for t, b in zip(tables.next_state[s], tables.blocked[s], strict=True) if not b), key=dist)
        if dist(nxt) >= dist(s):
            return False, gm.to_cell(s)
        s = nxt
    return False, gm.to_cell(s)


def test_straight_line_walker_is_trapped_on_s30():
    reached, where_stuck = greedy_walk(load_builtin_map("S30"))
    assert not reached
    assert where_stuck != load_builtin_map("S30").goal
    assert greedy_walk(load_builtin_map("S10"))[0]  # the easy map has no such trap
