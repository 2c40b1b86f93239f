"""The default layout: the whole pipeline of one frame visible at a glance.

Top: the left image with the detector's boxes (a tab holds the raw depth), the ellipse
overlay on the gray crop, and the six stage images as a 3 × 2 grid. Bottom: the 3-D view
(point cloud, camera frustum, socket model under its PnP pose), the time series and the
per-frame status log. Every origin is a path from ``ccs_viz.recording.paths``.
"""

from __future__ import annotations

from typing import Any

from . import paths

EYE_M = (-0.2, -0.15, -0.05)
"""Default 3-D eye: above and left of the camera, a little ahead of it (camera frame: x right, y down,
z forward), so that the socket (cloud, model, axes) and the camera frustum are both in view."""
LOOK_AT_M = (0.0, 0.0, 0.30)
"""Where the socket usually is during an approach."""


def _log_columns() -> Any:
    """frame, level and the status line; the entity path is always the same, so hidden."""
    import rerun.blueprint as rrb
    from rerun.blueprint.encodings import TextLogColumn, TextLogColumnKind

    return rrb.TextLogColumns(text_log_columns=[TextLogColumn(TextLogColumnKind.LogLevel),
                                                TextLogColumn(TextLogColumnKind.Body),
                                                TextLogColumn(TextLogColumnKind.EntityPath, visible=False)])


def _robot_series(robot: bool) -> list[Any]:
    """The robot's time series (``ccs_viz.recording.robot_log``): the socket in the base frame must stand still."""
    if not robot:
        return []
    import rerun.blueprint as rrb

    return [rrb.TimeSeriesView(origin="robot/series/socket_base_mm", name="socket in base (mm)"),
            rrb.TimeSeriesView(origin="robot/series/joints_deg", name="joints (°)"),
            rrb.TimeSeriesView(origin="robot/series/unreachable_roll_deg", name="unreachable roll (°)")]


def blueprint(robot: bool = False) -> Any:
    """The layout; ``robot``: a tab beside the 3-D view with the arm in its base frame (``robot/``)."""
    import rerun.blueprint as rrb

    stages = [rrb.Spatial2DView(origin=path, contents="$origin", name=name)
              for name, path in paths.STAGES.items()]
    series = rrb.Tabs(
        rrb.TimeSeriesView(origin="series", contents=[paths.POSITION["x"], paths.TRACKED["x"], paths.OTHER_SERIES["x"]],
                           name="distance x (mm)"),
        rrb.TimeSeriesView(origin="series/position_mm", contents=[paths.POSITION["y"], paths.POSITION["z"]],
                           name="offset y, z (mm)"),
        rrb.TimeSeriesView(origin="series/rotation_deg", name="angles (°)"),
        rrb.TimeSeriesView(origin="series/quality", name="centres, reprojection"),
        rrb.TimeSeriesView(origin="series/tracked", name="tracked pose"),
        rrb.TimeSeriesView(origin="series/other", name="second method (--also)"),
        rrb.TimeSeriesView(origin=paths.STAGE_MS, name="stage ms"),
        *_robot_series(robot),
        name="series",
    )
    top = rrb.Horizontal(
        rrb.Tabs(
            rrb.Spatial2DView(origin=paths.IMAGE, name="left image + boxes"),
            rrb.Spatial2DView(origin=paths.DEPTH_VIEW, contents="$origin", name="depth (¼ res.)"),
        ),
        rrb.Spatial2DView(origin=paths.OVERLAY, name="ellipses (crop)"),
        rrb.Grid(*stages, grid_columns=3, name="stages"),
        column_shares=[3, 2, 3],
    )
    eye = rrb.EyeControls3D(position=EYE_M, look_target=LOOK_AT_M, eye_up=(0.0, -1.0, 0.0))
    world = rrb.Spatial3DView(origin=paths.WORLD, name="3-D (camera frame, m)", eye_controls=eye)
    bottom = rrb.Horizontal(
        rrb.Tabs(world, rrb.Spatial3DView(origin="robot", name="robot (base frame, m)")) if robot else world,
        series,
        rrb.Vertical(
            rrb.TextLogView(origin=paths.STATUS_LOG, name="status", columns=_log_columns()),
            rrb.Tabs(rrb.TextDocumentView(origin=paths.RESULT, name="result"),
                     rrb.TextDocumentView(origin=paths.NOTES, name="why (method notes)")),
            row_shares=[1, 1],
        ),
        column_shares=[3, 3, 2],
    )
    return rrb.Blueprint(
        rrb.Vertical(top, bottom, row_shares=[5, 4]),
        rrb.TimePanel(timeline="frame", state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        auto_views=False,
    )
