"""The ``ccs-viz`` command line: a thin click group.

Commands are imported only when invoked, so ``ccs-viz --help`` stays fast and a command
never pays for another's heavy imports (rerun, open3d, camera SDKs).
"""

from __future__ import annotations

import importlib
import sys

import click

from ccs_pose import __version__

# name -> (module, attribute, one-line help)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "live": ("ccs_viz.commands.live", "live", "Run the pipeline on a live or simulated source and log every stage to Rerun."),
    "replay": ("ccs_viz.commands.replay", "replay", "Re-run a recorded session (optionally with other parameters)."),
    "compare": ("ccs_viz.commands.compare", "compare", "Compare two recordings frame by frame; exit 1 when they differ."),
    "run": ("ccs_viz.commands.run", "run", "Run the pipeline on a dataset folder and write one JSON line per frame."),
    "simulate": ("ccs_viz.commands.simulate", "simulate", "Render simulated CCS Type 1 scenes with ground truth."),
    "eval": ("ccs_viz.commands.eval", "eval_cmd", "Score results against ground truth, as the thesis's chapter 5."),
    "tune": ("ccs_viz.commands.tune", "tune", "Grid-search parameters as the thesis's section 4.7."),
    "bench": ("ccs_viz.commands.bench", "bench", "Benchmarks: pipeline, sim, live, tune."),
}


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section("Commands"):
            formatter.write_dl([(n, h) for n, (_, _, h) in COMMANDS.items()])


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ccs-viz")
def cli() -> None:
    """See, step by step, why the vision system found - or missed - the CCS socket's pose."""


def main() -> None:
    """Entry point: user errors become one line on stderr and exit status 2, not a traceback."""
    from ccs_viz.errors import UserError

    try:
        cli.main(standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.ClickException as e:
        e.show()
        sys.exit(e.exit_code)
    except UserError as e:
        click.echo(f"ccs-viz: error: {e}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(130)
