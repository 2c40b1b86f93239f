"""``ccs-viz bench pipeline``: processing time per 1280×720 frame, per stage and in total.

The stages are the trace's own timings (``Trace.timings_ms``), which add up to the run: for
the thesis's method its five stages; for the robust method its own steps (tilt: the face
plane's tilt for a guess; predict; darkness: the crop's noise and contrast, when ``dark_adapt``;
edges, pnp, fuse; rim_depth: the rims' edge depth from the ring top's depth; trust), with the contour search's
(contours, fit, classify) when a frame takes it.
A stage a frame does not reach is left out of that frame's figures, and the count of frames
that reached it is shown.

Frames are rendered (or read) before timing starts, so only the pipeline is measured.
Beside the wall-clock figures (the target's), the process's CPU time per frame is shown: on
a machine shared with other work it is far steadier, as the time the pipeline waits for a
core is left out; and the machine's load average before and after the run, to say how shared
it was.
The same run also times baselines on the same frames and the same noisy machine: the
fit stage done one contour at a time (the shape of the thesis's loop), so the batched
fit's gain is measured; and, for any other method, the thesis's method itself, run
right after it on each frame, so both see the same load. The target line quotes the
thesis's median and the ratio beside the method's: a slow host slows both alike, a slow
method only its own.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import click
import numpy as np

from ccs_pose.ellipses import fit_ellipse
from ccs_pose.frame import Frame
from ccs_pose.params import Params
from ccs_pose.pipeline import run

from ..errors import UserError
from ..options import build_params, params_options
from ..threads import PIPELINE_THREADS, set_opencv_threads


def _frames(n: int, seed: int, dataset: Path | None) -> list[Frame]:
    if dataset is not None:
        from ccs_pose.dataset import DatasetError, iter_frames

        try:
            frames = [f for _, f in iter_frames(dataset) if not isinstance(f, DatasetError)][:n]
        except DatasetError as e:
            raise UserError(str(e)) from None
        if not frames:
            raise UserError(f"{dataset}: no readable frames to time")
        return frames
    from ccs_pose.sim import SimSource

    with SimSource(trajectory="random", frames=n, seed=seed) as src:
        return list(src)


STAGE_ORDER = ("preprocess", "tilt", "predict", "darkness", "edges", "contours", "fit", "classify", "pnp", "fuse",
               "rim_depth", "trust")
"""The stages in the order a frame meets them (the contour search runs after the shortcuts' looks)."""


def _stage_order(stage: str) -> tuple[int, str]:
    return (STAGE_ORDER.index(stage) if stage in STAGE_ORDER else len(STAGE_ORDER), stage)


def _load_average() -> float | None:
    """The machine's 1-minute load average (None where the system has none): how many runnable
    processes shared the cores while the frames were timed."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def _stats(ms: list[float]) -> str:
    a = np.asarray(ms)
    return f"median {np.median(a):7.3f}  p90 {np.percentile(a, 90):7.3f}  mean {a.mean():7.3f}"


@click.command("pipeline")
@click.option("--frames", "n", default=100, show_default=True, help="Distinct frames.")
@click.option("--repeat", default=5, show_default=True, help="Passes over the frames.")
@click.option("--seed", default=7, show_default=True)
@click.option("--dataset", type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Time a dataset folder's frames instead of simulated ones.")
@click.option("--threads", type=click.IntRange(min=1), default=PIPELINE_THREADS, show_default=True,
              help="OpenCV's threads (cv2.setNumThreads), as the commands that run the pipeline set them.")
@params_options
def bench_pipeline(n: int, repeat: int, seed: int, dataset: Path | None, threads: int, method: str | None,
                   params_file: Path | None, overrides: tuple[str, ...]) -> None:
    """Median per-stage and total milliseconds of the pipeline on 1280×720 frames."""
    import cv2

    set_opencv_threads(threads)
    params = build_params(method, params_file, overrides)
    frames = _frames(n, seed, dataset)
    click.echo(f"{len(frames)} frames of {frames[0].size[0]}×{frames[0].size[1]}, method {params.method}, "
               f"{repeat} passes, cv2 threads {cv2.getNumThreads()}")
    for f in frames[:3]:
        run(f, params)  # warm-up: imports, OpenCV's lazy init
    thesis = Params(method="thesis") if params.method != "thesis" else None
    load_before = _load_average()
    stage_ms: dict[str, list[float]] = {}
    total, loop_fit, batched_fit, thesis_ms, cpu, thesis_cpu = [], [], [], [], [], []
    for _ in range(repeat):
        for f in frames:
            t0, c0 = time.perf_counter(), time.process_time()
            tr = run(f, params)
            total.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
            if thesis is not None:
                t0, c0 = time.perf_counter(), time.process_time()
                run(f, thesis)
                thesis_ms.append((time.perf_counter() - t0) * 1e3)
                thesis_cpu.append((time.process_time() - c0) * 1e3)
            for k, v in tr.timings_ms.items():
                stage_ms.setdefault(k, []).append(v)
            if tr.contours and "fit" in tr.timings_ms:
                batched_fit.append(tr.timings_ms["fit"])
                t0 = time.perf_counter()
                for c in tr.contours:
                    if len(c) >= params.min_contour_points:
                        fit_ellipse(c)
                loop_fit.append((time.perf_counter() - t0) * 1e3)
    click.echo("per stage (ms), over the runs that reached it:")
    runs = len(total)
    for k in sorted(stage_ms, key=_stage_order):
        v = stage_ms[k]
        click.echo(f"  {k:<12} {_stats(v)}" + ("" if len(v) == runs else f"  ({len(v)} of {runs} runs)"))
    click.echo(f"  {'TOTAL':<12} {_stats(total)}")
    if thesis_ms:
        click.echo(f"baseline, the thesis's method on the same frames (ms): {_stats(thesis_ms)}")
    if loop_fit:
        click.echo(f"baseline, fit one contour at a time (ms): {_stats(loop_fit)}")
        click.echo(f"batched fit (ms):                          {_stats(batched_fit)}")
    if repeat > 1:  # each frame's fastest pass: what the code costs when nothing else took the core
        best = np.median(np.min(np.reshape(total, (repeat, -1)), axis=0))
        line = f"each frame's fastest of {repeat} passes, median (ms): {best:.3f}"
        if thesis_ms:
            line += f"; the thesis's method: {np.median(np.min(np.reshape(thesis_ms, (repeat, -1)), axis=0)):.3f}"
        click.echo(line)
    line = f"CPU time of the process per frame, median (ms): {np.median(cpu):.3f}"
    if thesis_cpu:
        line += f"; the thesis's method: {np.median(thesis_cpu):.3f}"
    click.echo(line)
    load_after = _load_average()
    if load_before is not None and load_after is not None:
        click.echo(f"load average (1 min) before / after the run: {load_before:.2f} / {load_after:.2f} "
                   f"on {os.cpu_count()} cores")
    line = f"target: median total <= 5 ms -> {'met' if np.median(total) <= 5 else 'NOT met'} ({np.median(total):.2f} ms"
    if thesis_ms:  # how fast the host ran: the same frames by the thesis's method, timed alongside
        line += (f"; the thesis's method {np.median(thesis_ms):.2f} ms in the same run, "
                 f"ratio {np.median(total) / np.median(thesis_ms):.2f}")
    click.echo(line + ")")
