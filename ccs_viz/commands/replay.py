"""``ccs-viz replay SESSION.rrd``: re-run the pipeline on a recording's raw inputs.

The raw inputs are read back with rerun-sdk's reader, the recorded ``Params`` are the
starting point (``--set``/``--method``/``--params`` override them), and the new run is
logged with the same layout (``-o new.rrd`` or a viewer), so the two can be opened side
by side. ``--compare`` then prints what changed and exits 1 when the runs differ.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ccs_pose import __version__

from ..errors import UserError
from ..options import also_option, also_params, build_params, params_options, tolerance_options
from ..recording.sinks import options_from, sink_options
from ..reports.diff import AgreementTolerance
from ..threads import set_opencv_threads


@click.command("replay")
@click.argument("session_file", metavar="SESSION.rrd|DIR", type=click.Path(path_type=Path))
@params_options
@also_option
@sink_options
@click.option("--compare", "compare_runs", is_flag=True,
              help="Compare the new run with the recorded one; exit 1 when they differ.")
@click.option("--all", "show_all", is_flag=True, help="With --compare: list every frame, not only the first 40.")
@click.option("--no-log", "no_log", is_flag=True,
              help="With --compare: compare only; log the new run nowhere (no viewer, no file).")
@tolerance_options
def replay(session_file: Path, method: str | None, params_file: Path | None, overrides: tuple[str, ...],
           also: str | None, compare_runs: bool, show_all: bool, no_log: bool, tol_mm: float, tol_deg: float,
           tol_px: float, **sink_kw: object) -> None:
    """Re-run SESSION.rrd with its recorded parameters (or overrides) and log a new recording.

    SESSION.rrd may be a folder with --compare: every recording in it is replayed and compared
    (the same overrides for each), one row per recording; exit 1 when any differs.
    """
    if no_log:
        _check_no_log(compare_runs, also, sink_kw)
    if session_file.is_dir():
        _replay_folder(session_file, method, params_file, overrides, compare_runs, also,
                       AgreementTolerance(tol_mm, tol_deg, tol_px), sink_kw)
        return
    from ..reading.rrd import open_recording
    from ..recording.recorder import graceful_stop, record_recording
    from ..runtime import runtime, runtime_note

    with open_recording(session_file) as recording:
        recording.require_frames()
        _check_output(session_file, sink_kw.get("save"))
        params = build_params(method, params_file, overrides, base=recording.params)
        set_opencv_threads()
        if recording.version != __version__:
            click.echo(f"note: recorded with ccs-viz {recording.version}, replaying with {__version__}", err=True)
        note = runtime_note(recording.runtime, runtime(), "recorded → replaying")
        if note:
            click.echo(f"note: {note}", err=True)
        changed = _changed(recording.params, params)
        name = f"replay {session_file.name}" + (f" ({changed})" if changed else "")
        session = _Unlogged() if no_log else _logged(sink_kw, name)  # --no-log: Rerun is never imported
        for line in session.where:
            click.echo(line, err=True)
        try:
            if session.rec is not None:
                from ..recording.log import log_session

                log_session(session.rec, params, source=f"replay:{session_file.name}",
                            note=f"replay of {session_file.name}" + (f" with {changed}" if changed else ""))
            with graceful_stop() as stop:
                stats = record_recording(recording, session.rec, params, stop=stop, also=also_params(also, params),
                                         room=session.out_of_room)
            if stats.frames == 0 and not stats.interrupted:
                raise UserError(f"{session_file}: no complete frame to replay "
                                f"({recording.incomplete} incomplete)")
            if recording.damage is not None:
                click.echo(f"{session_file}: {recording.damage}", err=True)
            for reason in recording.skipped[:3]:  # frames whose recorded values do not make a frame
                click.echo(f"skipped: {reason}", err=True)
            if len(recording.skipped) > 3:
                click.echo(f"skipped {len(recording.skipped) - 3} more frames", err=True)
            if recording.truncated_at is not None:
                click.echo(f"{session_file}: file truncated at byte {recording.truncated_at}: recovered "
                           f"{stats.frames} complete frames, dropped {recording.incomplete} incomplete", err=True)
            click.echo(f"replayed {stats.summary()}"
                       + (f" with {changed}" if changed else " with the recorded parameters"), err=True)
            if session.file is not None:
                click.echo(f"recording: {session.file}")
            tol = AgreementTolerance(tol_mm, tol_deg, tol_px)
            differ = _compare(recording.results(), stats.results, tol, show_all) if compare_runs else False
            session.serve_until_interrupted()
        finally:
            session.close()
    if stats.stopped:
        raise UserError(stats.stopped_message(session.file))
    if differ:
        sys.exit(1)


def _replay_folder(folder: Path, method: str | None, params_file: Path | None, overrides: tuple[str, ...],
                   compare_runs: bool, also: str | None, tol: AgreementTolerance, sink_kw: dict) -> None:
    """``replay DIR --compare``: the folder's recordings as a regression suite (``ccs_viz.reading.replay_dir``)."""
    from ..reading.replay_dir import recordings_in, replay_folder, summary, table

    if not compare_runs:
        raise UserError(f"{folder}: a folder is replayed with --compare (a table of which recordings agree)")
    given = [k for k, v in sink_kw.items() if k not in ("web_port", "grpc_port", "bind") and v not in (None, False)]
    if also is not None or given:
        raise UserError(f"{folder}: a folder's replays are compared, not logged; drop --also and the sink options")
    build_params(method, params_file, overrides)  # a bad --set is one error up front, not one per file
    set_opencv_threads()
    click.echo(f"replaying {len(recordings_in(folder))} recordings in {folder}", err=True)
    rows = replay_folder(folder, lambda base: build_params(method, params_file, overrides, base=base), tol,
                         on_row=lambda r: click.echo(f"  {r.name}: {r.word}", err=True))
    click.echo(table(rows))
    click.echo(summary(rows))
    if not all(r.agree for r in rows):
        sys.exit(1)


