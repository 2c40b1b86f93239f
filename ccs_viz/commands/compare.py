"""``ccs-viz compare A.rrd B.rrd``: per-frame differences of two runs; exit 0 = agree, 1 = differ.

Reads each recording's logged per-frame results (nothing is recomputed); the definition
of "agree" and its tolerances are in ``ccs_viz.reports.diff``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..options import tolerance_options


@click.command("compare")
@click.argument("a", metavar="A.rrd", type=click.Path(path_type=Path))
@click.argument("b", metavar="B.rrd", type=click.Path(path_type=Path))
@tolerance_options
@click.option("--all", "show_all", is_flag=True, help="List every frame, not only the first 40.")
def compare(a: Path, b: Path, tol_mm: float, tol_deg: float, tol_px: float, show_all: bool) -> None:
    """Compare two recordings frame by frame (differing frames first); exit 1 when they differ."""
    from ..errors import UserError
    from ..reading.rrd import open_recording
    from ..reports.diff import AgreementTolerance, diff_runs, summary, table
    from ..runtime import runtime_note

    results, runtimes = [], []
    for path in (a, b):
        with open_recording(path) as rec:
            res = rec.results()
            if rec.truncated_at is not None:
                click.echo(f"{path}: file truncated at byte {rec.truncated_at}; comparing its {len(res)} complete "
                           "results", err=True)
            results.append(res)
            runtimes.append(rec.runtime)
    note = runtime_note(*runtimes, "A → B")
    if note:
        click.echo(f"note: {note}", err=True)
    for path, res in zip((a, b), results):
        if not res:
            raise UserError(f"{path}: no per-frame results to compare")
    diffs = diff_runs(results[0], results[1], AgreementTolerance(tol_mm, tol_deg, tol_px))
    click.echo(f"A = {a}\nB = {b}")
    click.echo(table(diffs, None if show_all else 40))
    click.echo(summary(diffs))
    if any(not d.agree for d in diffs):
        sys.exit(1)
