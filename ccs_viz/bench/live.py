"""``ccs-viz bench live``: the live loop's throughput with everything logged to a file.

The simulator at 1280×720 renders a frame, the pipeline runs, every view and every raw
input is logged to an ``.rrd`` file; then that file is replayed (read back, pipeline,
logged to a second file). Reported: frames per second of the whole loop (wall time to
the completed file, and the median per frame), where the time goes (render, pipeline,
logging: medians of the same run), ``.rrd`` bytes per frame, replay frames per second.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import click


@click.command("live")
@click.option("--frames", type=click.IntRange(min=5), default=100, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--keep", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Keep the live recording here instead of a temporary file.")
def bench_live(frames: int, seed: int, keep: Path | None) -> None:
    """Sim 1280×720 → pipeline → .rrd, then replay of that file; fps, bytes/frame, where time goes."""
    from ccs_pose import Params
    from ccs_pose.source import SourceError

    from ..blueprint import blueprint
    from ..errors import UserError
    from ..log import log_session
    from ..recorder import live_items, record
    from ..rrd import open_recording
    from ..sinks import SinkOptions, open_session
    from ..sources import open_source

    params = Params()
    with tempfile.TemporaryDirectory(prefix="ccs-viz-bench-") as tmp:
        live_file = keep or Path(tmp) / "live.rrd"
        replay_file = Path(tmp) / "replay.rrd"
        try:
            src = open_source("sim", None, frames=frames, seed=seed)
        except SourceError as e:
            raise UserError(str(e)) from None
        _warm_up(params)
        session = open_session(SinkOptions(save=live_file), "bench live", blueprint())
        t0 = time.perf_counter()
        try:
            log_session(session.rec, params, source=src.name)
            stats = record(live_items(src), session.rec, params)
        finally:
            src.close()
            session.close()
        live_s = time.perf_counter() - t0
        size = live_file.stat().st_size
        w, h = _size_of(live_file)

        session = open_session(SinkOptions(save=replay_file), "bench replay", blueprint())
        t0 = time.perf_counter()
        try:
            with open_recording(live_file) as rec:
                log_session(session.rec, rec.params, source="replay")
                rstats = record(((r.seq, r.frame, r.capture_ns) for r in rec.frames()), session.rec, rec.params)
        finally:
            session.close()
        replay_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        with open_recording(live_file) as rec:
            n_read = sum(1 for _ in rec.frames())
        read_s = time.perf_counter() - t0

    n = stats.frames
    render = [f - p - lg for f, p, lg in zip(stats.frame_ms, stats.pipeline_ms, stats.log_ms)]
    med = statistics.median
    rows = [
        ("frames", f"{n} sim frames at {w}×{h}, seed {seed}"),
        ("live fps (to complete file)", f"{n / live_s:.1f}"),
        ("live fps (median frame)", f"{1000.0 / med(stats.frame_ms):.1f}"),
        ("  render ms (median)", f"{med(render):.2f}"),
        ("  pipeline ms (median)", f"{med(stats.pipeline_ms):.2f}"),
        ("  logging ms (median)", f"{med(stats.log_ms):.2f}"),
        (".rrd bytes per frame", f"{size / max(n, 1):,.0f}  ({size / 1e6:.1f} MB total)"),
        ("replay fps (read + pipeline + log)", f"{rstats.frames / replay_s:.1f}"),
        ("read-back fps (frames only)", f"{n_read / read_s:.1f}"),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        click.echo(f"{k.ljust(width)}  {v}")
    if keep is not None:
        click.echo(f"live recording kept: {keep}")


def _warm_up(params) -> None:
    """Pay the one-time imports (rerun, open3d, the pipeline's) before the clock starts."""
    import rerun  # noqa: F401

    from ..pointcloud import _open3d

    _open3d()


def _size_of(path: Path) -> tuple[int, int]:
    from ..rrd import open_recording

    with open_recording(path) as rec:
        for r in rec.frames():
            return r.frame.size
    return (0, 0)
