"""Figures of a sweep: heatmaps of a metric over two parameters, metric-vs-parameter lines.

Only successful cells count. Values of a parameter are sorted (numbers numerically, anything else
as text), so a heatmap of ``decimation.target_faces`` x ``raster.pixel_size_m`` reads like the
thesis's Table 8. Figures are drawn with matplotlib's object API on the Agg canvas (no pyplot,
no display needed) and written atomically.
"""

from __future__ import annotations

import io
import math
import os
import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from eval.sweep import PlotSpec, Sweep, flatten_params

__all__ = ["aggregate", "plot_heatmap", "plot_metric_vs_param", "default_plots",
           "write_sweep_plots"]


def _ok(records: list[dict]) -> list[dict]:
    return [r for r in records if r.get("status") == "ok"]


def _value(record: dict, path: str) -> Any:
    if path in record.get("metrics", {}):
        return record["metrics"][path]
    flat = flatten_params(record["params"])
    if path not in flat:
        raise ValueError(f"no parameter or metric {path!r} in the records "
                         f"(parameters: {', '.join(flat)})")
    return flat[path]


def _sort_key(value: Any):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (0, float(value), "")
    return (1, 0.0, str(value))


def aggregate(records: list[dict], metric: str, by: list[str]) -> dict[tuple, np.ndarray]:
    """Values of ``metric`` grouped by the values of the parameters ``by``.

    Parameters
    ----------
    records : list of dict
        results.jsonl records (failed cells and missing values are left out).
    metric : str
    by : list of str
        Parameter paths.

    Returns
    -------
    dict
        ``{(value of by[0], value of by[1], ...): (n,) float array}``, keys sorted.
    """
    groups: dict[tuple, list[float]] = defaultdict(list)
    for record in _ok(records):
        value = record.get("metrics", {}).get(metric)
        if value is None or not isinstance(value, (int, float)) or not math.isfinite(value):
            continue
        groups[tuple(_value(record, p) for p in by)].append(float(value))
    return {key: np.asarray(groups[key]) for key in
            sorted(groups, key=lambda k: tuple(_sort_key(v) for v in k))}


def _short(path: str) -> str:
    return path.removeprefix("pipeline.").removeprefix("sensor.")


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _save(figure, path: Path) -> Path:
    from eval.atomic import write_bytes_atomic

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    write_bytes_atomic(path, buffer.getvalue())
    return path


def plot_heatmap(records: list[dict], x: str, y: str, metric: str,
                 out: str | os.PathLike, *, title: str = "") -> Path:
    """Mean of ``metric`` for every (``x``, ``y``) pair, annotated, as a PNG.

    Cells with no successful record are left blank. Returns the path written.
    """
    from matplotlib.figure import Figure

    groups = aggregate(records, metric, [x, y])
    xs = sorted({k[0] for k in groups}, key=_sort_key)
    ys = sorted({k[1] for k in groups}, key=_sort_key)
    grid = np.full((len(ys), len(xs)), np.nan)
    for (vx, vy), values in groups.items():
        grid[ys.index(vy), xs.index(vx)] = values.mean()
    figure = Figure(figsize=(1.2 * max(len(xs), 3) + 2.0, 0.8 * max(len(ys), 3) + 1.5))
    axes = figure.add_subplot()
    image = axes.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto",
                        cmap="viridis")
    figure.colorbar(image, ax=axes, label=metric)
    axes.set_xticks(range(len(xs)), [_label(v) for v in xs])
    axes.set_yticks(range(len(ys)), [_label(v) for v in ys])
    axes.set_xlabel(_short(x))
    axes.set_ylabel(_short(y))
    finite = grid[np.isfinite(grid)]
    middle = float(np.mean([finite.min(), finite.max()])) if finite.size else 0.0
    for row in range(len(ys)):
        for col in range(len(xs)):
            if np.isfinite(grid[row, col]):
                axes.text(col, row, f"{grid[row, col]:.3g}", ha="center", va="center",
                          color="black" if grid[row, col] > middle else "white", fontsize=8)
    axes.set_title(title or f"{metric}: mean over the other parameters")
    figure.tight_layout()
    return _save(figure, Path(out))


