"""``ccs-viz bench live``: the live loop's throughput with everything logged to a file.

Exactly what ``ccs-viz live sim --save FILE`` does (the same ``record_source``: the
simulator rendering a few frames ahead in its own process, the pipeline, every view and
every raw input logged), at 1280×720; then that file replayed (``record_recording``: read back,
pipeline, logged to a second file). Reported: frames per second of the whole loop (wall
time until the file is complete, and the median frame interval), where the main
thread's time goes (waiting for the next frame, pipeline, logging: medians of the same
run), the CPU time per frame of this process (all threads, Rerun's encoder included; and
thread by thread, where /proc tells) and of the
render process (its whole life, start-up included): what a machine needs per frame
whatever else runs on it, ``.rrd`` bytes per frame, replay
frames per second. The first ``--warmup`` frames (imports, caches) are not timed.

The logging runs on the writer thread (``ccs_viz.recording.writer``): its ms and CPU per frame are
rows of their own, and the main thread's "hand-off" is what the loop waited for it. With
``--preloaded`` the frames are rendered before timing starts and played again and again, so
the simulator's cost does not count; they wait for the loop (every frame logged: the fps is
what the machine sustains with everything logged) unless ``--rate`` paces them like a
camera, when the frames the writer cannot take are dropped from the log and counted.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import click


@click.command("live")
@click.option("--frames", type=click.IntRange(min=10), default=100, show_default=True)
@click.option("--warmup", type=click.IntRange(min=0), default=5, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--method", type=click.Choice(["thesis", "robust"]), default=None,
              help="Pipeline method (default: Params' default).")
@click.option("--keep", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Keep the live recording here instead of a temporary file.")
@click.option("--preloaded", is_flag=True,
              help="Render the frames before timing starts (--distinct of them, played again and again), "
                   "so the simulator's cost does not count.")
@click.option("--distinct", type=click.IntRange(min=1), default=30, show_default=True,
              help="With --preloaded: how many distinct frames to render (about 6.5 MB of memory each).")
@click.option("--rate", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="With --preloaded: deliver frames at this rate like a camera (0: as fast as the loop takes them).")
@click.option("--stack-frames", type=click.IntRange(min=1, max=64), default=None,
              help="stack_frames of the session (default: Params', 8; 1: each frame alone; --set stack_frames in "
                   "live).")
def bench_live(frames: int, warmup: int, seed: int, method: str | None, keep: Path | None, preloaded: bool,
               distinct: int, rate: float, stack_frames: int | None) -> None:
    """Sim 1280×720 → pipeline → .rrd, then replay of that file; fps, bytes/frame, where time goes."""
    from ccs_pose import Params
    from ccs_pose.source_protocol import SourceError

    from ..errors import UserError
    from ..reading.rrd import open_recording
    from ..recording.blueprint import blueprint
    from ..recording.log import log_session
    from ..recording.recorder import record_recording, record_source
    from ..recording.sinks import SinkOptions, open_session
    from ..sources import open_source
    from ..threads import set_opencv_threads

    if warmup >= frames:
        raise UserError(f"--warmup ({warmup}) must be below --frames ({frames})")
    params = Params() if stack_frames is None else Params(stack_frames=stack_frames)
    params = params if method is None else params.replace(method=method)
    set_opencv_threads()  # as ``ccs-viz live`` does
    if rate and not preloaded:
        raise UserError("--rate paces preloaded frames; add --preloaded")
    render_ms = _render_baseline(seed)
    pool = None
    if preloaded:
        from .frames import PreloadedSource, render

        click.echo(f"rendering {min(distinct, frames)} frames before timing starts ...", err=True)
        pool = render(min(distinct, frames), seed)
    with tempfile.TemporaryDirectory(prefix="ccs-viz-bench-") as tmp:
        live_file = keep or Path(tmp) / "live.rrd"
        try:
            src = PreloadedSource(pool, frames, rate) if pool else open_source("sim", None, frames=frames, seed=seed)
        except SourceError as e:
            raise UserError(str(e)) from None
        live = _Clock(warmup)
        session = open_session(SinkOptions(save=live_file), "bench live", blueprint())
        try:
            log_session(session.rec, params, source=src.name)
            stats = record_source(src, session.rec, params, on_frame=live.tick, room=session.out_of_room,
                                  durable_file=live_file, keep_results=False)
            session.rec.flush(timeout_sec=30.0)  # Rerun's threads end with the session: read them first
            live.threads_done()
        finally:
            src.close()
            session.close()
        live.stop()
        if stats.stopped:
            raise UserError(stats.stopped_message(live_file))
        n_bytes = live_file.stat().st_size

        replay = _Clock(warmup)
        session = open_session(SinkOptions(save=Path(tmp) / "replay.rrd"), "bench replay", blueprint())
        try:
            with open_recording(live_file) as rec:
                log_session(session.rec, rec.params, source="replay")
                rstats = record_recording(rec, session.rec, rec.params, on_frame=replay.tick, room=session.out_of_room)
        finally:
            session.close()
        replay.stop()
        if rstats.stopped:
            raise UserError(rstats.stopped_message(None))

    skip = slice(warmup, None)
    wait = [f - p - lg for f, p, lg in zip(stats.frame_ms, stats.pipeline_ms, stats.log_ms)][skip]
    med = statistics.median
    from ccs_pose.sim import SceneConfig

    cfg = SceneConfig()  # what open_source("sim") renders
    size = f"{cfg.width}×{cfg.height}"
    w = stats.writer
    what = (f"preloaded ({len(pool)} distinct, rendered before timing"
            + (f", delivered at {rate:g} fps" if rate else ", as fast as the loop takes them") + ")") if pool else "sim"
    logged_ms = list(w.log_ms)[warmup:]
    rows = [
        ("frames", (f"{stats.frames} {what} frames at {size}, seed {seed}, method {params.method}, "
                    f"stack_frames {params.stack_frames} ({warmup} warm-up frames not timed)")),
        ("frames logged / dropped from the log",
         f"{w.logged} / {w.dropped}  (the writer queue held at most {w.max_queued})"),
        ("writer: logging ms per frame (median)", f"{med(logged_ms):.2f}" if logged_ms else "none"),
        ("writer: thread CPU ms per logged frame", f"{1e3 * w.cpu_s / max(w.logged, 1):.1f}  (its whole life)"),
        ("writer: encoder thread CPU ms per logged frame",
         f"{1e3 * w.encoder.cpu_s / max(w.logged, 1):.1f}  (the raw inputs: the context JPEG, the exact regions)"),
        ("live fps (until the file is complete)", f"{live.fps():.1f}"),
        ("live fps (median frame interval)", f"{1000.0 / med(stats.frame_ms[skip]):.1f}"),
        ("  last frame to file complete ms", f"{live.tail_ms():.0f}"),
        ("  wait for next frame ms (median)", f"{med(wait):.2f}"),
        ("  pipeline ms (median)", f"{med(stats.pipeline_ms[skip]):.2f}"),
        ("  hand-off to the writer ms (median)", f"{med(stats.log_ms[skip]):.2f}"),
        ("  CPU ms per frame, this process", f"{live.cpu_ms():.1f}  (all threads, Rerun's included)"),
        ("    by thread", live.threads_ms() or "unknown (no /proc)"),
        ("  CPU ms per frame, render process",
         f"{live.child_cpu_ms():.1f}  (its whole life, start-up included)" if live.child_cpu_ms() else "none"),
        (".rrd bytes per frame", f"{n_bytes / max(stats.frames, 1):,.0f}  ({n_bytes / 1e6:.1f} MB in all)"),
        ("replay fps (read + pipeline + log)", f"{replay.fps():.1f}  ({rstats.frames} frames)"),
        ("  replay CPU ms per frame", f"{replay.cpu_ms():.1f}"),
        ("baseline: one sim frame, alone (ms)",
         f"{render_ms:.1f} median of {BASELINE_FRAMES}, before the run (how fast this machine is right now)"),
    ]
    fps = round(live.fps(), 1)  # judged as printed
    target = TARGET_PRELOADED_FPS if pool else TARGET_FPS
    ok = fps >= target and w.dropped == 0
    rows.append((f"target: live fps >= {target:g} (until complete), every frame logged",
                 f"{'met' if ok else 'NOT met'} ({fps:.1f} fps, {w.dropped} dropped from the log)"))
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        click.echo(f"{k.ljust(width)}  {v}")
    if keep is not None:
        click.echo(f"live recording kept: {keep}")


BASELINE_FRAMES = 30
TARGET_FPS = 30.0
"""Issue 4's target, judged on the stricter of the two rates (until the file is complete)."""
TARGET_PRELOADED_FPS = 60.0
"""Issue 18's target for ``--preloaded`` (a 60 fps camera), with no frame dropped from the log."""


