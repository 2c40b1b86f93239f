"""``ccs-viz clip SESSION.rrd --frames A:B -o bug.rrd``: the frames to attach to a bug report."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("clip")
@click.argument("session_file", metavar="SESSION.rrd", type=click.Path(path_type=Path))
@click.option("--frames", "spec", required=True, metavar="A:B",
              help="Which frames, as a Python slice of the recording's frames: 10:70, -60: (the last 60), :30, 5.")
@click.option("-o", "--output", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="The clip, a new .rrd.")
def clip(session_file: Path, spec: str, out: Path) -> None:
    """Write frames A:B of SESSION.rrd as a self-contained recording that replays exactly.

    The clip holds those frames' raw inputs, every view, their results, the tracker's state,
    the parameters, the recording machine's runtime and the layout: `ccs-viz replay bug.rrd
    --compare` reproduces them. A clip that starts while the crop was averaged over a still
    socket's frames (live's default, stack_frames) carries those frames' raw inputs too, as lead-in.
    """
    from ..reading.clip import clip as write_clip

    info = write_clip(session_file, out, spec)
    size = info.out.stat().st_size
    click.echo(f"clip: {info.frames} of {info.of} frames ({info.first}..{info.last}), {size / 1e6:.1f} MB")
    if info.lead_in:
        click.echo(f"lead-in: the raw inputs of {info.lead_in} earlier frames, the stack frame {info.first} "
                   "was averaged with (not replayed as frames)")
    click.echo(f"recording: {info.out}")