def _logged(sink_kw: dict, name: str):
    """The session the replay logs to (a file, a viewer), with the layout."""
    from ..recording.blueprint import blueprint
    from ..recording.sinks import open_session

    return open_session(options_from(**sink_kw), name, blueprint())


class _Unlogged:
    """``--no-log``: the session a replay logs nowhere (``record`` with no recording logs nothing)."""

    rec = None
    file = None
    where: tuple[str, ...] = ()
    out_of_room = None

    def serve_until_interrupted(self) -> None:
        pass

    def close(self) -> None:
        pass


def _check_no_log(compare_runs: bool, also: str | None, sink_kw: dict) -> None:
    """``--no-log`` only with ``--compare`` (else the replay would show nothing) and no sink."""
    if not compare_runs:
        raise UserError("--no-log: a replay that logs nowhere is for --compare (a table of what changed)")
    given = [k for k, v in sink_kw.items() if k not in ("web_port", "grpc_port", "bind") and v not in (None, False)]
    if also is not None or given:
        raise UserError("--no-log logs the new run nowhere; drop --also and the sink options")


def _check_output(session_file: Path, out: object) -> None:
    """``-o`` must not name the recording being replayed: the new run would replace it."""
    if isinstance(out, Path) and out.exists() and out.samefile(session_file):
        raise UserError(f"{out}: that is the recording being replayed; write the new run to another file")


def _compare(recorded: dict, replayed: dict, tol: AgreementTolerance, show_all: bool) -> bool:
    """Print the per-frame table of the recorded run against the replay; True when they differ."""
    from ..reports.diff import diff_runs, summary, table

    diffs = diff_runs({s: r for s, r in recorded.items() if s in replayed}, replayed, tol)
    click.echo(table(diffs, None if show_all else 40))
    click.echo(summary(diffs))
    return any(not d.agree for d in diffs)


def _changed(old, new) -> str:
    """``gamma=0.3, method=robust``: the parameters that differ from the recording's."""
    a, b = old.to_dict(), new.to_dict()
    return ", ".join(f"{k}={b[k]}" for k in b if a.get(k) != b[k])
