"""``ccs-viz bench``: the benchmark commands quoted in issue notes.

Each subcommand lives next to what it measures and is imported only when invoked.
"""

from __future__ import annotations

import importlib

import click

SUBCOMMANDS: dict[str, tuple[str, str, str]] = {
    "pipeline": ("ccs_viz.bench.pipeline", "bench_pipeline", "Pipeline time per 1280×720 frame, per stage."),
    "sim": ("ccs_viz.bench.sim", "bench_sim", "Simulator rendering speed at 1280×720 on one core."),
    "live": ("ccs_viz.bench.live", "bench_live", "Live sim → pipeline → .rrd throughput, bytes per frame, replay speed."),
    "tune": ("ccs_viz.bench.tune", "bench_tune", "Grid-search wall time (10 × 9 grid on 120 frames)."),
}


class _LazyBench(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(SUBCOMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in SUBCOMMANDS:
            return None
        module, attr, _ = SUBCOMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section("Benchmarks"):
            formatter.write_dl([(n, h) for n, (_, _, h) in SUBCOMMANDS.items()])


@click.group(cls=_LazyBench)
def bench() -> None:
    """Benchmarks. Medians over repeated runs; the machine is shared and noisy."""
