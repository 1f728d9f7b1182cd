"""Figures of a ``sb3-iql compare`` results folder (matplotlib, Agg backend, imported lazily).

* ``paths.png``: each map with every algorithm's greedy path (seed 0) over the obstacles;
* ``curves.png``: path length per training episode (−return of the unshaped grid cost), mean and
  10–90 % band over seeds, as the paper's Figs. 12–13; a learner stopped at convergence keeps its
  converged value afterwards;
* ``d_bars.png``: d (mean ± 95 % CI over converged seeds) per algorithm and map.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sb3_iql.experiments import DEEP, MAPS, Store, curves_of, summarize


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
    for r in sorted(records, key=lambda r: (MAPS.index(r["map"]), r["key"])):
        out.setdefault(r["map"], {}).setdefault(r["label"], []).append(r)
    return out


def _labels(records: list[dict[str, Any]]) -> list[str]:
    """Labels in the summary's order (variants, baselines, deep), so colours agree across figures."""
    return list(dict.fromkeys(r["label"] for r in summarize(records)))


def _colors(labels: list[str]) -> dict[str, Any]:
    plt = _plt()
    cmap = plt.get_cmap("tab10" if len(labels) <= 10 else "tab20")
    return {label: cmap(i % cmap.N) for i, label in enumerate(labels)}


def plot_paths(records: list[dict[str, Any]], path: Path) -> Path:
    from sb3_iql.envs import GridEnv

    plt = _plt()
    groups = _by_map(records)
    colors = _colors(_labels(records))
    fig, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 6.4), squeeze=False)
    for ax, (m, by_label) in zip(axes[0], groups.items(), strict=True):
        gm = GridEnv(m).grid_map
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
        ax.set_title(
            f"{m}: greedy paths (seed {by_label[next(iter(by_label))][0]['seed']}), A* = {gm_opt(m):.2f}", fontsize=10
        )
        ax.set_xticks([])
        ax.set_yticks([])
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=2, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def gm_opt(m: str) -> float:
    from sb3_iql.envs import GridEnv

    return float(GridEnv(m).optimal_length)


def _curve(out: Path, rec: dict[str, Any]) -> np.ndarray:
    c = curves_of(out, rec["key"])
    if "path_lengths" in c:
        return np.asarray(c["path_lengths"], dtype=float)
    return -np.asarray(c.get("returns", []), dtype=float)


def plot_curves(records: list[dict[str, Any]], out: Path, path: Path) -> Path:
    plt = _plt()
    groups = _by_map(records)
    labels = _labels(records)
    colors = _colors(labels)
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 5.0), squeeze=False)
    for ax, (m, by_label) in zip(axes[0], groups.items(), strict=True):
        for label in [lb for lb in labels if lb in by_label]:
            rs = by_label[label]
            curves = [c for c in (_curve(out, r) for r in rs) if len(c)]
            if not curves:
                continue
            n = max(len(c) for c in curves)
            mat = np.array([np.pad(c, (0, n - len(c)), mode="edge") for c in curves])
            x = np.arange(1, n + 1)
            ax.plot(x, mat.mean(axis=0), color=colors[label], lw=1.4, label=f"{label} ({len(curves)})")
            lo, hi = np.percentile(mat, [10, 90], axis=0)
            ax.fill_between(x, lo, hi, color=colors[label], alpha=0.15, lw=0)
        ax.axhline(gm_opt(m), color="k", ls=":", lw=1, label="A* optimum")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("episode")
        ax.set_ylabel("path length (−return)")
        ax.set_title(f"{m}: path length per episode, mean and 10–90 % band")
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, fontsize=8, loc="lower center", ncol=min(5, len(names)), frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.035 * (len(names) // 5), 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_all(results: str | Path, out: str | Path) -> list[Path]:
    """Write ``paths.png``, ``curves.png`` and ``d_bars.png`` of ``results`` into ``out``."""
    results, out = Path(results), Path(out)
    if not (results / "cells.jsonl").exists():
        raise ValueError(f"no cells.jsonl in {results}: run `sb3-iql compare --out {results}` first")
    records = list(Store(results).records.values())
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_paths(records, out / "paths.png"),
        plot_curves(records, results, out / "curves.png"),
        plot_d_bars(records, out / "d_bars.png"),
    ]
