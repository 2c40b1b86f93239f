"""``ccs-viz bench depth-smear``: the depth camera's smoothing σ, measured on a dataset's frames.

The rims' edge depth is fitted with the smear the depth camera puts on the face's narrow flat
tops (``rim_depth``), and the smear's width is the camera's (``Params.depth_smoothing_px``): a
wrong width biases the distance along the optical axis by about a millimetre per pixel at
arm's length. Each frame with depth and a trusted pose (the method's own: no ground truth is
needed, so a camera's own recordings of any inlet will do; ``--truth`` takes the truth's pose
instead) gives the σ its tops' profiles fit best (``rim_depth.smear_sigma_px``); their median
is the value to set. Not a unit test: it runs the pipeline on every frame.
"""

from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from .pose_budget import DISTANCE_BANDS


@click.command("depth-smear")
@click.argument("dataset", type=click.Path(file_okay=False, path_type=Path))
@click.option("--frames", type=click.IntRange(min=1), default=None, help="Only the first N frames.")
@click.option("--truth", is_flag=True, help="At the ground truth's pose, not the method's.")
@click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE", help="Parameter override (repeatable).")
def bench_depth_smear(dataset: Path, frames: int | None, truth: bool, overrides: tuple[str, ...]) -> None:
    """The depth camera's smoothing σ (px) the face's flat tops show, median over a dataset."""
    from ccs_pose.batch import load_frames, load_truths
    from ccs_pose.dataset import DatasetError
    from ccs_pose.params import Params
    from ccs_pose.pipeline import run
    from ccs_pose.rim_depth import smear_sigma_px

    from ..errors import UserError

    try:
        p = Params().with_overrides(list(overrides)) if overrides else Params()
        loaded = load_frames(dataset)[:frames]
        truths = load_truths(dataset, [n for n, _ in loaded]) if truth else {}
    except (DatasetError, ValueError, OSError) as e:
        raise UserError(str(e).splitlines()[0]) from None
    rows: list[tuple[float, float]] = []
    for name, frame in loaded:
        if isinstance(frame, DatasetError) or frame.depth_mm is None or frame.intrinsics.distorted:
            continue
        if truth:
            if name not in truths:
                continue
            R, t = np.asarray(truths[name]["R"], float), np.asarray(truths[name]["t_mm"], float)
        else:
            tr = run(frame, p)
            if not tr.ok or tr.pose is None:
                continue
            R, t = np.asarray(tr.pose.R, float), np.asarray(tr.pose.t_mm, float)
        sigma = smear_sigma_px(frame.depth_mm, frame.intrinsics, R, t)
        if sigma is not None:
            rows.append((float(np.ravel(t)[2]), sigma))
    if not rows:
        raise UserError(f"{dataset}: no frame with depth on the face's tops at a {'true' if truth else 'trusted'} pose")
    for line in summary_lines(np.array(rows), p.depth_smoothing_px):
        click.echo(line)


def summary_lines(rows: np.ndarray, current_px: float) -> list[str]:
    """Median and quartiles of the σ found, overall and by distance band, against the value set."""
    def line(what: str, s: np.ndarray) -> str:
        q1, med, q3 = np.percentile(s, [25, 50, 75])
        return f"  {what:18s} n {len(s):4d}  median {med:.2f} px  (quartiles {q1:.2f}-{q3:.2f})"

    out = ["depth camera's smoothing σ the face's flat tops show (rim_depth.smear_sigma_px)", line("all", rows[:, 1])]
    for lo, hi in DISTANCE_BANDS:
        sel = rows[(rows[:, 0] >= lo) & (rows[:, 0] < hi), 1]
        if len(sel):
            out.append(line(f"{lo:g}-{hi:g} mm" if math.isfinite(hi) else f">= {lo:g} mm", sel))
    med = float(np.median(rows[:, 1]))
    out += ["", f"depth_smoothing_px is {current_px:g}; this camera's: --set depth_smoothing_px={med:.2f}"]
    return out
