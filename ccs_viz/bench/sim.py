"""``ccs-viz bench sim``: how fast the simulator renders a 1280×720 frame on one core.

Every frame is a full one: image, stereo depth, detector rectangles and ground truth,
at a random pose and cycling through the lighting conditions. The process is pinned to
one CPU and OpenCV runs single-threaded, so the figure is what one core delivers; the
machine may be shared, so medians are quoted, and the thread's CPU time is shown next to
the wall time (CPU time does not count waiting for a busy core).

A baseline in the same run — allocating and filling a frame's image and depth, and
nothing else — shows how much of the time is the unavoidable memory traffic; a fixed
OpenCV workload timed between the frames gauges how busy the core was.
"""

from __future__ import annotations

import os
import time

import click
import numpy as np


def _single_core(core: int | None) -> str:
    """Pin the process to one CPU and OpenCV to one thread; returns a description."""
    import cv2

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"  # for any library loaded from here on
    cv2.setNumThreads(1)
    if not hasattr(os, "sched_setaffinity"):
        return "cv2 threads 1 (no CPU pinning on this OS)"
    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[-1] if core is None else core
    if cpu not in allowed:
        from ..errors import UserError

        raise UserError(f"--core {cpu} is not available; this process may use CPUs {allowed}")
    os.sched_setaffinity(0, {cpu})
    return f"pinned to CPU {cpu}, cv2 threads {cv2.getNumThreads()}"


def _stats(ms: list[float]) -> tuple[float, float]:
    a = np.asarray(ms)
    return float(np.median(a)), float(np.percentile(a, 90))


@click.command("sim")
@click.option("--frames", "n", type=click.IntRange(min=5), default=200, show_default=True, help="Frames to time.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--conditions", default="led,daylight,dark,glare", show_default=True,
              help="Conditions to cycle through, comma-separated.")
@click.option("--core", type=int, default=None, help="CPU to pin to (default: the last one allowed).")
@click.option("--no-depth", is_flag=True, help="Time the image and rectangles only.")
def bench_sim(n: int, seed: int, conditions: str, core: int | None, no_depth: bool) -> None:
    """Median and p90 ms per simulated 1280×720 frame (image + depth + rects) and frames/s, on one core."""
    from ccs_pose.sim import SceneConfig, random_poses, render
    from ccs_pose.sim.car import N_CARS

    from ..errors import UserError

    where = _single_core(core)
    conds = tuple(c.strip() for c in conditions.split(",") if c.strip())
    try:
        cfg = SceneConfig(conditions=conds, depth=not no_depth)
    except ValueError as e:
        raise UserError(str(e)) from None
    poses = random_poses(n, np.random.default_rng(seed), cfg.distance_mm, cfg.max_angle_deg)
    # warm-up: every car's cached background, the noise bank, OpenCV's lazy init
    for i in range(N_CARS):
        render(*poses[i % n], conds[i % len(conds)], i, SceneConfig(car=i, conditions=conds, depth=not no_depth))
    base = _baseline(cfg.width, cfg.height, n)
    ref_img = np.random.default_rng(0).integers(0, 256, (cfg.height, cfg.width, 3), dtype=np.uint8)
    wall, cpu, stages, by_cond, ref = [], [], {}, {}, []
    for i, (R, t) in enumerate(poses):
        r0 = time.perf_counter()
        _reference(ref_img)
        ref.append(1000 * (time.perf_counter() - r0))
        cond = conds[i % len(conds)]
        tm: dict[str, float] = {}
        w0, c0 = time.perf_counter(), time.thread_time()
        render(R, t, cond, [seed, i], cfg, timings=tm)
        c1, w1 = time.thread_time(), time.perf_counter()
        wall.append(1000 * (w1 - w0))
        cpu.append(1000 * (c1 - c0))
        by_cond.setdefault(cond, []).append(wall[-1])
        for k, v in tm.items():
            stages.setdefault(k, []).append(v)
    wm, wp = _stats(wall)
    cm, cp = _stats(cpu)
    click.echo(f"simulator: {n} frames of {cfg.width}×{cfg.height} (image + {'depth + ' if not no_depth else ''}"
               f"rects + truth), conditions {','.join(conds)}, seed {seed}; {where}")
    click.echo(f"  wall  median {wm:6.2f} ms  p90 {wp:6.2f} ms  → {1000 / wm:6.1f} frames/s")
    click.echo(f"  cpu   median {cm:6.2f} ms  p90 {cp:6.2f} ms  → {1000 / cm:6.1f} frames/s")
    click.echo("  stages (median ms): " + "  ".join(f"{k} {np.median(v):.2f}" for k, v in stages.items()))
    click.echo("  per condition (median wall ms): " + "  ".join(f"{k} {np.median(v):.2f}" for k, v in by_cond.items()))
    click.echo(f"  baseline: allocate + fill image{' and depth' if not no_depth else ''}: median {base:.2f} ms")
    click.echo(f"  load gauge: a fixed OpenCV workload between frames took median {np.median(ref):.2f} ms "
               f"(p90 {np.percentile(ref, 90):.2f}); it rises with contention for the core")
    verdict = "meets" if 1000 / wm >= 30.0 else "misses"
    click.echo(f"  {verdict} the 30 frames/s target on one core (wall median)")


def _reference(img: np.ndarray) -> None:
    """A fixed amount of OpenCV work (blur, LUT, multiply on one frame), timed between frames."""
    import cv2

    out = cv2.GaussianBlur(img, (5, 5), 0)
    out = cv2.LUT(out, np.arange(256, dtype=np.uint8)[::-1].copy())
    cv2.multiply(out, img, scale=1.0 / 255.0)


def _baseline(w: int, h: int, n: int) -> float:
    """Median ms to allocate and fill a frame's image and depth: the floor of any renderer."""
    ms = []
    for i in range(n):
        t0 = time.perf_counter()
        img = np.full((h, w, 3), i % 256, np.uint8)
        depth = np.full((h, w), 300.0 + i, np.float32)
        ms.append(1000 * (time.perf_counter() - t0))
        del img, depth
    return float(np.median(ms))
