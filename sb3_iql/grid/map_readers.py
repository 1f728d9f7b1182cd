"""Readers of the map and scenario files :meth:`~sb3_iql.grid.maps.GridMap.from_file` takes (MovingAI ``.map`` and
``.scen``, ``.png``, UTF-8 text): each returns plain arrays or dicts, and every problem is one ``ValueError`` naming
the file and, where there is one, the line."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.grid.moves import Cell

PathLike = str | os.PathLike[str]
MOVINGAI_PASSABLE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")


def read_text(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None


def read_movingai_map(p: Path) -> np.ndarray:
    lines = read_text(p).replace("\r\n", "\n").replace("\r", "\n").split("\n")
    while lines and not lines[-1].strip():  # the final newline is not an empty map row
        lines.pop()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip().lower() != "map":
        line = lines[i].strip()
        if line:
            key, _, value = line.partition(" ")
            header[key.lower()] = value.strip()
        i += 1
        if i > 10:
            break
    if i >= len(lines) or lines[i].strip().lower() != "map":
        raise ValueError(f"{p}: not a MovingAI map: no 'map' line after the header")
    try:
        height, width = int(header["height"]), int(header["width"])
    except KeyError as exc:
        raise ValueError(f"{p}: MovingAI header lacks {exc.args[0]!r}") from None
    except ValueError:
        raise ValueError(f"{p}: MovingAI header height/width are not integers: {header}") from None
    for field, size in (("height", height), ("width", width)):
        if size < 1:
            raise ValueError(f"{p}: MovingAI header {field!r} must be a positive integer, got {header[field]}")
    rows = lines[i + 1 : i + 1 + height]
    if len(rows) < height:
        raise ValueError(f"{p}: header says height {height} but the file has {len(rows)} map rows")
    short = next((r for r, row in enumerate(rows) if len(row) != width), None)
    if short is not None:  # before the grid is allocated: the header's width may be anything
        n = len(rows[short])
        raise ValueError(f"{p}, line {i + 2 + short}: row has {n} characters, header says width {width}")
    grid = np.zeros((height, width), dtype=np.uint8)
    for r, row in enumerate(rows):
        lineno = i + 2 + r
        for c, ch in enumerate(row):
            if ch in MOVINGAI_BLOCKED:
                grid[r, c] = 1
            elif ch not in MOVINGAI_PASSABLE:
                raise ValueError(
                    f"{p}, line {lineno}, column {c + 1}: unknown MovingAI terrain {ch!r} "
                    "(passable '.GS', blocked '@OTW')"
                )
    if any(ln.strip() for ln in lines[i + 1 + height :]):
        raise ValueError(f"{p}, line {i + 2 + height}: more map rows than the header's height {height}")
    return grid


def read_movingai_grid(path: PathLike) -> np.ndarray:
    """The 0/1 obstacle array of a MovingAI ``.map`` file (no start or goal needed): one-line
    ``ValueError`` naming the file and line for a malformed one."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such map file")
    return read_movingai_map(p)


def read_scenarios(path: PathLike) -> list[dict[str, Any]]:
    """All rows of a MovingAI ``.scen`` file as dicts (``map``, ``width``, ``height``, ``start``,
    ``goal`` as ``(row, col)``, ``optimal_length``, ``line``)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such scenario file")
    lines = read_text(p).replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if not lines or not lines[0].strip().lower().startswith("version"):
        raise ValueError(f"{p}, line 1: not a MovingAI scenario file (expected 'version 1')")
    out = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split("\t") if "\t" in line else line.split()
        if len(fields) != 9:
            raise ValueError(f"{p}, line {lineno}: expected 9 fields, found {len(fields)}")
        try:
            width, height, sx, sy, gx, gy = (int(f) for f in fields[2:8])
            optimal = float(fields[8])
        except ValueError:
            raise ValueError(f"{p}, line {lineno}: non-numeric scenario fields {fields[2:]}") from None
        out.append(
            {
                "map": fields[1],
                "width": width,
                "height": height,
                "start": (sy, sx),
                "goal": (gy, gx),
                "optimal_length": optimal,
                "line": lineno,
            }
        )
    return out


def read_scen_row(scen: Path, index: int, map_name: str, shape: tuple[int, ...]) -> tuple[Cell, Cell]:
    rows = read_scenarios(scen)
    if not 0 <= index < len(rows):
        raise ValueError(f"{scen}: scenario index {index} out of range: the file has {len(rows)} rows (0-based)")
    row = rows[index]
    if (row["height"], row["width"]) != tuple(shape):
        raise ValueError(
            f"{scen}, line {row['line']}: scenario is for a {row['width']}×{row['height']} map, "
            f"but {map_name} is {shape[1]}×{shape[0]}"
        )
    return row["start"], row["goal"]


#: the white level of Pillow's integer image modes (PNG stores at most 16 bits per sample)
PNG_WHITE = {"1": 1, "I": 65535, "I;16": 65535, "I;16B": 65535, "I;16L": 65535, "I;16N": 65535}


def read_png(p: Path) -> np.ndarray:
    """Obstacles of an image: pixels darker than half its mode's white level.

    Modes ``1``, ``L``, ``I;16`` (16-bit grey), ``I``, ``RGB``, ``RGBA``, ``LA``, ``P`` (palette,
    with or without transparency): colour is luminance, transparent pixels count as white (free)."""
    from PIL import Image  # Pillow, a core dependency; imported here: only .png maps need it

    try:
        with Image.open(p) as img:
            img.load()
            if img.mode in PNG_WHITE:
                value = np.asarray(img).astype(np.int64)
                white = PNG_WHITE[img.mode]
            else:
                if img.mode in ("RGBA", "LA", "PA", "La", "RGBa") or "transparency" in img.info:
                    rgba = img.convert("RGBA")
                    img = Image.alpha_composite(Image.new("RGBA", rgba.size, (255, 255, 255, 255)), rgba)
                value = np.asarray(img.convert("L")).astype(np.int64)
                white = 255
    except (OSError, ValueError) as exc:
        raise ValueError(f"{p}: not a readable image: {exc}") from None
    if value.ndim != 2:
        raise ValueError(f"{p}: image mode {img.mode} gives shape {value.shape}, expected rows × columns")
    return (2 * value < white).astype(np.uint8)
