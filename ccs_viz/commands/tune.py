"""``ccs-viz tune DATASET``: the thesis's grid search (section 4.7) on any dataset.

Halves the frames (seeded), scores every grid cell on the training half by the share of
frames with ≥ 4 and ≥ 6 detected centres (Figures 4.22 / 4.23), picks a cell by the
thesis's rule (≥ 93 % on ≥ 4, then the best ≥ 6) and scores it — and the defaults — on
the validation half. Writes the grid as CSV, the heat-maps and curves as PNG, and all
of it to a Rerun recording. With ``--leave-one-family-out`` the grid runs on every frame
and the rule is re-applied once per variation family without it (``reports/lofo.py``).
"""

from __future__ import annotations

import csv
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click

from ccs_pose.batch import load_frames, load_truths, run_all, truth_names, with_detections
from ccs_pose.dataset import DatasetError, list_names
from ccs_pose.params import Params
from ccs_pose.tuning import (
    Axis,
    CellScore,
    Selection,
    grid_cells,
    leave_one_family_out,
    parse_axis,
    run_grid,
    run_grid_results,
    run_loaded,
    score_results,
    select,
    split_names,
)

from ..errors import UserError
from ..options import build_params, params_options

THESIS_GRID = (("gamma", "0.1:1.0:0.1"), ("block_size", "5:21:2"))


def build_axes(gamma: str | None, block_size: str | None, generic: Sequence[str], base: Params) -> list[Axis]:
    """Gamma, block size, then each --axis in the order given; the thesis's grid when none."""
    specs: list[tuple[str, str]] = []
    if gamma:
        specs.append(("gamma", gamma))
    if block_size:
        specs.append(("block-size", block_size))
    for item in generic:
        if "=" not in item:
            raise UserError(f"--axis expects name=start:stop:step or name=v1,v2,..., got {item!r}")
        name, spec = item.split("=", 1)
        specs.append((name, spec))
    if not specs:
        specs = list(THESIS_GRID)
    try:
        axes = [parse_axis(n, s, base) for n, s in specs]
    except ValueError as e:
        raise UserError(str(e)) from None
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise UserError(f"a parameter is given as two axes: {', '.join(names)}")
    return axes


