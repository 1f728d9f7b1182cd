"""Figures of a ``sb3-iql compare`` results folder (matplotlib, Agg backend, imported lazily).

* ``paths.png``: each map with every algorithm's greedy path (seed 0) over the obstacles (on a map
  that changes: its final version);
* ``curves.png``: path length per training episode (−return of the unshaped grid cost), mean and
  10–90 % band over seeds, as the paper's Figs. 12–13; a learner stopped at convergence keeps its
  converged value afterwards; on a map that changes (``S30:block-path``) a line marks each change
  and the optimum is drawn per map version, so the recovery shows;
* ``d_bars.png``: d (mean ± 95 % CI over converged seeds) per algorithm and map.

Plotting only reads the results folder (:class:`~sb3_iql.experiments.store.Store` read-only) and writes each
figure to a temporary file that is renamed into place. A folder whose cells of one algorithm and
map were run with several settings is plotted only after choosing them (``settings=``).
"""

from __future__ import annotations

import io
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.experiments.names import DEEP, PLANNERS, map_group, map_order
from sb3_iql.experiments.reports import check_unpooled, summarize
from sb3_iql.experiments.store import Store, record_id, settings_difference
from sb3_iql.grid.maps import GridMap
from sb3_iql.utils.outputs import atomic_write, check_output_dir


def _plt() -> Any:
    try:
        import matplotlib
    except ImportError:  # the plots extra is not installed
        raise ImportError("the figures need matplotlib: pip install 'sb3-iql[plots]'") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _by_map(records: list[dict[str, Any]]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for r in sorted(records, key=lambda r: (map_order(r["map"]), r["key"])):
        out.setdefault(r["map"], {}).setdefault(r["label"], []).append(r)
    return out


def _labels(records: list[dict[str, Any]]) -> list[str]:
    """Labels in the summary's order (variants, baselines, deep), so colours agree across figures."""
    return list(dict.fromkeys(r["label"] for r in summarize(records)))


def _colors(labels: list[str]) -> dict[str, Any]:
    plt = _plt()
    cmap = plt.get_cmap("tab10" if len(labels) <= 10 else "tab20")
    return {label: cmap(i % cmap.N) for i, label in enumerate(labels)}


#: panels per row of paths.png and curves.png (more maps wrap onto further rows)
PANELS_PER_ROW = 4


def _panels(n: int, width: float, height: float) -> tuple[Any, list[Any]]:
    """A figure of ``n`` panels, at most :data:`PANELS_PER_ROW` a row (unused ones hidden); its axes in order."""
    plt = _plt()
    cols = max(1, min(n, PANELS_PER_ROW))
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    flat = list(axes.flat)
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _save(fig: Any, path: Path, **kwargs: Any) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, **kwargs)
    _plt().close(fig)
    atomic_write(path, buf.getvalue())
    return path


def plot_paths(store: Store, records: list[dict[str, Any]], path: Path) -> Path:
    groups = _by_map(records)
    colors = _colors(_labels(records))
    fig, axes = _panels(len(groups), 5.2, 6.4)
    for ax, (m, by_label) in zip(axes, groups.items(), strict=True):
        first = by_label[next(iter(by_label))][0]
        gm = GridMap.from_text(first["final_map"]) if first.get("final_map") else store.map_of(first)
        ax.imshow(gm.grid, cmap="Greys", vmin=0, vmax=1.4, interpolation="nearest")
        for i, label in enumerate(lb for lb in colors if lb in by_label):
            rs = by_label[label]
            cells = np.array(rs[0].get("path") or [], dtype=float)
            if len(cells) < 2:
                continue
            jitter = (i - len(by_label) / 2) * 0.06  # overlapping paths stay visible
            ok = "" if rs[0].get("greedy_success") else " (fails)"
            ax.plot(cells[:, 1] + jitter, cells[:, 0] + jitter, "-", lw=1.8, color=colors[label], label=label + ok)
        ax.plot(gm.start[1], gm.start[0], "o", ms=9, color="tab:green")
        ax.plot(gm.goal[1], gm.goal[0], "*", ms=13, color="tab:red")
        ax.set_title(f"{m}: greedy paths (seed {first['seed']}), A* = {first['optimal_length']:.2f}", fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=2, frameon=False)
    fig.tight_layout()
    return _save(fig, path, bbox_inches="tight")


def curve(store: Store, rec: dict[str, Any]) -> np.ndarray:
    """A record's path length per episode (deep cells: per finished episode)."""
    c = store.curves(rec)
    if "path_lengths" in c:
        return np.asarray(c["path_lengths"], dtype=float)
    return -np.asarray(c.get("returns", []), dtype=float)


