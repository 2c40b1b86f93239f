"""``ccs-viz bench soak``: a long live session; resident memory and frames per second over time.

The live loop exactly as ``ccs-viz live --save`` runs it (``record_source``: the pipeline,
the writer thread, Rerun's batcher and file sink, the fsync thread) on preloaded simulator
frames (``bench.frames``), sampled every ``--every`` frames: resident memory (RSS) of the
process, frames per second over the interval, frames dropped from the log so far. Flat
means: over the second half of the run (the first half fills the allocators' pools) RSS
grows by at most ``FLAT_MB``; a leak of a few KB a frame shows there.

The file goes to ``/dev/null`` by default (today's format is ~5 MB a frame: 10,000 frames
would be 50 GB), which still runs all of Rerun's encoding and its file sink; ``--file``
writes a real file (deleted afterwards unless ``--keep``).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import click

FLAT_MB = 16.0
"""Growth over the second half of the run (after the allocators' warm-up) that still counts as flat."""


@click.command("soak")
@click.option("--frames", type=click.IntRange(min=100), default=10_000, show_default=True)
@click.option("--every", type=click.IntRange(min=10), default=1000, show_default=True, help="Sample every N frames.")
@click.option("--distinct", type=click.IntRange(min=1), default=20, show_default=True,
              help="Distinct frames rendered before the run (played again and again).")
@click.option("--rate", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="Deliver frames at this rate like a camera (0: as fast as the loop takes them).")
@click.option("--file", "to_file", is_flag=True, help="Write a real .rrd (in a temporary folder) instead of /dev/null.")
@click.option("--keep", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the recording here and keep it (implies --file).")
@click.option("--serve-web", is_flag=True,
              help="Also serve the web viewer (its gRPC server buffers the session in this process, up to "
                   "sinks.SERVER_MEMORY_LIMIT), on free ports.")
@click.option("--no-log", is_flag=True, help="The pipeline alone, nothing logged (the baseline: is a growth ours?).")
@click.option("--seed", type=int, default=0, show_default=True)
def bench_soak(frames: int, every: int, distinct: int, rate: float, to_file: bool, keep: Path | None,
               serve_web: bool, no_log: bool, seed: int) -> None:
    """A long live session (default 10,000 frames): RSS and fps sampled over time."""
    import psutil

    from ccs_pose import Params

    from ..recording.blueprint import blueprint
    from ..recording.log import log_session
    from ..recording.recorder import Stats, record_source
    from ..recording.sinks import SinkOptions, open_session
    from ..threads import set_opencv_threads
    from .frames import PreloadedSource, render

    set_opencv_threads()
    click.echo(f"rendering {distinct} frames ...", err=True)
    pool = render(distinct, seed)
    proc = psutil.Process()
    samples: list[tuple[int, float, float, float, int]] = []
    params = Params()
    with tempfile.TemporaryDirectory(prefix="ccs-viz-soak-") as tmp:
        out = keep or (Path(tmp) / "soak.rrd" if to_file else Path("/dev/null"))
        if serve_web:
            web, grpc = _free_port(), _free_port()
            session = open_session(SinkOptions(save=None if out == Path("/dev/null") else out, serve_web=True,
                                               web_port=web, grpc_port=grpc), "bench soak", blueprint())
        elif out != Path("/dev/null"):
            session = open_session(SinkOptions(save=out), "bench soak", blueprint())
        else:
            session = _null_session(blueprint())
        t0 = time.monotonic()
        last = [t0, 0]
        stats = Stats()

        def tick(seq: int, _trace: object) -> None:
            n = seq + 1
            if n % every and n != 1:
                return
            now = time.monotonic()
            fps = (n - last[1]) / max(now - last[0], 1e-9) if n > 1 else 0.0
            last[:] = [now, n]
            dropped = stats.dropped
            samples.append((n, now - t0, fps, proc.memory_info().rss / 2**20, dropped))
            click.echo(f"  frame {n:6d}  {now - t0:7.1f} s  {fps:5.1f} fps  RSS {samples[-1][3]:7.1f} MB  "
                       f"dropped from the log {dropped}", err=True)

        try:
            log_session(session.rec, params, source="preloaded")
            record_source(PreloadedSource(pool, frames, rate), None if no_log else session.rec, params, on_frame=tick,
                          durable_file=None if out == Path("/dev/null") else out, keep_results=False, stats=stats)
        finally:
            session.close()
        _report(samples, stats, out, rate)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _null_session(blueprint: object):
    """A session whose file sink writes to /dev/null (all of Rerun's encoding, nothing kept)."""
    import uuid

    import rerun as rr

    from ..recording.sinks import APPLICATION_ID, WRITE_FOOTER, Session

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    rec.set_sinks(rr.FileSink("/dev/null", write_footer=WRITE_FOOTER), default_blueprint=blueprint)
    return Session(rec)


def _report(samples: list[tuple[int, float, float, float, int]], stats: object, out: Path, rate: float) -> None:
    rows = [s for s in samples if s[0] > 1]
    w = stats.writer
    click.echo(f"{stats.frames} frames to {out}" + (f" at {rate:g} fps" if rate else " as fast as the loop goes")
               + (f": {w.logged} logged, {w.dropped} dropped from the log" if w else ": nothing logged (--no-log)"))
    click.echo("   frame  seconds    fps  RSS MB  dropped")
    for n, t, fps, rss, d in samples:
        click.echo(f"  {n:6d}  {t:7.1f}  {fps:5.1f}  {rss:6.1f}  {d:7d}")
    if len(rows) >= 2:
        base, end = rows[0][3], rows[-1][3]
        mid = rows[(len(rows) - 1) // 2]
        peak = max(r[3] for r in rows)
        fps = [r[2] for r in rows]
        flat = end - mid[3] <= FLAT_MB
        click.echo(f"RSS {base:.0f} MB after the first {rows[0][0]} frames, {mid[3]:.0f} MB at frame {mid[0]}, "
                   f"{end:.0f} MB at the end (peak {peak:.0f}): over the second half {end - mid[3]:+.1f} MB, "
                   f"{1e3 * (end - mid[3]) / max(rows[-1][0] - mid[0], 1):+.2f} KB a frame: "
                   f"{'flat' if flat else 'GROWING'}")
        click.echo(f"fps per interval: median {statistics.median(fps):.1f}, min {min(fps):.1f}, max {max(fps):.1f}, "
                   f"first {fps[0]:.1f}, last {fps[-1]:.1f} (the machine is shared: compare with --no-log)")
