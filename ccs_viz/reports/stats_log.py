"""Evaluations and grid searches into a Rerun recording (``.rrd``).

Entity paths (one tree, for the logging and the blueprint):

- ``eval/table``: the terminal table (TextDocument);
- ``eval/<method>/group/<group>/centres_hist`` and ``.../circle_rate``: BarCharts (shares;
  groups ``all``, each condition, each subset such as ``LED``);
- ``eval/<method>/frame/{n_centres,n_points,error/<axis>,position_error_mm,rotation_error_deg}``:
  Scalars on the ``frame`` timeline (index of the frame in name order);
- ``tune/ge4``, ``tune/ge6``: Tensors (rows: second axis, columns: first axis);
- ``tune/curves/ge6/<row>``: Scalars on the ``<first axis> index`` timeline;
- ``plots/<name>``: the PNG figures as images.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from ccs_pose.metrics import AXES, Evaluation
from ccs_pose.tuning import Axis, CellScore, Selection

APP_ID = "ccs-viz-stats"


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in s) or "_"


def stats_recording(path: Path, name: str):
    """A recording streamed to ``path`` (parent folders created)."""
    import uuid

    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4())
    rec.save(str(path))
    rec.send_recording_name(name)
    return rec


def _log_figures(rec, figures: Mapping[str, np.ndarray]) -> None:
    import rerun as rr

    for name, img in figures.items():
        ok, png = cv2.imencode(".png", img)
        if ok:
            rec.log(f"plots/{name}", rr.EncodedImage(contents=png.tobytes(), media_type="image/png"), static=True)


def log_evaluation(rec, evaluations: Sequence[Evaluation], table: str, figures: Mapping[str, np.ndarray]) -> None:
    import rerun as rr

    rec.log("eval/table", rr.TextDocument(table), static=True)
    for ev in evaluations:
        root = f"eval/{_slug(ev.method)}"
        for g in ev.groups:
            base = f"{root}/group/{_slug(g.name)}"
            rec.log(f"{base}/centres_hist", rr.BarChart(np.asarray(g.centres_share, dtype=np.float64)), static=True)
            rates = np.array([g.circle_rate[c] for c in sorted(g.circle_rate)], dtype=np.float64)
            rec.log(f"{base}/circle_rate", rr.BarChart(rates, abscissa=np.arange(1, len(rates) + 1)), static=True)
        for i, s in enumerate(ev.frames):
            rec.set_time("frame", sequence=i)
            rec.log(f"{root}/frame/n_centres", rr.Scalars(float(s.n_centres)))
            rec.log(f"{root}/frame/n_points", rr.Scalars(float(s.n_points)))
            if s.error is not None:
                for a in AXES:
                    rec.log(f"{root}/frame/error/{a}", rr.Scalars(s.error[a]))
                rec.log(f"{root}/frame/position_error_mm", rr.Scalars(s.position_error_mm))
                rec.log(f"{root}/frame/rotation_error_deg", rr.Scalars(s.rotation_error_deg))
    _log_figures(rec, figures)
    rec.send_blueprint(_eval_blueprint(evaluations, list(figures)))


def _figure_views(names: Sequence[str]):
    import rerun.blueprint as rrb

    return rrb.Grid(*[rrb.Spatial2DView(origin=f"plots/{n}", name=n) for n in names], name="figures")


def _eval_blueprint(evaluations: Sequence[Evaluation], figure_names: Sequence[str]):
    import rerun.blueprint as rrb

    roots = [f"eval/{_slug(ev.method)}" for ev in evaluations]
    return rrb.Blueprint(rrb.Tabs(
        rrb.Horizontal(rrb.TextDocumentView(origin="eval/table", name="table"), _figure_views(figure_names),
                       column_shares=[2, 3], name="summary"),
        *[rrb.Grid(rrb.BarChartView(origin=f"{r}/group/all/centres_hist", name=f"{r}: centres per frame"),
                   rrb.BarChartView(origin=f"{r}/group/all/circle_rate", name=f"{r}: per-circle rate"),
                   rrb.TimeSeriesView(origin=f"{r}/frame/error", name=f"{r}: error per frame"),
                   rrb.TimeSeriesView(origin=f"{r}/frame", contents=[f"{r}/frame/n_centres", f"{r}/frame/n_points"],
                                      name=f"{r}: centres per frame"), name=r.split("/")[-1])
          for r in roots],
    ))


def log_tune(rec, axes: Sequence[Axis], cells: Sequence[CellScore], sel: Selection,
             matrices: Mapping[int, np.ndarray], table: str, figures: Mapping[str, np.ndarray]) -> None:
    """The ≥ k share matrices as tensors, the ≥ 6 curves as series, the table and the PNGs."""
    import rerun as rr

    rec.log("tune/table", rr.TextDocument(table), static=True)
    dims = [axes[1].name if len(axes) > 1 else "_", axes[0].name]
    for k, m in matrices.items():
        rec.log(f"tune/ge{k}", rr.Tensor(np.nan_to_num(m, nan=0.0), dim_names=dims, value_range=(0.0, 1.0)),
                static=True)
    m6 = matrices.get(6)
    if m6 is not None:
        timeline = f"{axes[0].name} index"
        rows = axes[1].values if len(axes) > 1 else ("all",)
        for j in range(m6.shape[1]):
            rec.set_time(timeline, sequence=j)
            for i, r in enumerate(rows):
                if np.isfinite(m6[i, j]):
                    rec.log(f"tune/curves/ge6/{_slug(str(r))}", rr.Scalars(float(m6[i, j])))
    _log_figures(rec, figures)
    import rerun.blueprint as rrb

    rec.send_blueprint(rrb.Blueprint(rrb.Tabs(
        rrb.Horizontal(rrb.TextDocumentView(origin="tune/table", name="grid"), _figure_views(list(figures)),
                       column_shares=[2, 3], name="summary"),
        rrb.Grid(rrb.TensorView(origin="tune/ge4", name=">= 4 share"),
                 rrb.TensorView(origin="tune/ge6", name=">= 6 share"),
                 rrb.TimeSeriesView(origin="tune/curves/ge6", name=">= 6 share curves"), name="grid"))))
