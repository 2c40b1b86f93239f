"""``ccs-viz live [SOURCE [ARG]]``: run the pipeline on a stream and log every stage to Rerun.

Parse, open the source and the sinks, run the shared loop, close: the sinks are closed
on every way out (end of stream, ``--frames``, Ctrl-C, a source error), so a saved
``.rrd`` is always complete.
"""

from __future__ import annotations

from pathlib import Path

import click

from ccs_pose.source_protocol import SourceError

from ..errors import UserError
from ..options import also_option, also_params, build_params, params_options
from ..recording.sinks import options_from, sink_options
from ..sources import KINDS
from ..threads import set_opencv_threads


@click.command("live")
@click.argument("source", type=click.Choice(KINDS), default="sim")
@click.argument("arg", required=False)
@click.option("--frames", type=click.IntRange(min=1), default=None, help="Stop after N frames.")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed of the simulator.")
@click.option("--depth-mm", type=float, default=None, help="Constant depth plane of a video source (mm).")
@click.option("--inject", metavar="FAULTS", default=None,
              help="Inject source faults, KIND@FRAME[:SECONDS] comma-separated: stall@30 (stops delivering: "
                   "the 1.25 s watchdog ends the session), delay@20:0.5, corrupt@10 (frame skipped with its "
                   "reason), timeout@40 (the driver's timeout ends it), resize@50 (resolution change ends it).")
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Detector (YOLOv8 ONNX) that supplies the rectangles, e.g. socket.onnx.")
@click.option("--raw", "raw", type=click.Choice(["region", "full"]), default="region", show_default=True,
              help="Raw inputs recorded exactly: where the pipeline reads them (small; the whole image for the "
                   "views as a half-resolution JPEG), or the whole image and depth (to run another detector on "
                   "the recording later; the views' JPEG at full resolution).")
@click.option("--snapshot", "snapshot_s", type=click.FloatRange(min=0.1), default=None, metavar="SECONDS",
              help="Keep the last SECONDS in memory and write a recording around each failing frame and on "
                   "SIGUSR1 (rosbag2's snapshot mode); without --save nothing else is written.")
@click.option("--snapshot-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder of the snapshot recordings (default: recordings/).")
@params_options
@also_option
@click.option("--robot", "robot_spec", default=None, metavar="sim|dataset|xarm:IP|none",
              help="The arm beside the camera, drawn under robot/ (read only: it never moves the arm). "
                   "Default: sim for 'sim approach', dataset for a folder with NAME_robot.json.")