def _on_one_axis(curves: list[np.ndarray], strides: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The episodes (1-based) and each curve's value there: every episode when no curve was decimated,
    else up to 2,000 log-spaced episodes, each curve taking its last kept episode's value there (a
    decimated run keeps episodes 0, stride, 2·stride, …; a shorter run holds its last value)."""
    n = max((len(c) - 1) * s + 1 for c, s in zip(curves, strides, strict=True))  # the last kept episode
    if all(s == 1 for s in strides):
        x = np.arange(1, n + 1)
        return x, np.array([np.pad(c, (0, n - len(c)), mode="edge") for c in curves])
    x = np.unique(np.geomspace(1, n, 2000).astype(np.int64))
    return x, np.array([c[np.minimum((x - 1) // s, len(c) - 1)] for c, s in zip(curves, strides, strict=True)])


def plot_curves(curves_of: dict[str, np.ndarray], records: list[dict[str, Any]], path: Path) -> Path:
    """:param curves_of: record id → :func:`curve`."""
    groups = _by_map(records)
    labels = _labels(records)
    colors = _colors(labels)
    fig, axes = _panels(len(groups), 5.5, 5.0)
    for ax, (m, by_label) in zip(axes, groups.items(), strict=True):
        for label in [lb for lb in labels if lb in by_label]:
            rs = by_label[label]
            curves = [c for c in (curves_of[record_id(r)] for r in rs) if len(c)]
            if not curves:
                continue
            strides = [int(r.get("curve_stride") or 1) for r in rs if len(curves_of[record_id(r)])]
            x, mat = _on_one_axis(curves, strides)
            ax.plot(x, mat.mean(axis=0), color=colors[label], lw=1.4, label=f"{label} ({len(curves)})")
            lo, hi = np.percentile(mat, [10, 90], axis=0)
            ax.fill_between(x, lo, hi, color=colors[label], alpha=0.15, lw=0)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("episode")
        ax.set_ylabel("path length (−return)")
        ax.set_title(f"{m}: path length per episode, mean and 10–90 % band")
        first = by_label[next(iter(by_label))][0]
        if first.get("recoveries"):  # a map that changes: the changes, and the optimum of every version
            _changes(ax, first)
        else:
            ax.axhline(first["optimal_length"], color="k", ls=":", lw=1, label="A* optimum")
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, fontsize=8, loc="lower center", ncol=min(5, len(names)), frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.035 * (len(names) // 5), 1, 1))
    return _save(fig, path)


def _changes(ax: Any, rec: dict[str, Any]) -> None:
    """A changing map's curve panel: a line at each change and the optimum of each version (steps)."""
    from sb3_iql.experiments.cells import Cell

    sched = Cell(rec["map"], rec["algo"]).schedule
    if sched is None:
        return
    changes = rec["recoveries"][: len(sched.optimal_lengths) - 1]  # an edited record may list more than happen
    starts = [1, *(int(c["episode"]) + 1 for c in changes)]
    ends = [*starts[1:], ax.get_xlim()[1]]
    for k, (lo, hi) in enumerate(zip(starts, ends, strict=True)):
        ax.hlines(sched.optimal_lengths[k], lo, hi, color="k", ls=":", lw=1, label="A* optimum" if k == 0 else None)
    for x in starts[1:]:
        ax.axvline(x, color="tab:purple", lw=0.8, alpha=0.6)
    ax.set_xscale("linear")  # the recoveries happen late in training: a log axis would squeeze them
    ax.set_title(f"{rec['map']}: path length per episode (changes: purple lines)", fontsize=10)


def plot_d_bars(records: list[dict[str, Any]], path: Path) -> Path:
    plt = _plt()
    rows = [r for r in summarize(records) if r["algo"] not in DEEP]
    maps = list(dict.fromkeys(r["map"] for r in rows))
    labels = list(dict.fromkeys(r["label"] for r in rows))
    colors = _colors(_labels(records))
    width = 0.8 / max(1, len(labels))
    fig, ax = plt.subplots(figsize=(max(6.0, 2.2 * len(maps) + 0.4 * len(labels)), 4.2))
    for j, label in enumerate(labels):
        xs, ys, es = [], [], []
        for i, m in enumerate(maps):
            r = next((r for r in rows if r["map"] == m and r["label"] == label), None)
            if r is not None and r["converged"]:
                xs.append(i + (j - (len(labels) - 1) / 2) * width)
                ys.append(r["d"])
                es.append(0.0 if np.isnan(r["d_ci"]) else min(r["d_ci"], r["d"] * 0.999))
        ax.bar(xs, ys, width, yerr=es, color=colors[label], label=label, capsize=2)
    ax.set_xticks(range(len(maps)), maps)
    ax.set_yscale("log")
    ax.set_ylim(bottom=0.5)
    ax.set_ylabel("d (episodes to convergence)")
    ax.set_title("d per algorithm and map: mean ± 95 % CI over converged seeds")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return _save(fig, path)