def plot_metric_vs_param(records: list[dict], x: str, metric: str, out: str | os.PathLike, *,
                         hue: str | None = None, title: str = "") -> Path:
    """Mean of ``metric`` against ``x`` (one line per ``hue`` value), spread as a band.

    The band spans the minimum to the maximum over the other parameters (the seeds), the error
    bars one standard deviation. A non-numeric ``x`` is spaced evenly. Returns the path.
    """
    from matplotlib.figure import Figure

    groups = aggregate(records, metric, [x] + ([hue] if hue else []))
    xs = sorted({k[0] for k in groups}, key=_sort_key)
    numeric = all(_sort_key(v)[0] == 0 for v in xs)
    hues = sorted({k[1] for k in groups}, key=_sort_key) if hue else [None]
    figure = Figure(figsize=(6.4, 4.2))
    axes = figure.add_subplot()
    for value in hues:
        keys = [(vx, value) if hue else (vx,) for vx in xs]
        present = [(vx, groups[k]) for vx, k in zip(xs, keys) if k in groups]
        if not present:
            continue
        pos = np.array([float(vx) if numeric else xs.index(vx) for vx, _ in present])
        mean = np.array([v.mean() for _, v in present])
        low = np.array([v.min() for _, v in present])
        high = np.array([v.max() for _, v in present])
        std = np.array([v.std() for _, v in present])
        label = f"{_short(hue)}={_label(value)}" if hue else None
        line = axes.errorbar(pos, mean, yerr=std, marker="o", capsize=3, label=label)
        axes.fill_between(pos, low, high, alpha=0.2, color=line[0].get_color())
    if not numeric:
        axes.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=30, ha="right")
    counts = sorted({len(v) for v in groups.values()})
    axes.set_xlabel(_short(x))
    axes.set_ylabel(metric)
    spread = f"n = {counts[0]}" if len(counts) == 1 else f"n = {counts[0]}-{counts[-1]}"
    axes.set_title(title or f"{metric} vs {_short(x)} (mean ± std, band min-max, {spread})",
                   fontsize=9)
    if hue:
        axes.legend(fontsize=8)
    axes.grid(alpha=0.3)
    figure.tight_layout()
    return _save(figure, Path(out))


def default_plots(sweep: Sweep) -> list[PlotSpec]:
    """The figures drawn when the sweep file asks for none.

    A heatmap of each metric over the first two varied parameters (but the seed), and a line
    of each metric against each varied parameter with the spread over seeds (and the other
    parameters).
    """
    varying = [p for p in sweep.varying() if p not in ("seed", "pipeline.seed")]
    plots: list[PlotSpec] = []
    for metric in sweep.metrics:
        if len(varying) >= 2:
            plots.append(PlotSpec("heatmap", x=varying[0], y=varying[1], metric=metric))
        plots.extend(PlotSpec("line", x=p, metric=metric) for p in varying[:4])
    return plots


def _file_name(plot: PlotSpec) -> str:
    parts = [plot.kind, plot.metric, _short(plot.x)] + ([_short(plot.y)] if plot.y else []) + \
        ([f"by-{_short(plot.hue)}"] if plot.hue else [])
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", "__".join(parts)) + ".png"


def write_sweep_plots(sweep: Sweep, records: list[dict], out_dir: str | os.PathLike
                      ) -> list[Path]:
    """Draw the sweep's figures (its ``[[plots]]`` or :func:`default_plots`) into ``out_dir``.

    Figures with no successful cell to show are skipped. Returns the paths written.
    """
    out_dir = Path(out_dir)
    written = []
    for plot in sweep.plots or default_plots(sweep):
        if not aggregate(records, plot.metric, [plot.x] + ([plot.y] if plot.y else [])):
            continue
        path = out_dir / _file_name(plot)
        if plot.kind == "heatmap":
            written.append(plot_heatmap(records, plot.x, plot.y, plot.metric, path))
        else:
            written.append(plot_metric_vs_param(records, plot.x, plot.metric, path,
                                                hue=plot.hue))
    return written
