"""The thesis's figures for an evaluation or a grid search, as images (``plots``).

Names are the PNG file stems; the same images go into the Rerun recording.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ccs_pose.metrics import AXES, Evaluation, GroupSummary
from ccs_pose.model import CIRCLE_IDS
from ccs_pose.tuning import Axis, CellScore, Selection

from . import plots, thesis_numbers


def eval_series(evaluations: Sequence[Evaluation]) -> list[tuple[str, GroupSummary]]:
    """The bar series: one method → all, each condition, each subset; several → each method on all."""
    if len(evaluations) == 1:
        ev = evaluations[0]
        return [(f"{g.name} (n={g.n_frames})", g) for g in ev.distinct_groups]
    return [(ev.method, ev.overall) for ev in evaluations]


def eval_figures(evaluations: Sequence[Evaluation]) -> dict[str, np.ndarray]:
    series = eval_series(evaluations)
    method = "method " + " vs ".join(ev.method for ev in evaluations)
    figs = {
        "centres_hist": plots.bar_chart(
            f"Detected centres per frame ({method}; thesis Fig. 5.1)", [str(k) for k in range(9)],
            {n: g.centres_share for n, g in series}, xlabel="detected centres", ylabel="share of frames"),
        "circle_rates": plots.bar_chart(
            f"Detection rate per circle ({method}; thesis Fig. 5.3)", [str(c) for c in CIRCLE_IDS],
            {n: [g.circle_rate[c] for c in CIRCLE_IDS] for n, g in series}, xlabel="circle id",
            ylabel="share of frames", ymax=1.0),
    }
    n_min = evaluations[0].min_centres
    errs = {f"{ev.method} method, std": [ev.overall.pose_min.axes[a].std for a in AXES] for ev in evaluations}
    errs.update({f"{ev.method} method, rms": [ev.overall.pose_min.axes[a].rms for a in AXES] for ev in evaluations})
    errs["thesis published, std"] = [thesis_numbers.VALIDATION["std"][a] for a in AXES]
    figs["pose_errors"] = plots.bar_chart(
        f"Pose error, poses from >= {n_min} centres (thesis Tab. 5.1, 5.2)",
        ["x mm", "y mm", "z mm", "roll deg", "pitch deg", "yaw deg"], errs, ylabel="error (mm | deg)",
        fmt=lambda v: f"{v:.2f}", tick_fmt=lambda v: f"{v:.1f}")
    return figs


def grid_matrix(axes: Sequence[Axis], cells: Sequence[CellScore], k: int, fixed: dict | None = None) -> np.ndarray:
    """(len(axis 2), len(axis 1)) shares of ≥ k centres: rows the second axis, columns the first.

    Cells are in ``grid_cells`` order; with more than two axes the others are held at
    ``fixed`` (the chosen cell's values).
    """
    a, b = axes[0], axes[1] if len(axes) > 1 else Axis("", (None,))
    m = np.full((len(b.values), len(a.values)), np.nan)
    for c in cells:
        if fixed and any(c.values[n] != v for n, v in fixed.items() if n not in (a.name, b.name)):
            continue
        i = b.values.index(c.values[b.name]) if b.name else 0
        j = a.values.index(c.values[a.name])
        m[i, j] = c.share_at_least(k)
    return m


def tune_figures(axes: Sequence[Axis], cells: Sequence[CellScore], sel: Selection) -> dict[str, np.ndarray]:
    a = axes[0]
    b = axes[1] if len(axes) > 1 else None
    fixed = sel.cell.values
    figs = {}
    cols = [f"{v:g}" if isinstance(v, float) else str(v) for v in a.values]
    rows = [str(v) for v in b.values] if b else [""]
    mark = (b.values.index(fixed[b.name]) if b else 0, a.values.index(fixed[a.name]))
    n = sel.cell.n_frames
    for k, fig in ((4, "4.22"), (6, "4.23")):
        m = grid_matrix(axes, cells, k, fixed)
        passing = grid_matrix(axes, cells, 4, fixed) >= sel.min_share4 - 1e-9
        figs[f"heatmap_ge{k}"] = plots.heat_map(
            f"Training frames with >= {k} centres, % (n={n}; thesis Fig. {fig})", m, rows, cols,
            subtitle=f"white outline: >= 4 share >= {100 * sel.min_share4:.0f}% (eligible); red frame: chosen",
            row_title=b.name if b else "",
            col_title=a.name, outline=passing.tolist(), mark=mark)
    m6 = grid_matrix(axes, cells, 6, fixed)
    series = {f"{b.name} {r}" if b else "all": m6[i] for i, r in enumerate(rows)}
    figs["curves_ge6"] = plots.line_chart(
        f"Training frames with >= 6 centres (n={n}; thesis Fig. 4.23)", list(range(len(a.values))), series,
        xlabel=a.name, ylabel="share of frames", x_fmt=lambda i: cols[int(i)])
    return figs