@click.option("--hand-eye", "hand_eye_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Camera → TCP calibration (ccs-viz handeye --json): the socket in the robot's base frame.")
@sink_options
def live(source: str, arg: str | None, frames: int | None, seed: int, depth_mm: float | None, inject: str | None,
         model: Path | None, raw: str, snapshot_s: float | None, snapshot_dir: Path | None, method: str | None,
         params_file: Path | None, overrides: tuple[str, ...], also: str | None, robot_spec: str | None,
         hand_eye_path: Path | None, **sink_kw: object) -> None:
    """Log every stage of every frame of SOURCE to Rerun (default: the simulator).

    \b
    SOURCE ARG:
      sim [approach|random|protocol]   simulated robot approach (default), random poses, thesis protocol
      zed [FILE.svo]                   ZED camera, or a recorded .svo
      realsense [SERIAL|FILE.bag]      RealSense camera, or a recorded .bag/.db3
      folder DATASET                   a dataset folder played as a stream
      video FILE|INDEX                 a video file or camera index (depth: --depth-mm, or none)

    With no sink option, spawns the viewer when there is a display, else saves into
    recordings/ and prints the path (with --snapshot: only the snapshots are written).
    Ctrl-C stops after the current frame; the file is complete. A frame the writer cannot
    log in time is dropped from the recording (never from the pipeline) and counted.
    """
    from ..recording.blueprint import blueprint
    from ..recording.log import log_session
    from ..recording.recorder import graceful_stop, record_source
    from ..recording.sinks import check_writable, open_session
    from ..recording.snapshot import DEFAULT_DIR, Snapshots, on_sigusr1
    from ..sources import open_source

    params = build_params(method, params_file, overrides)
    if snapshot_dir is not None and snapshot_s is None:
        raise UserError("--snapshot-dir is the folder of --snapshot's recordings; add --snapshot SECONDS")
    if snapshot_s is not None:
        check_writable((snapshot_dir or DEFAULT_DIR) / "snapshot.rrd")  # before any source or sink is open
    set_opencv_threads()
    opts = options_from(**sink_kw)
    src = _open(open_source, source, arg, frames, depth_mm, seed, model, inject)
    src = _with_robot(src, robot_spec, source, arg, seed)  # robot hook (#22)
    if hand_eye_path is not None and not hasattr(src, "robot"):
        src.close()
        raise UserError("--hand-eye needs the robot's pose beside every frame: add --robot xarm:IP (or sim, dataset)")
    name = f"live {src.name}"
    try:
        session = (open_session(opts, name, blueprint(robot=hasattr(src, "robot")))
                   if opts.any or snapshot_s is None else None)
    except BaseException:
        src.close()
        raise
    snaps = None
    if snapshot_s is not None:
        snaps = Snapshots(snapshot_s, snapshot_dir or DEFAULT_DIR, params, src.name, blueprint(),
                          echo=lambda line: click.echo(line, err=True))
        click.echo(f"snapshot: keeping the last {snapshot_s:g} s in memory; a recording around each failing frame "
                   f"(and on SIGUSR1) goes into {snaps.folder}/", err=True)
    for line in session.where if session else []:
        click.echo(line, err=True)
    try:
        try:
            if session is not None:
                log_session(session.rec, params, source=src.name)
            on_frame = None
            if hasattr(src, "robot") and session is not None:  # robot hook (#22)
                from ..recording.robot_session import RobotLogger

                on_frame = RobotLogger(session.rec, src, hand_eye_path)
            with graceful_stop() as stop, on_sigusr1(snaps):
                stats = record_source(src, session.rec if session else None, params, max_frames=frames, stop=stop,
                                      also=also_params(also, params),
                                      room=session.out_of_room if session else None,
                                      durable_file=session.file if session else None, keep_results=False,
                                      on_item=snaps.see if snaps else None, on_frame=on_frame, raw=raw)
        except SourceError as e:  # the source broke mid-stream: what was logged stays, the file is closed
            raise UserError(f"{src.name}: {e}") from None
        finally:
            src.close()
            if snaps is not None:
                snaps.close()
        end = getattr(src, "end_reason", None)
        click.echo(stats.summary() + (f"; source: {end}" if end and not stats.interrupted else ""), err=True)
        skipped = getattr(src, "errors", [])
        if skipped:
            click.echo(skipped_line(skipped), err=True)
        if snaps is not None:
            click.echo(snaps.summary(), err=True)
        if session is not None and session.file is not None:
            click.echo(f"recording: {session.file}")
        if session is not None:
            session.serve_until_interrupted()
    finally:
        if session is not None:
            session.close()
    if stats.stopped:
        raise UserError(stats.stopped_message(session.file if session else None))


def skipped_line(errors: list, show: int = 3) -> str:
    """'skipped 3 frames the source could not read: 0003 (why); ...': the status log has them all."""
    listed = "; ".join(f"{e.name} ({e.reason})" for e in errors[:show])
    more = f"; {len(errors) - show} more in the recording's log/status" if len(errors) > show else ""
    return f"skipped {len(errors)} frame{'s' if len(errors) != 1 else ''} the source could not read: {listed}{more}"


def _with_robot(src, spec: str | None, kind: str, arg: str | None, seed: int):
    """The source with the robot read beside every frame (``sources.robot``), or as it is."""
    from ..sources.robot import RobotTap, default_robot, open_robot

    try:
        robot = open_robot(spec if spec is not None else default_robot(kind, arg), seed=seed, kind=kind, arg=arg)
    except SourceError as e:
        src.close()
        raise UserError(str(e)) from None
    return src if robot is None else RobotTap(src, robot)


def _open(open_source, kind: str, arg: str | None, frames: int | None, depth_mm: float | None, seed: int,
          model: Path | None, inject: str | None = None):
    """The source (wrapped with the detector when ``--model`` is given); errors as one line."""
    try:
        src = open_source(kind, arg, frames=frames, depth_mm=depth_mm, seed=seed, inject=inject)
    except SourceError as e:
        raise UserError(str(e)) from None
    if model is None:
        return src
    from ccs_pose.detector import DetectorError, YoloDetector, with_detector

    try:
        return with_detector(src, YoloDetector(model))
    except DetectorError as e:
        src.close()
        raise UserError(str(e)) from None
