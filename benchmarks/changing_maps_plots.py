"""The figures of ``benchmarks/changing_maps.py``: recovery CDFs, recovery curves and the schedules."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.changing.schedules import SCHEDULES, named_schedule
from sb3_iql.grid.astar import shortest_path
from sb3_iql.grid.maps import GridMap

PANELS = [("block-path", 0), ("open-shortcut", 0), ("doors", 0), ("doors", 1), ("doors", 2)]
COLORS = ("tab:red", "tab:orange", "tab:blue", "tab:gray", "tab:green")


def _panels(
    records: list[dict[str, Any]], learners: tuple[str, ...], draw: Any, ylabel: str, xlabel: str, path: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    maps = list(dict.fromkeys(r["map"] for r in records))
    fig, axes = plt.subplots(len(maps), len(PANELS), figsize=(3.6 * len(PANELS), 2.9 * len(maps)), squeeze=False)
    for i, m in enumerate(maps):
        recs = [r for r in records if r["map"] == m]
        for j, (sname, k) in enumerate(PANELS):
            ax = axes[i][j]
            for label, color in zip(learners, COLORS, strict=False):
                draw(ax, [r["schedules"][sname][label][k] for r in recs], color, label)
            ax.set_xscale("log")
            ax.set_title(f"{m}: " + (sname if sname != "doors" else f"doors, change {k + 1}"), fontsize=9)
            if j == 0:
                ax.set_ylabel(ylabel, fontsize=8)
            if i == len(maps) - 1:
                ax.set_xlabel(xlabel, fontsize=8)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(learners), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)


def figure(records: list[dict[str, Any]], learners: tuple[str, ...], path: Path) -> None:
    """Two recovery figures: ``path`` (the share of seeds back on the new optimum, for good, by each
    env step since the change; dotted: 20 % of retraining's median) and ``*_lengths.png`` (each
    training episode's path cost over the new optimum, median and 10–90 % band over seeds, by
    episode since the change)."""

    def recovered(ax: Any, runs: list[dict[str, Any]], color: str, label: str) -> None:
        steps = np.sort([r["steps"] if r["steps"] is not None else np.inf for r in runs])
        x = np.maximum(steps[np.isfinite(steps)], 1)
        if len(x):
            share = np.arange(1, len(x) + 1) / len(steps)
            ax.step(np.r_[x[0], x], np.r_[0.0, share], where="post", color=color, lw=1.3, label=label)
        else:
            ax.plot([], [], color=color, label=label)
        if label == "IQL scratch" and len(x) == len(steps):  # the target: 20 % of retraining's median
            ax.axvline(max(1.0, 0.2 * float(np.median(steps))), color="k", ls=":", lw=0.9)
        ax.set_ylim(-0.03, 1.03)

    def lengths(ax: Any, runs: list[dict[str, Any]], color: str, label: str) -> None:
        curves = [np.asarray(r["lengths"], dtype=float) for r in runs if len(r["lengths"])]
        n = max(len(c) for c in curves)
        mat = np.array([np.pad(c, (0, n - len(c)), mode="edge") for c in curves])
        x = np.arange(1, n + 1)
        ax.plot(x, np.median(mat, axis=0), color=color, lw=1.1, label=label)
        lo, hi = np.percentile(mat, [10, 90], axis=0)
        ax.fill_between(x, lo, hi, color=color, alpha=0.12, lw=0)
        ax.set_yscale("log")

    _panels(records, learners, recovered, "share of seeds recovered", "env steps since the change", path)
    steps = "episodes since the change"
    _panels(records, learners, lengths, "episode cost / new optimum", steps, _sibling(path, "_lengths"))


def _sibling(path: Path, suffix: str) -> Path:
    return path.with_name(path.stem + suffix + path.suffix)


def schedules_figure(maps: dict[str, GridMap], path: Path) -> None:
    """Each map and schedule: the changed cells and A*'s optimal path on every version."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(maps), len(SCHEDULES), figsize=(4.2 * len(SCHEDULES), 4.3 * len(maps)), squeeze=False)
    styles = ("tab:blue", "tab:red", "tab:green", "tab:orange")
    for i, (m, gm) in enumerate(maps.items()):
        for j, sname in enumerate(SCHEDULES):
            ax, sched = axes[i][j], named_schedule(gm, sname)
            ax.imshow(gm.grid, cmap="Greys", vmin=0, vmax=1.6, interpolation="nearest")
            for k, change in enumerate(sched.changes):
                size = (5 - 1.2 * k) if gm.shape[0] < 64 else 1.5
                for cells, marker in ((change.block, "s"), (change.free, "o")):
                    if cells:
                        rc = np.array(cells)
                        face = "none" if marker == "o" else styles[k + 1]
                        ax.plot(rc[:, 1], rc[:, 0], marker, ms=size, color=styles[k + 1], mfc=face)
            for v, version in enumerate(sched.versions[: min(3, sched.n_versions)]):
                cells = np.array(shortest_path(version)[1], dtype=float) + (v - 1) * 0.12
                ax.plot(
                    cells[:, 1],
                    cells[:, 0],
                    "-",
                    lw=1.2,
                    color=styles[v],
                    label=f"v{v}: {sched.optimal_lengths[v]:.2f}",
                )
            ax.set_title(f"{m}: {sname}", fontsize=10)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("changed cells (squares: blocked, circles: freed; colour = change 1, 2, 3) and A*'s path per version")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
