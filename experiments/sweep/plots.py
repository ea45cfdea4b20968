"""The sweep's plots, chosen from its axes (:func:`plot_sweep`): a metric against one axis, a
heatmap over two, a row of heatmaps over three; ``docs/sweeps.md``."""

from __future__ import annotations

import csv
import json
import math
import os
import pathlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import yaml


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _label(v: Any) -> str:
    if isinstance(v, list) and len(v) == 1:
        v = v[0]
    return f"{v:g}" if isinstance(v, float) else str(v)


def plot_sweep(
    out: str | os.PathLike[str], sweep: Mapping[str, Any] | None = None
) -> list[pathlib.Path]:
    """Plots of ``results.csv`` chosen from the axes, one figure per metric
    (``plot-<metric>.png``): one axis (besides a ``seed`` axis): the metric against it, the mean
    over seeds with a band (min to max), or for a categorical axis (``algo``) every trial a dot
    and the mean with a min-max bar; two: a heatmap of the mean; three: a row of heatmaps, one
    per value of the third. More axes: no plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = pathlib.Path(out)
    if sweep is None:
        sweep = yaml.safe_load((out / "sweep.yml").read_text())["sweep"]
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    axes = [a for a in sweep["axes"] if a["field"] != "seed" and not a["field"].endswith(".seed")]
    if not rows or not 1 <= len(axes) <= 3:
        return []
    not_metrics = {"trial", "status", "attempts", "wall_time_s", "error"}
    metric_cols = [c for c in rows[0] if c not in not_metrics]
    metric_cols = [c for c in metric_cols if c not in {a["name"] for a in sweep["axes"]}]
    labels = [[_label(v) for v in a["values"]] for a in axes]

    def value(row: dict, col: str) -> float:
        try:
            return float(row[col]) if row["status"] == "ok" else math.nan
        except (TypeError, ValueError):
            return math.nan

    def key(row: dict, axis: dict) -> str:
        raw = row[axis["name"]]
        try:
            v = json.loads(raw)
        except (json.JSONDecodeError, TypeError):
            v = raw
        return _label(v)

    written = []
    for col in metric_cols:
        if col.endswith("_per_joint"):
            continue
        cells: dict[tuple[str, ...], list[float]] = {}
        for row in rows:
            cells.setdefault(tuple(key(row, a) for a in axes), []).append(value(row, col))
        safe = col.replace("/", "_").replace(":", "-")
        if len(axes) == 1:
            fig, ax = plt.subplots(figsize=(5.5, 3.6))
            xs = labels[0]
            vals = [cells.get((x,), [math.nan]) for x in xs]
            mean = np.array([np.nanmean(v) if np.isfinite(v).any() else np.nan for v in vals])
            lo = np.array([np.nanmin(v) if np.isfinite(v).any() else np.nan for v in vals])
            hi = np.array([np.nanmax(v) if np.isfinite(v).any() else np.nan for v in vals])
            pos = (
                np.array(axes[0]["values"], float)
                if _numeric(axes[0]["values"])
                else np.arange(len(xs))
            )
            if _numeric(axes[0]["values"]):
                ax.plot(pos, mean, "o-")
                ax.fill_between(pos, lo, hi, alpha=0.25, label="min-max over seeds")
            else:  # categories: no line between them; every trial a dot, the mean a bar
                for p, v in zip(pos, vals):
                    ax.plot(np.full(len(v), p), v, "o", color="C0", alpha=0.5, ms=5)
                ax.plot([], [], "o", color="C0", alpha=0.5, label="a trial (seed)")
                ax.errorbar(
                    pos,
                    mean,
                    yerr=[mean - lo, hi - mean],
                    fmt="_",
                    ms=24,
                    mew=2,
                    color="C1",
                    capsize=5,
                    label="mean, min-max over seeds",
                )
                ax.set_xticks(pos, xs)
                ax.set_xlim(pos[0] - 0.5, pos[-1] + 0.5)
            ax.set_xlabel(axes[0]["name"])
            ax.set_ylabel(col)
            ax.legend(fontsize=8)
        else:
            panels = labels[2] if len(axes) == 3 else [None]
            fig, axs = plt.subplots(
                1, len(panels), figsize=(3.2 * len(panels) + 1.5, 3.4), squeeze=False
            )
            allv = [v for vs in cells.values() for v in vs if math.isfinite(v)]
            vmin, vmax = (min(allv), max(allv)) if allv else (0.0, 1.0)
            log = bool(allv) and vmin > 0 and vmax / vmin > 100
            norm = matplotlib.colors.LogNorm(vmin, vmax) if log else None
            im = None
            for p, panel in enumerate(panels):
                ax = axs[0, p]
                grid = np.full((len(labels[0]), len(labels[1])), np.nan)
                for i, a in enumerate(labels[0]):
                    for j, b in enumerate(labels[1]):
                        k = (a, b) if panel is None else (a, b, panel)
                        v = np.array(cells.get(k, [math.nan]))
                        grid[i, j] = np.nanmean(v) if np.isfinite(v).any() else np.nan
                kw = {"norm": norm} if log else {"vmin": vmin, "vmax": vmax}
                im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", **kw)
                for i in range(grid.shape[0]):
                    for j in range(grid.shape[1]):
                        text = "-" if not np.isfinite(grid[i, j]) else f"{grid[i, j]:.2g}"
                        ax.text(j, i, text, ha="center", va="center", fontsize=7, color="w")
                ax.set_xticks(range(len(labels[1])), labels[1], fontsize=7)
                ax.set_yticks(range(len(labels[0])), labels[0], fontsize=7)
                ax.set_xlabel(axes[1]["name"])
                if p == 0:
                    ax.set_ylabel(axes[0]["name"])
                if panel is not None:
                    ax.set_title(f"{axes[2]['name']} = {panel}", fontsize=8)
            fig.colorbar(im, ax=axs[0, :].tolist(), label=col)
        fig.suptitle(f"sweep {sweep['name']}: {col}", fontsize=9)
        path = out / f"plot-{safe}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(path)
    return written
