"""``ccs-viz bench rrd``: what a recording costs on disk and how fast it replays.

Measured on frames rendered before any timing starts (the simulator at 1280×720: an
approach, and a ``ccs-viz simulate`` dataset played with the folder source), everything
logged as ``ccs-viz live --save`` logs it (the same ``record`` loop):

* bytes per frame of the recording (format 3), against ``--raw full`` in the same run;
* where a frame's bytes go (decoded size per entity);
* replay frames per second without a viewer (``_REPLAY_CHILD``: what ``ccs-viz replay S.rrd
  --compare`` does, with no output and with ``-o``), in fresh processes: the file opened for the
  first time and again, and ``--baseline``'s older code on the same files, interleaved; against
  the pipeline alone on the same frames in memory (the replay's ceiling); median of ``--repeats``;
* a clip of the last 60 frames (the closest, largest ones): its size, and its replay (a clip
  holds chunks of many frames, a live file a chunk per entity and frame: reading differs);
* the whole image as context: JPEG (``rr.EncodedImage``) against H.264 (``rr.VideoStream``,
  PyAV's libx264), bytes and encoding CPU per frame.

Replays are compared with the recording: they must all agree (printed).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import click


@click.command("rrd")
@click.option("--frames", type=click.IntRange(min=60), default=90, show_default=True,
              help="Frames of the simulated approach.")
@click.option("--dataset-frames", type=click.IntRange(min=1), default=40, show_default=True,
              help="Frames of the simulated dataset played with the folder source.")
@click.option("--repeats", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--baseline", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None,
              help="A tree of older ccs-viz code (e.g. `git worktree add --detach DIR main`) whose replay "
                   "is timed in the same run, interleaved, on the same files.")
def bench_rrd(frames: int, dataset_frames: int, repeats: int, seed: int, baseline: Path | None) -> None:
    """Recording bytes per frame (sim approach, live folder), replay frames/s, a 60-frame clip, JPEG vs H.264."""
    from ccs_pose import Params
    from ccs_pose.sim import SimSource

    from ..threads import set_opencv_threads

    set_opencv_threads()
    params = Params()
    with SimSource("approach", frames=frames, seed=seed) as src:
        sim = list(src)
    with tempfile.TemporaryDirectory(prefix="ccs-viz-bench-rrd-") as tmp:
        tmpd = Path(tmp)
        region = _record(tmpd / "region.rrd", sim, params, "region")
        full = _record(tmpd / "full.rrd", sim[:10], params, "full")
        click.echo(f"sim approach 1280×720, {frames} frames, everything logged:")
        click.echo(f"  .rrd: {_mb(region)} a frame ({(tmpd / 'region.rrd').stat().st_size / 1e6:.1f} MB); "
                   f"--raw full: {_mb(full)} a frame (first 10 frames)")
        _breakdown(tmpd / "region.rrd", frames)
        _pipeline_alone(sim, params, repeats)
        _replays(tmpd / "region.rrd", repeats, baseline)
        clip_mb = _clip(tmpd / "region.rrd", tmpd / "clip.rrd")
        click.echo(f"  clip of the last 60 frames: {clip_mb:.1f} MB (its rows in chunks of many frames):")
        _replays(tmpd / "clip.rrd", repeats, baseline, logged=False)
        folder = _dataset(tmpd / "dataset", dataset_frames, seed)
        click.echo(f"live folder on a simulated dataset ({dataset_frames} frames, 200–450 mm, ±15°, 4 lightings):")
        ds = _record(tmpd / "folder.rrd", folder, params, "region")
        click.echo(f"  .rrd: {_mb(ds)} a frame ({(tmpd / 'folder.rrd').stat().st_size / 1e6:.1f} MB)")
        _replays(tmpd / "folder.rrd", repeats, baseline, logged=False)
    _context(sim[: min(60, frames)])


def _mb(total: int, n: int | None = None) -> str:
    return f"{total / 1e6:.3f} MB" if n is None else f"{total / n / 1e6:.3f} MB"


def _record(path: Path, frames: list[Any], params: Any, raw: str) -> int:
    """Bytes per frame of ``frames`` logged as ``live --save`` logs them."""
    from ..recording.blueprint import blueprint
    from ..recording.log import log_session
    from ..recording.recorder import live_items, record
    from ..recording.sinks import SinkOptions, open_session

    s = open_session(SinkOptions(save=path), "bench rrd", blueprint())
    try:
        log_session(s.rec, params, source="bench")
        record(live_items(frames), s.rec, params, raw=raw)
    finally:
        s.close()
    return path.stat().st_size // len(frames)


def _breakdown(path: Path, n: int) -> None:
    import collections
    import warnings

    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sizes: collections.Counter = collections.Counter()
        chunks = 0
        for chunk in RrdReader(str(path)).stream():
            sizes[chunk.entity_path] += chunk.to_record_batch().nbytes
            chunks += 1
    top = ", ".join(f"{k.lstrip('/')} {v / n / 1e3:.0f}" for k, v in sizes.most_common(6))
    click.echo(f"  decoded KB a frame: {top}; all {sum(sizes.values()) / n / 1e3:.0f}; {chunks} chunks")


_REPLAY_CHILD = r"""
import json, os, sys, time
from pathlib import Path
from ccs_viz.reading.rrd import open_recording
from ccs_viz.recording.recorder import record_recording
from ccs_viz.recording.sinks import SinkOptions, open_session
from ccs_viz.reports.diff import diff_runs
from ccs_viz.threads import set_opencv_threads
import cv2, rerun  # noqa: F401 - before the clock, as an older CLI had by then (this one: only for -o)

