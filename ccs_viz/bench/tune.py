"""``ccs-viz bench tune``: wall time of the thesis's 10 × 9 grid on 120 frames.

Simulates the frames (or takes a dataset folder), then runs ``run_grid`` exactly as
``ccs-viz tune`` does — worker start-up and frame loading included — and reports the wall
time of each repeat, their median, and the time per pipeline run. Target: < 5 minutes.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import click

TARGET_S = 300.0


@click.command("tune")
@click.option("--dataset", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Use this dataset's first FRAMES frames instead of simulating.")
@click.option("--frames", type=click.IntRange(min=1), default=120, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True, help="Simulator seed.")
@click.option("--jobs", type=click.IntRange(1, 64), default=2, show_default=True)
@click.option("--repeat", type=click.IntRange(1, 20), default=1, show_default=True)
@click.option("--gamma", default="0.1:1.0:0.1", show_default=True)
@click.option("--block-size", default="5:21:2", show_default=True)
def bench_tune(dataset: Path | None, frames: int, seed: int, jobs: int, repeat: int, gamma: str,
               block_size: str) -> None:
    """Grid-search wall time (default: 10 × 9 cells on 120 simulated frames, 2 jobs)."""
    from ccs_pose.dataset import DatasetError, list_names
    from ccs_pose.params import Params
    from ccs_pose.tuning import grid_cells, parse_axis, run_grid

    from ..errors import UserError

    try:
        axes = [parse_axis("gamma", gamma), parse_axis("block_size", block_size)]
    except ValueError as e:
        raise UserError(str(e)) from None
    n_cells = len(grid_cells(axes))
    with tempfile.TemporaryDirectory(prefix="ccs-viz-bench-tune-") as tmp:
        if dataset is None:
            from ccs_pose.sim import simulate_dataset

            dataset = Path(tmp) / "sim"
            t0 = time.perf_counter()
            simulate_dataset(dataset, frames, seed)
            click.echo(f"simulated {frames} frames (seed {seed}) in {time.perf_counter() - t0:.1f} s")
        try:
            names = list_names(dataset)[:frames]
        except DatasetError as e:
            raise UserError(str(e)) from None
        if not names:
            raise UserError(f"{dataset}: no frames")
        walls = []
        for i in range(repeat):
            t0 = time.perf_counter()
            run_grid(dataset, names, Params(), axes, jobs)
            walls.append(time.perf_counter() - t0)
            click.echo(f"run {i + 1}: {walls[-1]:.1f} s")
    med = statistics.median(walls)
    runs = n_cells * len(names)
    click.echo(f"grid {len(axes[0].values)} x {len(axes[1].values)} = {n_cells} cells on {len(names)} frames "
               f"= {runs} pipeline runs, {jobs} job(s)")
    click.echo(f"wall time median {med:.1f} s over {repeat} run(s) (min {min(walls):.1f}, max {max(walls):.1f}); "
               f"{1e3 * med / runs:.2f} ms per run wall, {1e3 * med * jobs / runs:.2f} ms per run per core")
    click.echo(f"target < {TARGET_S:.0f} s: {'met' if med < TARGET_S else 'NOT met'}")
