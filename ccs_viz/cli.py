"""The ``ccs-viz`` command line: a thin click group whose commands load when invoked."""

from __future__ import annotations

import sys

import click

from ccs_pose import __version__

from .lazy import LazyGroup

# name -> (module, attribute, one-line help)
COMMANDS: dict[str, tuple[str, str, str]] = {
    "live": ("ccs_viz.commands.live", "live",
             "Run the pipeline on a live or simulated source and log every stage to Rerun."),
    "replay": ("ccs_viz.commands.replay", "replay", "Re-run a recorded session (optionally with other parameters)."),
    "clip": ("ccs_viz.commands.clip", "clip",
             "Cut frames A:B of a recording into a self-contained one (a bug report)."),
    "compare": ("ccs_viz.commands.compare", "compare",
                "Compare two recordings frame by frame; exit 1 when they differ."),
    "run": ("ccs_viz.commands.run", "run", "Run the pipeline on a dataset folder and write one JSON line per frame."),
    "simulate": ("ccs_viz.commands.simulate", "simulate", "Render simulated CCS Type 1 scenes with ground truth."),
    "handeye": ("ccs_viz.commands.handeye", "handeye",
                "Calibrate the camera → TCP transform from socket and robot poses."),
    "eval": ("ccs_viz.commands.eval", "eval_cmd", "Score results against ground truth, as the thesis's chapter 5."),
    "tune": ("ccs_viz.commands.tune", "tune", "Grid-search parameters as the thesis's section 4.7."),
    "bench": ("ccs_viz.commands.bench", "bench", "Benchmarks: pipeline, sim, live, tune."),
}


@click.group(cls=LazyGroup, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ccs-viz")
def cli() -> None:
    """See, step by step, why the vision system found - or missed - the CCS socket's pose."""


def main() -> None:
    """Entry point: user errors (and the system's: a full disk) become one line on stderr and exit
    status 2, not a traceback."""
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
    except OSError as e:  # the machine's, not a bug: a full disk, no permission, a folder gone
        click.echo(f"ccs-viz: error: {e.filename + ': ' if e.filename else ''}{e.strerror or e}", err=True)
        sys.exit(2)
