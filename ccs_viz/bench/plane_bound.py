"""``ccs-viz bench plane-bound``: does the face plane reach what the depth map allows?

On a simulated dataset, every frame's face plane is fitted where the TRUE pose puts the face
and the flange (so a pose error does not move the samples), and its tilt error is set beside
the Cramér–Rao bound of a plane through the same samples under the simulator's stereo noise
(``ccs_pose.sim.depth``: a disparity error of σ_d per pixel on average, on a grid ``COARSE`` px
wide interpolated bilinearly; σ_d from the frame's variant, 0.5 px otherwise):

* the trimmed least-squares fit (``depth_plane_corr_px=0``), and the σ it claims (the one
  the fusion with PnP weighs it by);
* the generalised least-squares fit in inverse depth (``plane.gls_normal``, correlated over ``COARSE``);
* the cell-mean fit in inverse depth (``plane.cell_normal``, cells ``COARSE`` wide: the default);
* the bound for the samples the fit kept, and for the face's alone (without the flange).

RMS of the whole tilt angle (deg); the claim as √trace of the normal's covariance, the 0.15°
floor not included. Not a unit test: about a tenth of a second a frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import click
import numpy as np

NODE_SIGMA = 1.5
"""The simulator's σ at a grid node over the mean pixel's (``sim.depth.stereo_depth``: bilinear
weights leave a pixel 4/9 of a node's variance on average, 1.5² · 4/9 = 1)."""
GRID_ORIGIN_PX = -4.5
"""Where the simulator's noise grid has its nodes (half-resolution grid with a one-cell border,
upsampled twice by ``cv2.resize``): u, v ≡ −4.5 mod 8."""
OWN_SHARE = 0.02
"""The bound's independent part of each pixel's error, as a share of a node's σ: the simulator
has none but float rounding and the second interpolation; a little keeps Σ invertible."""


def frame_terms(frame: Any, truth: Mapping[str, Any], cell_px: int) -> dict[str, float] | None:
    """One frame's tilt errors, claims and bounds (deg), or None without a face plane."""
    import cv2

    from ccs_pose.plane import fit_face_plane
    from ccs_pose.plane_bound import LevelPlane, tilt_bound
    from ccs_pose.sim.depth import BASELINE_MM, COARSE
    from ccs_pose.sim.variants import HOUSINGS

    R, t = np.asarray(truth["R"], float), np.ravel(np.asarray(truth["t_mm"], float))
    rv = cv2.Rodrigues(R)[0].ravel()
    sd = float((truth.get("variant") or {}).get("disparity_px") or 0.5)
    n_true = R[:, 2]

    def err(n: np.ndarray) -> float:
        return math.degrees(math.acos(min(1.0, abs(float(n @ n_true)))))

    def claim(cov: np.ndarray) -> float:
        return math.degrees(math.sqrt(max(float(np.trace(cov)), 0.0)))

    kw = dict(cell_px=cell_px, flange=True, cell_dof=True)
    ols = fit_face_plane(frame.depth_mm, frame.intrinsics, rv, t, **kw)
    gls = fit_face_plane(frame.depth_mm, frame.intrinsics, rv, t, corr_px=float(COARSE), **kw)
    cells = fit_face_plane(frame.depth_mm, frame.intrinsics, rv, t, window_px=float(COARSE), **kw)
    if ols is None or gls is None or cells is None or ols.samples is None:
        return None
    s = ols.samples[ols.samples[:, 3] == 1]
    px, lev = s[:, :2].T.astype(np.float64), s[:, 2].astype(np.int64)
    flange_z = HOUSINGS[(truth.get("variant") or {}).get("housing", "default")].flange_z
    true_plane = LevelPlane.from_normal(n_true, np.array([n_true @ t, n_true @ t + flange_z]))

    def bound(sel: np.ndarray) -> float:
        if np.count_nonzero(sel) < 10:
            return math.nan
        return claim(tilt_bound(px[:, sel], lev[sel], frame.intrinsics, true_plane, NODE_SIGMA * sd, BASELINE_MM,
                                COARSE, OWN_SHARE, GRID_ORIGIN_PX))

    return {"ols": err(ols.normal), "ols_claim": claim(ols.normal_cov), "gls": err(gls.normal),
            "cells": err(cells.normal),
            "bound": bound(np.ones(len(lev), bool)), "bound_face": bound(lev == 0),
            "cnr": float(truth.get("rim_cnr", math.nan)), "disparity": sd, "distance": float(t[2])}


BANDS: tuple[tuple[str, Callable[[Mapping[str, float]], bool]], ...] = (
    ("all", lambda r: True),
    ("CNR < 1", lambda r: r["cnr"] < 1), ("CNR 1-3", lambda r: 1 <= r["cnr"] < 3),
    ("CNR >= 3", lambda r: r["cnr"] >= 3), ("CNR >= 20", lambda r: r["cnr"] >= 20),
    ("distance < 300 mm", lambda r: r["distance"] < 300), ("distance 300-380", lambda r: 300 <= r["distance"] < 380),
    ("distance >= 380", lambda r: r["distance"] >= 380),
    ("disparity σ < 0.4 px", lambda r: r["disparity"] < 0.4),
    ("disparity σ 0.4-0.56", lambda r: 0.4 <= r["disparity"] < 0.56),
    ("disparity σ 0.56-1", lambda r: 0.56 <= r["disparity"] < 1.0),
    ("disparity σ >= 1", lambda r: r["disparity"] >= 1.0),
)


def summary_lines(rows: Sequence[Mapping[str, float]]) -> list[str]:
    """The table: per band, RMS of each term over its frames."""
    keys = ("ols", "ols_claim", "gls", "cells", "bound", "bound_face")
    out = ["face plane's tilt, RMS deg (fitted where the true pose puts the face):",
           f"  {'band':22s} {'n':>4s} {'LS err':>7s} {'claim':>7s} {'GLS err':>7s} {'cells':>7s} {'CRB':>7s}"
           f" {'CRB face':>8s}"]
    for label, sel in BANDS:
        band = [r for r in rows if sel(r)]
        if not band:
            continue
        vals = [math.sqrt(float(np.nanmean([r[k] ** 2 for r in band]))) for k in keys]
        out.append(f"  {label:22s} {len(band):4d} " + " ".join(f"{v:7.3f}" for v in vals[:5]) + f" {vals[5]:8.3f}")
    return out


@click.command("plane-bound")
@click.argument("dataset", type=click.Path(file_okay=False, path_type=Path))
@click.option("--frames", type=click.IntRange(min=1), default=None, help="Only the first N frames.")
@click.option("--every", type=click.IntRange(min=1), default=1, help="Only every N-th frame.")
def bench_plane_bound(dataset: Path, frames: int | None, every: int) -> None:
    """The face plane's tilt error against its Cramér–Rao bound on a simulated dataset's truth."""
    from ccs_pose.batch import load_frames, load_truths
    from ccs_pose.dataset import DatasetError, list_names
    from ccs_pose.params import Params

    from ..errors import UserError

    try:
        names = list_names(dataset)[::every][:frames]
        loaded = load_frames(dataset, names)
        truths = load_truths(dataset, names)
    except (DatasetError, ValueError, OSError) as e:
        raise UserError(str(e).splitlines()[0]) from None
    cell = Params().depth_noise_cell_px
    rows = []
    for name, frame in loaded:
        if isinstance(frame, DatasetError) or frame.depth_mm is None or frame.intrinsics.distorted:
            continue
        row = frame_terms(frame, truths[name], cell)
        if row is not None:
            rows.append(row)
    if not rows:
        raise UserError(f"{dataset}: no frame with a face plane and ground truth")
    for line in summary_lines(rows):
        click.echo(line)