def _group(rec: dict[str, Any]) -> tuple[str, str, str, str]:
    return rec["map"], rec["algo"], rec["variant"], rec["distance"]


def select_settings(store: Store, settings: str | None = None) -> list[dict[str, Any]]:
    """The records to plot: one settings id per (map, algorithm, variant, distance).

    :param settings: ``None`` (the folder must hold one settings per group), ``"latest"`` (per
        group, the settings of its most recently stored cell) or comma-separated settings ids.
    :raises ValueError: one line naming the file, the group and how its settings differ, a settings id
        the folder does not hold (with the ids it does), or two chosen settings ids of one group (or
        two maps of one name) that a panel would pool.
    """
    records = list(store.records.values())
    groups: dict[tuple[str, str, str, str], dict[str, int]] = {}  # group → settings id → last position
    for i, r in enumerate(records):
        groups.setdefault(_group(r), {})[r.get("settings_id") or "-"] = i
    if settings is None:
        for (m, *_), by in groups.items():
            if len(by) > 1:
                i, j = sorted(by.values())[-2:]
                diff = settings_difference(records[i].get("settings") or {}, records[j].get("settings") or {})
                raise ValueError(
                    f"{store.jsonl}: {records[j]['label']} on {m} has cells of {len(by)} settings ({diff}); "
                    f"choose with --settings latest or --settings ID (ids: {', '.join(by)})"
                )
        return records
    if settings == "latest":
        keep = {(g, max(by, key=by.__getitem__)) for g, by in groups.items()}
    else:
        wanted = list(dict.fromkeys(s.strip() for s in settings.split(",") if s.strip()))
        known = sorted({sid for by in groups.values() for sid in by})
        unknown = [sid for sid in wanted if sid not in known]
        if unknown or not wanted:  # one unknown id among known ones would be dropped without a word
            which = f"unknown id {', '.join(unknown)}" if unknown else "no id given"
            raise ValueError(
                f"--settings {settings}: no cells of these settings in {store.jsonl}: {which} "
                f"(its ids: {', '.join(known)}; or latest)"
            )
        keep = {(g, sid) for g, by in groups.items() for sid in by if sid in wanted}
    chosen = [r for r in records if (_group(r), r.get("settings_id") or "-") in keep]
    check_unpooled(chosen, str(store.jsonl))
    return chosen


def missing_curves_note(store: Store, records: list[dict[str, Any]]) -> str | None:
    """One line naming the first missing curves file of a learner's record (a planner has none), if any:
    those cells are drawn in ``paths.png`` and ``d_bars.png`` but have no line in ``curves.png``."""
    paths = (store.curves_path(record_id(r)) for r in records if r["algo"] not in PLANNERS)
    gone = [p for p in paths if not p.exists()]
    if not gone:
        return None
    more = f" (and {len(gone) - 1} more)" if len(gone) > 1 else ""
    return f"{gone[0]}: no such curves file{more} (deleted?): {len(gone)} cell(s) have no line in curves.png"


def plot_all(results: str | Path, out: str | Path, settings: str | None = None) -> list[Path]:
    """Write ``paths.png``, ``curves.png`` and ``d_bars.png`` of ``results`` into ``out``: one set per map
    group (:func:`~sb3_iql.experiments.names.map_group`: the paper's maps, maps that change, each map file
    with its scenarios), named ``paths_<group>.png`` ... when the folder holds several groups.

    ``results`` is only read. :param settings: see :func:`select_settings`.
    :raises ValueError: one line naming the file: no results, no records, a malformed curves file
        or map file, several settings without a choice, ``out`` not a writable folder. Records that
        are not usable are skipped, with a one-line note on stderr.
    """
    out = check_output_dir(out, "plot --out")
    store = Store(results, readonly=True)
    if store.note():
        print(f"note: {store.note()}", file=sys.stderr)
    records = select_settings(store, settings)
    if not records:
        raise ValueError(f"{store.jsonl} holds no cell records yet: run `sb3-iql compare --out {results}` first")
    curves_of = {record_id(r): curve(store, r) for r in records}  # every file read before any figure is drawn
    note = missing_curves_note(store, records)
    if note:
        print(f"note: {note}", file=sys.stderr)
    for first in {r["map"]: r for r in records}.values():  # and every map
        store.map_of(first)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot create {out}: {exc.strerror or exc}") from None
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in sorted(records, key=lambda r: map_order(r["map"])):
        groups.setdefault(map_group(r["map"]), []).append(r)
    paths = []
    for group, recs in groups.items():
        suffix = "" if len(groups) == 1 else f"_{group}"
        paths += [
            plot_paths(store, recs, out / f"paths{suffix}.png"),
            plot_curves(curves_of, recs, out / f"curves{suffix}.png"),
            plot_d_bars(recs, out / f"d_bars{suffix}.png"),
        ]
    return paths
