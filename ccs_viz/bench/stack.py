"""``ccs-viz bench stack``: temporal averaging of the crop on a still, dark socket.

A simulated still sequence (``simulate --trajectory still``: holds of 30 frames at one pose,
each frame its own noise) at the dark lighting, boxes on every frame, run through the live
loop (``recording.recorder.record``, tracker and stacker as a live session has them) once
with each frame alone (``stack_frames=1``) and once stacked; each run is scored against the
truth, and the stacked run is run a second time to show it reproduces itself exactly (what
a replay of its recording does). Beside them, the ideal observer's bound
(``ccs_pose.visibility``) on each frame alone and on the mean of the still frames a stack holds.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import click


@click.command("stack")
@click.option("--frames", "n", type=click.IntRange(min=2), default=120, show_default=True,
              help="Frames (holds of 30 at one pose).")
@click.option("--seed", type=int, default=5, show_default=True)
@click.option("--stack-frames", type=click.IntRange(min=2, max=64), default=8, show_default=True,
              help="Frames averaged when still (the parameter stack_frames).")
@click.option("--family", default="default", show_default=True, help="Variation family of the frames.")
@click.option("--dataset", type=click.Path(file_okay=False, exists=True, path_type=Path), default=None,
              help="Run this still sequence (frames in name order) instead of simulating one.")
def bench_stack(n: int, seed: int, stack_frames: int, family: str, dataset: Path | None) -> None:
    """Each frame alone against the crop averaged while still: centres, poses, gross, ms a frame."""
    from ccs_pose.sim import simulate_dataset

    with tempfile.TemporaryDirectory(prefix="ccs-bench-stack-") as tmp:
        folder = dataset
        if folder is None:
            folder = Path(tmp) / "still"
            simulate_dataset(folder, n, seed, conditions=["dark"], trajectory="still", boxes_always=True,
                             families=[family])
        alone = _run(folder, 1)
        stacked = _run(folder, stack_frames)
        again = _run(folder, stack_frames)
        bounds = {k: _bound(folder, k) for k in (1, stack_frames)}
    for label, (ev, ms, _) in (("alone", alone), (f"stacked {stack_frames}", stacked)):
        a = ev.overall
        click.echo(f"{label:>12}: {a.n_frames} frames  >= 4 {100 * a.share_at_least(4):5.1f} %  "
                   f">= 6 {100 * a.share_at_least(6):5.1f} %  all 8 {100 * a.share_at_least(8):5.1f} %  "
                   f"pose {100 * a.share_pose:5.1f} %  gross {100 * a.share_gross_of_frames:4.1f} %  "
                   f"median {ms:.2f} ms/frame")
    for k, b in bounds.items():
        click.echo(f"ideal observer, {'each frame alone' if k == 1 else f'the mean of the last {k} still frames'}: "
                   f"all 8 visible on {100 * b['all8']:5.1f} %  >= 6 {100 * b['ge6']:5.1f} %  "
                   f"shroud {100 * b['c10']:5.1f} %")
    same = _untimed(stacked[2]) == _untimed(again[2])
    click.echo(f"stacked run reproduced exactly by a second run: {'yes' if same else 'NO'}")


def _bound(folder: Path, k: int) -> dict[str, float]:
    """The ideal observer's bound (``ccs_pose.visibility``) on each frame averaged with the up to
    k − 1 frames before it that show the socket at the same true pose (what a stack of k can hold)."""
    import cv2
    import numpy as np

    from ccs_pose.batch import load_truths
    from ccs_pose.dataset import _image_path, read_image
    from ccs_pose.params import Params
    from ccs_pose.visibility import circle_steps, summary

    truths = load_truths(folder)
    names = sorted(truths)
    grays: list[np.ndarray] = []
    steps = []
    for i, name in enumerate(names):
        g = cv2.cvtColor(read_image(_image_path(folder, name)), cv2.COLOR_BGR2GRAY).astype(np.float32)
        before = truths[names[i - 1]] if i else {}
        same = truths[name]["R"] == before.get("R") and truths[name]["t_mm"] == before.get("t_mm")
        grays = (grays if same else [])[-(k - 1):] + [g] if k > 1 else [g]
        steps.append(circle_steps(np.mean(grays, axis=0), truths[name], Params().dark_smoothed_contrast))
    return summary(steps)


def _untimed(results: list[dict]) -> str:
    """The results as JSON without their timings (the only part a second run may change)."""
    return json.dumps([{k: v for k, v in r.items() if k != "timings_ms"} for r in results], sort_keys=True)


def _run(folder: Path, stack_frames: int):  # noqa: ANN202 - (Evaluation, median ms, results)
    import numpy as np

    from ccs_pose.batch import load_frames, load_truths
    from ccs_pose.metrics import evaluate
    from ccs_pose.params import Params

    from ..recording.recorder import record

    p = Params(stack_frames=stack_frames)
    frames = [f for _, f in load_frames(folder)]
    times: list[float] = []

    def items():
        for seq, frame in enumerate(frames):
            times.append(time.perf_counter())
            yield seq, frame, seq * 33_333_333

    stats = record(items(), None, p)
    times.append(time.perf_counter())
    results = [stats.results[k] for k in sorted(stats.results)]
    ms = float(np.median(np.diff(times))) * 1e3
    return evaluate(results, load_truths(folder), method="robust"), ms, results