def _label(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def write_csv(path: Path, axes: Sequence[Axis], cells: Sequence[CellScore], sel: Selection) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    eligible = set(sel.eligible)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([a.name for a in axes] + ["n_frames", "n_ge4", "share_ge4", "n_ge6", "share_ge6", "n_all8",
                                             "share_all8", "mean_centres", "n_pose"]
                   + [f"frames_{k}_centres" for k in range(9)] + ["eligible", "chosen"])
        for i, c in enumerate(cells):
            w.writerow([c.values[a.name] for a in axes]
                       + [c.n_frames, c.n_at_least(4), f"{c.share_at_least(4):.4f}", c.n_at_least(6),
                          f"{c.share_at_least(6):.4f}", c.n_at_least(8), f"{c.share_at_least(8):.4f}",
                          f"{c.mean_centres:.3f}", c.n_pose] + list(c.hist) + [int(i in eligible), int(i == sel.index)])


def grid_tables(axes: Sequence[Axis], cells: Sequence[CellScore], sel: Selection) -> str:
    from ..reports.figures import grid_matrix
    from ..reports.tables import format_grid

    a, b = axes[0], (axes[1] if len(axes) > 1 else None)
    fixed = sel.cell.values
    mark = (b.values.index(fixed[b.name]) if b else 0, a.values.index(fixed[a.name]))
    rows = [_label(v) for v in b.values] if b else [""]
    n = sel.cell.n_frames
    out = []
    for k, fig in ((4, "4.22"), (6, "4.23")):
        out.append(format_grid(f"Training frames with >= {k} centres (n={n}; thesis Fig. {fig}); * = chosen",
                               grid_matrix(axes, cells, k, fixed), b.name if b else "", rows, a.name,
                               [_label(v) for v in a.values], mark))
    if len(axes) > 2:
        others = ", ".join(f"{ax.name}={_label(fixed[ax.name])}" for ax in axes[2:])
        out.append(f"(tables show the slice {others}; the CSV has every cell)")
    return "\n\n".join(out)


def thesis_table(axes: Sequence[Axis]) -> str | None:
    """Figure 4.22 for the grid's (gamma, block size) values, when the grid is those two axes."""
    from ..reports import thesis_numbers
    from ..reports.tables import format_grid

    if [a.name for a in axes] != ["gamma", "block_size"]:
        return None
    cols = [g for g in axes[0].values if g in thesis_numbers.GAMMAS]
    rows = [b for b in axes[1].values if b in thesis_numbers.BLOCK_SIZES]
    if not cols or not rows:
        return None
    fig = thesis_numbers.FIG_4_22
    m = [[fig[thesis_numbers.BLOCK_SIZES.index(b)][thesis_numbers.GAMMAS.index(g)] / 100 for g in cols] for b in rows]
    mark = (rows.index(13), cols.index(0.7)) if 13 in rows and 0.7 in cols else None
    return format_grid("Thesis Fig. 4.22 (real images, 123 training frames); * = the thesis's choice", m,
                       "block_size", [str(b) for b in rows], "gamma", [_label(g) for g in cols], mark)


def selection_text(axes: Sequence[Axis], cells: Sequence[CellScore], sel: Selection) -> str:
    c = sel.cell
    vals = ", ".join(f"{a.name}={_label(c.values[a.name])}" for a in axes)
    rule = (f"{len(sel.eligible)} of {len(cells)} cells have >= 4 share >= {100 * sel.min_share4:.0f}%; "
            "chosen: the best >= 6 share among them (ties: higher >= 4, then nearest the thesis defaults)"
            if sel.threshold_met else
            f"no cell reaches >= 4 share {100 * sel.min_share4:.0f}%; chosen: the best >= 4 share")
    return (f"{rule}\nchosen {vals}: >= 4 {100 * c.share_at_least(4):.1f}%, >= 6 {100 * c.share_at_least(6):.1f}%, "
            f"all 8 {100 * c.share_at_least(8):.1f}% of {c.n_frames} training frames")


def validate(dataset: Path, names: list[str], base: Params, chosen: dict[str, Any], quiet: bool) -> str:
    """The chosen cell and the base parameters on the validation frames, chapter-5 table if gt exists."""
    from ccs_pose.metrics import evaluate

    from ..reports.tables import format_evaluation

    loaded = load_frames(dataset, names)
    runs = [("chosen", base.replace(**chosen))]
    if base.replace(**chosen) != base:
        runs.append(("defaults", base))
    results = []
    for label, p in runs:
        with click.progressbar(length=len(loaded), label=f"validation ({label})",
                               file=sys.stderr if not quiet else _Null()) as bar:
            results.append((label, run_all(loaded, p, bar.update)))
    have_truth = set(names) <= set(truth_names(dataset))
    if not have_truth:
        lines = [f"Validation ({len(names)} frames, no ground truth: centres only)"]
        for label, res in results:
            c = score_results({}, res)
            lines.append(f"  {label:<9} >= 4 {100 * c.share_at_least(4):5.1f}%   >= 6 {100 * c.share_at_least(6):5.1f}%"
                         f"   all 8 {100 * c.share_at_least(8):5.1f}%")
        return "\n".join(lines)
    truths = load_truths(dataset, names)
    conds = sorted({str(t.get("condition", "unknown")) for t in truths.values()})
    led = [c for c in conds if c.lower().startswith("led")]
    evs = [evaluate(res, truths, method=label, subsets={"LED": led} if led else None) for label, res in results]
    return (f"Validation: {len(names)} frames (per condition: ccs-viz eval DATASET --names OUT/validation.txt)\n"
            + format_evaluation(evs, groups=("all", "LED")))


class _Null:
    def write(self, *_: object) -> None: ...

    def flush(self) -> None: ...

    def isatty(self) -> bool:
        return False


@click.command("tune")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--gamma", metavar="START:STOP:STEP", help="Gamma axis, e.g. 0.1:1.0:0.1 (or a list 0.5,0.7).")
@click.option("--block-size", metavar="START:STOP:STEP", help="Adaptive-threshold block size axis, e.g. 5:21:2.")
@click.option("--axis", "axes_generic", multiple=True, metavar="NAME=SPEC",
              help="Any Params field as an axis (repeatable), e.g. --axis canny_low=100:300:50.")
@click.option("--split", "split", type=float, default=0.5, show_default=True, help="Training share of the frames.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the training/validation shuffle.")
@click.option("--jobs", type=click.IntRange(1, 64), default=2, show_default=True, help="Worker processes.")
@click.option("--select-min4", type=click.FloatRange(0, 1), default=0.93, show_default=True,
              help="Selection rule: cells with at least this share of >= 4 centres are eligible.")
@params_options
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Folder for tune_grid.csv, the PNGs and tune.rrd.")
@click.option("--detected-only", is_flag=True,
              help="Only frames with detector rectangles (the thesis's 240 images all had them).")
@click.option("--no-validation", is_flag=True, help="Only the grid on the training half.")
@click.option("--leave-one-family-out", "lofo", is_flag=True,
              help="Grid on every frame; per variation family (the truth's 'family'), choose by the rule on the "
                   "other families and score the held-out one with that choice.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def tune(dataset: Path, gamma: str | None, block_size: str | None, axes_generic: tuple[str, ...], split: float,
         seed: int, jobs: int, select_min4: float, method: str | None, params_file: Path | None,
         overrides: tuple[str, ...], out_dir: Path | None, detected_only: bool, no_validation: bool,
         lofo: bool, quiet: bool) -> None:
    """Grid-search parameters on half of DATASET and score the choice on the other half."""
    base = build_params(method, params_file, overrides)
    axes = build_axes(gamma, block_size, axes_generic, base)
    try:
        names = list_names(dataset)
        if detected_only:
            n_all, names = len(names), with_detections(dataset, names)
            click.echo(f"--detected-only: {len(names)} of {n_all} frames have detector rectangles")
        if lofo:
            return tune_by_family(dataset, names, base, axes, jobs, select_min4, out_dir, quiet)
        train, val = split_names(names, split, seed)
    except (DatasetError, ValueError) as e:
        raise UserError(str(e)) from None
    n_cells = len(grid_cells(axes))
    click.echo(f"{dataset}: {len(names)} frames -> {len(train)} training / {len(val)} validation (seed {seed}); "
               f"grid {' x '.join(f'{a.name}[{len(a.values)}]' for a in axes)} = {n_cells} cells; {jobs} job(s)")
    t0 = time.perf_counter()
    with click.progressbar(length=n_cells, label="grid", file=sys.stderr if not quiet else _Null(),
                           show_eta=True) as bar:
        try:
            cells = run_grid(dataset, train, base, axes, jobs, bar.update)
        except DatasetError as e:
            raise UserError(str(e)) from None
    wall = time.perf_counter() - t0
    sel = select(cells, select_min4, Params().to_dict())
    tables = grid_tables(axes, cells, sel)
    click.echo(tables)
    ref = thesis_table(axes)
    if ref:
        click.echo("\n" + ref)
    text = selection_text(axes, cells, sel)
    click.echo("\n" + text)
    click.echo(f"grid: {n_cells} cells x {len(train)} frames = {n_cells * len(train)} pipeline runs in {wall:.1f} s "
               f"({1e3 * wall / max(1, n_cells * len(train)):.2f} ms per run, {jobs} job(s))")
    report = "\n\n".join(filter(None, [tables, ref, text]))
    if not no_validation:
        v = validate(dataset, val, base, sel.cell.values, quiet)
        click.echo("\n" + v)
        report += "\n\n" + v
    if out_dir is not None:
        for p in write_outputs(out_dir, axes, cells, sel, report, train, val):
            click.echo(f"wrote {p}")


def family_of_each(dataset: Path, names: Sequence[str]) -> tuple[dict[str, Any], list[str]]:
    """The truths and each frame's family; a frame without either is a user error, named."""
    truths = load_truths(dataset, names)
    missing = [n for n in names if n not in truths]
    if missing:
        raise UserError(f"--leave-one-family-out needs ground truth for every frame; {len(missing)} have none "
                        f"(first: {missing[0]})")
    no_family = [n for n in names if truths[n].get("family") is None]
    if no_family:
        raise UserError(f"--leave-one-family-out needs each truth's 'family' (ccs-viz simulate --family ...); "
                        f"{len(no_family)} frames have none (first: {no_family[0]})")
    return truths, [str(truths[n]["family"]) for n in names]


def tune_by_family(dataset: Path, names: list[str], base: Params, axes: Sequence[Axis], jobs: int,
                   select_min4: float, out_dir: Path | None, quiet: bool) -> None:
    """The grid once on every frame, then the selection rule once per family held out."""
    from ..reports.lofo import fold_rows, lofo_table, write_lofo_csv

    truths, families = family_of_each(dataset, names)
    cells_values = grid_cells(axes)
    n_cells = len(cells_values)
    click.echo(f"{dataset}: {len(names)} frames in {len(set(families))} families; grid "
               f"{' x '.join(f'{a.name}[{len(a.values)}]' for a in axes)} = {n_cells} cells; {jobs} job(s)")
    t0 = time.perf_counter()
    with click.progressbar(length=n_cells, label="grid", file=sys.stderr if not quiet else _Null(),
                           show_eta=True) as bar:
        results = run_grid_results(dataset, names, base, axes, jobs, bar.update)
    base_values = {a.name: getattr(base, a.name) for a in axes}
    base_results = (results[cells_values.index(base_values)] if base_values in cells_values
                    else run_loaded(load_frames(dataset, names), base))
    click.echo(f"grid: {n_cells} cells x {len(names)} frames in {time.perf_counter() - t0:.1f} s")
    try:
        folds = leave_one_family_out(cells_values, results, families, select_min4, Params().to_dict())
    except ValueError as e:
        raise UserError(str(e)) from None
    whole = select([score_results(v, r) for v, r in zip(cells_values, results)], select_min4, Params().to_dict())
    rows = fold_rows(axes, results, names, truths, folds, whole, base_results)
    rule = f">= 4 share >= {100 * select_min4:.0f}%, then the best >= 6"
    click.echo(lofo_table(axes, rows, rule))
    if out_dir is not None:
        click.echo(f"wrote {write_lofo_csv(out_dir / 'lofo.csv', rows)}")


def write_outputs(out_dir: Path, axes: Sequence[Axis], cells: Sequence[CellScore], sel: Selection,
                  report: str, train: Sequence[str], val: Sequence[str]) -> list[Path]:
    """tune_grid.csv, training.txt / validation.txt (frame names), the PNGs, tune.rrd."""
    from ..reports.figures import grid_matrix, tune_figures
    from ..reports.plots import save_png
    from ..reports.stats_log import log_tune, stats_recording

    out_dir.mkdir(parents=True, exist_ok=True)
    written = [out_dir / "tune_grid.csv"]
    write_csv(written[0], axes, cells, sel)
    for fname, names in (("training.txt", train), ("validation.txt", val)):
        (out_dir / fname).write_text("".join(n + "\n" for n in names))
        written.append(out_dir / fname)
    figures = tune_figures(axes, cells, sel)
    written += [save_png(out_dir / f"{name}.png", img) for name, img in figures.items()]
    rec = stats_recording(out_dir / "tune.rrd", f"tune {out_dir.name}")
    matrices = {k: grid_matrix(axes, cells, k, sel.cell.values) for k in (4, 6)}
    log_tune(rec, axes, cells, sel, matrices, report, figures)
    rec.flush()
    written.append(out_dir / "tune.rrd")
    return written
