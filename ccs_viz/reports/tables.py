"""Plain-text tables of evaluations and grid searches, for the terminal and the Rerun log.

A table is a list of columns (one ``GroupSummary`` each: a method on a set of frames) and a
fixed list of rows; adding a method is adding columns. The thesis's published numbers
(``ccs_viz.reports.thesis_numbers``) stand in two extra columns where the thesis has a value.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ccs_pose.metrics import POSITION_AXES, ROTATION_AXES, Evaluation, GroupSummary
from ccs_pose.model import CIRCLE_IDS

from . import thesis_numbers


@dataclass(frozen=True)
class Column:
    """One column of the table: a group of frames, as one method scored it."""

    title: str
    subtitle: str
    group: GroupSummary


@dataclass(frozen=True)
class Row:
    label: str
    cell: Callable[[GroupSummary], str] | None
    """None for a section heading."""
    key: str = ""
    """Key into the thesis's numbers (``thesis_cell``), '' when the thesis has none."""


def pct(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.1f}%"


def num(x: float | None, digits: int = 2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def columns_of(evaluations: Sequence[Evaluation], groups: Sequence[str] | None = None) -> list[Column]:
    """All / each condition / each subset (or just ``groups``), the methods side by side in each."""
    multi = len(evaluations) > 1
    names: list[str] = []
    for ev in evaluations:
        names += [g.name for g in (ev.groups if groups else ev.distinct_groups)
                  if g.name not in names and (groups is None or g.name in groups)]
    cols = []
    for name in names:
        for ev in evaluations:
            try:
                g = ev.group(name)
            except KeyError:
                continue
            cols.append(Column(name, ev.method if multi else f"n={g.n_frames}", g))
    return cols


def _pose_rows(which: str, axes: Sequence[str], unit: str) -> list[Row]:
    rows = []
    for a in axes:
        for stat in ("mean", "std", "rms"):
            key = f"std_{a}" if stat == "std" and which == "pose_min" else ""
            rows.append(Row(f"  {a if stat == 'mean' else '':<5} {stat} [{unit}]",
                            lambda g, a=a, s=stat, w=which: num(getattr(getattr(g, w).axes[a], s)), key))
    return rows


def eval_rows(min_centres: int, with_truth_circles: bool, failure_codes: Sequence[str]) -> list[Row]:
    rows: list[Row] = [
        Row("frames", lambda g: str(g.n_frames), "n_frames"),
        Row("Detected centres per frame (Fig. 5.1)", None),
        *[Row(f"  {k} centres", lambda g, k=k: pct(g.centres_share[k])) for k in range(9)],
        Row("  >= 4 centres", lambda g: pct(g.share_at_least(4)), "share_ge4"),
        Row("  >= 6 centres", lambda g: pct(g.share_at_least(6)), "share_ge6"),
        Row("  all 8", lambda g: pct(g.share_at_least(8)), "share_all8"),
        Row("Per-circle detection (Fig. 5.3)", None),
        *[Row(f"  circle {c}", lambda g, c=c: pct(g.circle_rate[c])) for c in CIRCLE_IDS],
        Row("  mean", lambda g: pct(g.circle_rate_mean), "circle_rate_mean"),
        Row("  std", lambda g: pct(g.circle_rate_std), "circle_rate_std"),
    ]
    if with_truth_circles:
        rows += [
            Row("Correspondences (vs true projections)", None),
            Row("  circles correct, mean",
                lambda g: pct(sum(g.circle_correct_rate.values()) / len(CIRCLE_IDS)) if g.circle_correct else "-"),
            Row("  frames with a wrong one", lambda g: pct(g.share_wrong)),
        ]
    rows += [
        Row("Outcome", None),
        Row("  frames with a pose", lambda g: pct(g.share_pose)),
        Row("  gross failures / frames", lambda g: pct(g.share_gross_of_frames)),
        Row("  gross failures / poses", lambda g: pct(g.share_gross_of_poses)),
        *[Row(f"  no pose: {code}", lambda g, c=code: str(g.failures.get(c, 0))) for code in failure_codes],
        Row(f"Pose error, poses from >= {min_centres} centres (Tab. 5.1, 5.2)", None),
        Row("  poses", lambda g: str(g.pose_min.n)),
        *_pose_rows("pose_min", POSITION_AXES, "mm"),
        *_pose_rows("pose_min", ROTATION_AXES, "deg"),
        Row("Pose error, all poses", None),
        Row("  poses", lambda g: str(g.pose_all.n)),
        *_pose_rows("pose_all", POSITION_AXES, "mm"),
        *_pose_rows("pose_all", ROTATION_AXES, "deg"),
    ]
    return rows


def thesis_cell(source: dict, key: str) -> str:
    if not key:
        return ""
    if key.startswith("std_"):
        v = source.get("std", {}).get(key[4:])
        return "" if v is None else num(v)
    v = source.get(key)
    if v is None:
        return ""
    return str(v) if key == "n_frames" else pct(v)


def render(columns: Sequence[Column], rows: Sequence[Row], reference: Sequence[tuple[str, dict]] = ()) -> str:
    """Aligned text: a label column, one column per ``Column``, then the reference columns."""
    heads = [(c.title, c.subtitle) for c in columns] + [(t, "published") for t, _ in reference]
    body = []
    for r in rows:
        if r.cell is None:
            body.append((r.label, None))
            continue
        cells = [r.cell(c.group) for c in columns] + [thesis_cell(src, r.key) for _, src in reference]
        body.append((r.label, cells))
    lw = max(len(r.label) for r in rows if r.cell is not None) + 2
    widths = [max(len(h[0]), len(h[1]), *(len(cells[i]) for _, cells in body if cells is not None)) + 2
              for i, h in enumerate(heads)]
    lines = ["".ljust(lw) + "".join(h[0].rjust(w) for h, w in zip(heads, widths)),
             "".ljust(lw) + "".join(h[1].rjust(w) for h, w in zip(heads, widths))]
    for label, cells in body:
        if cells is None:
            lines.append(label)
        else:
            lines.append(label.ljust(lw) + "".join(c.rjust(w) for c, w in zip(cells, widths)))
    return "\n".join(line.rstrip() for line in lines)


def format_evaluation(evaluations: Sequence[Evaluation], *, led_subset: str | None = "LED",
                      show_thesis: bool = True, groups: Sequence[str] | None = None) -> str:
    """The chapter-5 table of one or more methods on the same frames, thesis alongside."""
    ev0 = evaluations[0]
    with_truth = any(g.circle_correct is not None for ev in evaluations for g in ev.groups)
    codes = sorted({c for ev in evaluations for c in ev.overall.failures})
    reference: list[tuple[str, dict]] = []
    if show_thesis:
        reference.append(("thesis", thesis_numbers.VALIDATION))
        if led_subset and any(led_subset in ev.subsets for ev in evaluations):
            reference.append((f"thesis {led_subset}", thesis_numbers.LED))
    text = render(columns_of(evaluations, groups), eval_rows(ev0.min_centres, with_truth, codes), reference)
    notes = ["Errors: predicted - true, robot (TCP) frame; population mean/std/RMS. Gross: > 10 mm or > 5 deg."]
    if show_thesis:
        notes.append("Thesis: real ZED Mini images; position std over 18 positions, orientation over 69 images.")
    for ev in evaluations:
        for name, conds in ev.subset_conditions.items():
            notes.append(f"Subset {name} = conditions {', '.join(conds) or '(none)'}.")
        if ev.unscored:
            notes.append(f"{ev.method}: {len(ev.unscored)} result frame(s) without ground truth were not scored.")
    return text + "\n" + "\n".join(dict.fromkeys(notes))


def format_grid(title: str, values: Sequence[Sequence[float]], row_name: str, row_labels: Sequence[str],
                col_name: str, col_labels: Sequence[str], mark: tuple[int, int] | None = None,
                fmt: Callable[[float], str] = pct) -> str:
    """A rows × columns table of shares (Figure 4.22's layout); ``mark`` starred."""
    cells = [[fmt(v) + ("*" if mark == (i, j) else " ") for j, v in enumerate(row)] for i, row in enumerate(values)]
    w = max(7, *(len(c) for row in cells for c in row), *(len(c) + 1 for c in col_labels)) + 1
    lw = max(len(row_name), *(len(r) for r in row_labels)) + 2
    lines = [title, f"{row_name:<{lw}}" + f"{col_name} ->".rjust(w * len(col_labels)),
             " " * lw + "".join(c.rjust(w - 1) + " " for c in col_labels)]
    for lab, row in zip(row_labels, cells):
        lines.append(f"{lab:<{lw}}" + "".join(c.rjust(w) for c in row))
    return "\n".join(line.rstrip() for line in lines)