set_opencv_threads()
path, out = Path(sys.argv[1]), sys.argv[2]
t0, c0 = time.perf_counter(), os.times()
session = open_session(SinkOptions(save=Path(out)), "bench replay", None) if out else None
try:
    with open_recording(path) as rec:
        rec.require_frames()
        stats = record_recording(rec, None if session is None else session.rec, rec.params)
        recorded = rec.results()
finally:
    if session is not None:
        session.close()
seconds, c1 = time.perf_counter() - t0, os.times()
cpu = sum(c1[:4]) - sum(c0[:4])  # this process's threads and the vetting child's
diffs = diff_runs({s: r for s, r in recorded.items() if s in stats.results}, stats.results)
agree = all(d.agree for d in diffs) and len(diffs) > 0
print(json.dumps({"frames": stats.frames, "seconds": seconds, "cpu": cpu, "agree": agree}))
"""
"""A replay as ``ccs-viz replay S.rrd [-o out.rrd] --compare`` does it, timed from opening the
file to the last frame replayed and the recorded results read (the vet, every read, the
pipeline, the output file closed); the process's start-up and imports are not counted. Only
the API both this tree and an older one have, so ``--baseline TREE`` times the same code there."""


def _replays(path: Path, repeats: int, baseline: Path | None, logged: bool = True) -> None:
    """Replay frames/s of ``path``, median of ``repeats`` fresh processes each, interleaved:
    this tree opening the file for the first time and again (the file in the page cache; an
    older tree remembered its vet's verdict then), and ``baseline``'s code both ways; with no
    output and with ``-o``."""
    import os

    if baseline is not None and not _baseline_reads(path, baseline):
        baseline = None
    kinds = [("first open", "first"), ("opened again", "again")] + (
        [("baseline, first open", "base"), ("baseline, opened again", "base-again")] if baseline else [])
    outs = [("no output", "")] + ([("-o file", str(path.with_suffix(".replay.rrd")))] if logged else [])
    cache = Path(tempfile.mkdtemp(prefix="vet-again-", dir=path.parent))
    fps: dict[tuple[str, str], list[float]] = {}
    cpu: dict[tuple[str, str], list[float]] = {}
    agree = True
    for _ in range(repeats):
        for _, kind in kinds:
            for _, out in outs:
                again = kind.endswith("again")
                fresh = cache / kind if again else Path(tempfile.mkdtemp(prefix="vet-first-", dir=path.parent))
                env = {**os.environ, "CCS_VIZ_CACHE_DIR": str(fresh)}
                if kind.startswith("base"):
                    env["PYTHONPATH"] = str(baseline)
                if again and not fresh.exists():
                    fresh.mkdir()
                    _child_replay(path, "", env)  # opened once before the timed runs (an older tree's cache)
                got = _child_replay(path, out, env)
                agree &= got["agree"]
                fps.setdefault((kind, out), []).append(got["frames"] / got["seconds"])
                cpu.setdefault((kind, out), []).append(got["cpu"] * 1e3 / got["frames"])
    for label, kind in kinds:
        cells = "; ".join(f"{olabel} {statistics.median(fps[(kind, out)]):.0f} "
                          f"({statistics.median(cpu[(kind, out)]):.1f} ms CPU a frame)" for olabel, out in outs)
        click.echo(f"    replay frames/s, {label}{' (' + str(baseline) + ')' if kind == 'base' else ''}: {cells}")
    click.echo(f"    (median of {repeats} processes each, from opening the file to the results compared; "
               f"{'every replay agrees with the recording' if agree else 'REPLAYS DIFFER FROM THE RECORDING'})")


def _baseline_reads(path: Path, baseline: Path) -> bool:
    """Whether the older tree can replay this tree's recording at all: one that records
    parameters the older code does not know is refused there, rightly (it would not replay
    as recorded). Then say so and time this tree alone; the older tree's own ``ccs-viz bench
    rrd`` gives its figures on its own recordings of the same frames."""
    import os

    try:
        _child_replay(path, "", {**os.environ, "PYTHONPATH": str(baseline)})
    except click.ClickException as e:
        click.echo(f"    baseline ({baseline}) cannot replay this recording ({e.message.split(': ')[-1][:160]}); "
                   f"for its figures run `ccs-viz bench rrd` in that tree")
        return False
    return True


def _child_replay(path: Path, out: str, env: dict[str, str]) -> dict[str, Any]:
    import json
    import subprocess
    import sys

    # cwd: `python -c` puts the working folder first on the import path, where it would shadow
    # PYTHONPATH (a --baseline run from this tree's folder would time this tree's code)
    proc = subprocess.run([sys.executable, "-c", _REPLAY_CHILD, str(path.resolve()), out], env=env,
                          capture_output=True, text=True, cwd=path.parent)
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        raise click.ClickException(f"replay of {path} failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}")
    return json.loads(lines[-1])


def _pipeline_alone(frames: list[Any], params: Any, repeats: int) -> None:
    """The baseline of the same run: the pipeline (with the tracker) on the frames in memory."""
    from ..recording.recorder import live_items, record

    fps = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        stats = record(live_items(frames), None, params)
        fps.append(stats.frames / (time.perf_counter() - t0))
    click.echo(f"  the pipeline alone on these frames in memory: {statistics.median(fps):.0f} frames/s "
               f"(median of {repeats}; the replay's ceiling on this machine now)")


def _clip(path: Path, out: Path) -> float:
    from ..reading.clip import clip

    clip(path, out, "-60:")
    return out.stat().st_size / 1e6


def _dataset(folder: Path, n: int, seed: int) -> list[Any]:
    """A ``ccs-viz simulate`` dataset (random poses), read back through the folder source."""
    from click.testing import CliRunner

    from ..cli import cli
    from ..sources import open_source

    res = CliRunner().invoke(cli, ["simulate", str(folder), "--frames", str(n), "--seed", str(seed), "--quiet"])
    if res.exit_code != 0:
        raise click.ClickException(f"simulate failed: {res.output.strip()}")
    with open_source("folder", str(folder)) as src:
        return list(src)


def _context(frames: list[Any]) -> None:
    """JPEG (q as logged) against H.264 (libx264 through PyAV, a keyframe every 30 frames) of the
    same images at the size the context is stored (``CONTEXT_SCALES``): bytes and encoding
    milliseconds a frame."""
    import cv2

    from ..recording.log import CONTEXT_JPEG_QUALITY, CONTEXT_SCALES, context_image, encode_jpeg

    scale = CONTEXT_SCALES["region"]
    images = [context_image(f.image, scale) for f in frames]
    t0 = time.perf_counter()
    jpeg = [len(encode_jpeg(im)) for im in images]
    jpeg_ms = (time.perf_counter() - t0) * 1e3 / len(frames)
    blob = encode_jpeg(images[0])
    t0 = time.perf_counter()
    for _ in range(10):
        cv2.imdecode(__import__("numpy").frombuffer(blob, "uint8"), cv2.IMREAD_COLOR)
    dec_ms = (time.perf_counter() - t0) * 1e2
    h, w = images[0].shape[:2]
    click.echo(f"context image ({w}×{h}, 1/{scale} of the frame), {len(frames)} frames: JPEG q{CONTEXT_JPEG_QUALITY} "
               f"{statistics.median(jpeg) / 1e3:.0f} KB, "
               f"{jpeg_ms:.1f} ms to encode, {dec_ms:.1f} ms to decode a frame")
    try:
        import av
    except ImportError:
        click.echo("  H.264: PyAV not installed")
        return
    for preset, crf in (("ultrafast", 28), ("veryfast", 28)):
        codec = av.CodecContext.create("libx264", "w")
        codec.width, codec.height, codec.pix_fmt = w, h, "yuv420p"
        codec.time_base = __import__("fractions").Fraction(1, 30)
        codec.options = {"preset": preset, "crf": str(crf), "g": "30", "bf": "0", "tune": "zerolatency"}
        total = 0
        t0 = time.process_time()
        for k, im in enumerate(images):
            vf = av.VideoFrame.from_ndarray(im, format="bgr24").reformat(format="yuv420p")
            vf.pts = k
            total += sum(p.size for p in codec.encode(vf))
        total += sum(p.size for p in codec.encode(None))
        cpu = (time.process_time() - t0) * 1e3 / len(frames)
        click.echo(f"  H.264 {preset} crf {crf}, keyframe every 30: {total / len(frames) / 1e3:.0f} KB a frame, "
                   f"{cpu:.1f} ms CPU a frame to encode")
