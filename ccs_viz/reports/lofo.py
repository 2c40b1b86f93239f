"""``ccs-viz tune --leave-one-family-out``: each family scored with parameters chosen without it.

``eval --tuned-on`` shows each family beside the others under one fixed parameter set; it
cannot tell whether that set was fitted to a family. Here the grid's selection rule runs
once per family on every other family's frames, and the held-out family is scored with
that fold's choice. The pooled row (every frame scored by its own fold) is the estimate
of how the rule does on a family it has never seen; the in-sample row beside it (every
frame scored by the choice made on all of them) shows how much tuning flatters.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ccs_pose.metrics import FrameScore, score_frame
from ccs_pose.tuning import Axis, Fold, Selection

from .axes import cell, stats

_COLS = (("≥4", "ge4", None), ("≥6", "ge6", None), ("all 8", "ge8", None), ("gross", "gross", None),
         ("pos mm", "pos_rms", lambda v: f"{v:.2f}"), ("axis mm", "axis_mean", lambda v: f"{v:+.2f}"),
         ("rot °", "rot_rms", lambda v: f"{v:.2f}"))


def _scores(results: Sequence[Mapping[str, Any]], names: Sequence[str], idx: Sequence[int],
            truths: Mapping[str, Mapping[str, Any]]) -> list[FrameScore]:
    return [score_frame(results[i], truths[names[i]], names[i]) for i in idx]


def _values(axes: Sequence[Axis], values: Mapping[str, Any]) -> str:
    return ", ".join(f"{a.name}={values[a.name]:g}" if isinstance(values[a.name], float)
                     else f"{a.name}={values[a.name]}" for a in axes)


def fold_rows(axes: Sequence[Axis], results: Sequence[Sequence[Mapping[str, Any]]], names: Sequence[str],
              truths: Mapping[str, Mapping[str, Any]], folds: Sequence[Fold], whole: Selection,
              base_results: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per fold, then 'pooled' (each frame by its fold), 'in-sample' and 'base'."""
    rows, pooled = [], []
    for f in folds:
        s = _scores(results[f.selection.index], names, f.held, truths)
        pooled += s
        rows.append({**stats(s), "held_out": f.family, "n": len(f.held),
                     "chosen": _values(axes, f.selection.cell.values), "same": f.selection.index == whole.index})
    every = range(len(names))
    rows.append({**stats(pooled), "held_out": "pooled", "n": len(pooled), "chosen": "each family by its own fold",
                 "same": None})
    rows.append({**stats(_scores(results[whole.index], names, every, truths)), "held_out": "in-sample",
                 "n": len(names), "chosen": _values(axes, whole.cell.values), "same": None})
    rows.append({**stats(_scores(base_results, names, every, truths)), "held_out": "base", "n": len(names),
                 "chosen": "the parameters the grid starts from (defaults, --params, --set)", "same": None})
    return rows


def lofo_table(axes: Sequence[Axis], rows: Sequence[Mapping[str, Any]], rule: str) -> str:
    """The fold rows as text, chosen values last (they can be long)."""
    grid = " x ".join(f"{a.name}[{len(a.values)}]" for a in axes)
    head = (f"Leave one family out, re-tuned per fold: grid {grid}; rule: {rule}\n"
            "(each family scored with the cell chosen on every other family; pose figures over non-gross poses)")
    lines = [head, "  " + f"{'held out':<12}{'n':>5}" + "".join(f"{h:>9}" for h, _, _ in _COLS)
             + f"{'same':>6}  chosen"]
    for r in rows:
        same = "" if r["same"] is None else ("yes" if r["same"] else "NO")
        lines.append("  " + f"{r['held_out']:<12}{r['n']:>5}" + "".join(f"{cell(k, r[k], f):>9}" for _, k, f in _COLS)
                     + f"{same:>6}  {r['chosen']}")
    lines.append("same = the fold chose the cell chosen on all families; NO marks a family the choice leans on")
    return "\n".join(lines)


def write_lofo_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    keys = ["held_out", "n", "chosen", "same", "ge4", "ge6", "ge8", "gross", "pos_rms", "axis_mean", "rot_rms"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for r in rows:
            w.writerow(["" if r[k] is None else (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]) for k in keys])
    return path