def _render_baseline(seed: int) -> float:
    """Median ms to render one frame of the same trajectory here, with nothing else running.

    The machine is shared: its speed drifts by a third from one minute to the next, so the
    live numbers are printed next to this, measured in the same run.
    """
    from ccs_pose.sim import SimSource

    times = []
    it = iter(SimSource("approach", frames=BASELINE_FRAMES + 2, seed=seed))
    next(it)  # warm-up: caches, lazy imports
    while True:
        t0 = time.perf_counter()
        try:
            next(it)
        except StopIteration:
            break
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


class _Clock:
    """Wall and CPU time from the end of the warm-up frames until ``stop()`` (file closed)."""

    def __init__(self, warmup: int) -> None:
        self.warmup, self.n = warmup, 0
        self.t0 = self.c0 = self.t1 = self.c1 = self.last = 0.0
        t = os.times()
        self.children0 = t.children_user + t.children_system  # reaped children only
        self.children = 0.0
        self.threads0: dict[str, float] = {}
        self.threads: dict[str, float] = {}

    def tick(self, _seq: int, _trace: object) -> None:
        self.n += 1
        self.last = time.perf_counter()
        if self.n == self.warmup or (self.warmup == 0 and self.n == 1):
            self.t0, self.c0 = time.perf_counter(), time.process_time()
            self.threads0 = thread_cpu()

    def threads_done(self) -> None:
        """Per-thread CPU since the warm-up, read while the threads still exist."""
        now = thread_cpu()
        self.threads = {k: v - self.threads0.get(k, 0.0) for k, v in now.items()}

    def threads_ms(self) -> str:
        """'main 21.3, file_writer 17.9, ...' ms per timed frame, largest first."""
        per = sorted(((1e3 * v / max(self.timed(), 1), k) for k, v in self.threads.items()), reverse=True)
        return ", ".join(f"{k} {ms:.1f}" for ms, k in per if ms >= 0.05)

    def stop(self) -> None:
        self.t1, self.c1 = time.perf_counter(), time.process_time()
        t = os.times()
        self.children = t.children_user + t.children_system - self.children0

    def tail_ms(self) -> float:
        """From the last frame's result to the file complete: the writer's backlog and the close."""
        return 1e3 * (self.t1 - self.last)

    def timed(self) -> int:
        return self.n - max(self.warmup, 1)

    def fps(self) -> float:
        return self.timed() / max(self.t1 - self.t0, 1e-9)

    def child_cpu_ms(self) -> float:
        """CPU of the processes started and reaped since this clock was made, per timed frame."""
        return 1e3 * self.children / max(self.timed(), 1)

    def cpu_ms(self) -> float:
        return 1e3 * (self.c1 - self.c0) / max(self.timed(), 1)


def thread_cpu() -> dict[str, float]:
    """CPU seconds of this process's threads by name, the calling thread as 'main' (Linux; else {}).

    Rerun's file writer and chunk batcher are threads of this process: their share is what
    writing the recording costs, next to the pipeline and the logging calls in the main thread.
    """
    import threading

    try:
        tids = os.listdir("/proc/self/task")
        tick = os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, AttributeError):
        return {}
    me = str(threading.get_native_id())
    out: dict[str, float] = {}
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                stat = f.read()
        except OSError:
            continue  # ended meanwhile
        rest = stat[stat.rindex(")") + 2:].split()  # the name may hold spaces and parentheses
        name = "main" if tid == me else stat[stat.index("(") + 1:stat.rindex(")")]
        out[name] = out.get(name, 0.0) + (int(rest[11]) + int(rest[12])) / tick
    return out
