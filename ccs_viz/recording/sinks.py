"""Where a session's recording goes: a spawned viewer, a file, the web viewer, a remote viewer.

Any combination may be given. With none, a machine with a display spawns the native
viewer; a headless one (no ``DISPLAY``/``WAYLAND_DISPLAY``) saves into ``recordings/``
and says where. ``close()`` flushes and disconnects, which writes the file's footer: a
session that ends (frames exhausted, ``--frames`` reached, Ctrl-C) leaves a complete file.
"""

from __future__ import annotations

import errno
import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

from ..errors import UserError
from . import paths
from .network import DEFAULT_BIND
from .paths import APPLICATION_ID

WRITE_FOOTER = False
"""Rerun's file sink keeps every chunk's manifest entry in memory until it writes them as the
file's footer at the end: measured 66 KB a frame (382 MB after 1,600 frames against 325 MB
without), the resident-memory growth of long sessions. Without it the file is the same valid
recording (Rerun's reader and the viewer read it whole, ``ccs-viz replay`` replays it, a cut
copy still recovers); ``rerun rrd optimize`` adds a footer afterwards for random access."""
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=error")
"""Rerun's warning on every footer-less file sink, once per session, says what ``WRITE_FOOTER``
says; read when rerun starts, so set before it is imported (the commands import it lazily)."""

ROOM_FRAMES = 20
"""A session stops when fewer than this many frames (raw size) fit on its file's disk (what the
writer's queue and Rerun's may still hold) ..."""
ROOM_SPARE_BYTES = 16 * 2**20
"""... plus this much for the footer and whatever else writes there."""
SERVER_MEMORY_LIMIT = "512MiB"
"""What the gRPC server (``--serve-web``, and the spawned viewer's own) keeps for viewers that
connect late: past it the oldest data is dropped (static data never), so a session of hours
holds the last minutes and the process's memory stays bounded. Rerun's default is 1 GiB."""
VIEWER_MEMORY_LIMIT = "25%"
"""What the spawned viewer may use of the machine's memory before it drops the oldest data
(Rerun's default is 75 %: a robot computer has other work to do)."""
DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090


@dataclass(frozen=True)
class SinkOptions:
    """What the command line asked for."""

    spawn: bool = False
    save: Path | None = None
    serve_web: bool = False
    connect: str | None = None
    web_port: int = DEFAULT_WEB_PORT
    grpc_port: int = DEFAULT_GRPC_PORT
    bind: str = DEFAULT_BIND
    """The address --serve-web / --spawn listen on (``ccs_viz.recording.network``): loopback unless --bind."""

    @property
    def any(self) -> bool:
        return self.spawn or self.save is not None or self.serve_web or self.connect is not None


@dataclass
class Session:
    """An open recording stream and a description of where it goes."""

    rec: Any
    where: list[str] = field(default_factory=list)
    file: Path | None = None
    serving: bool = False
    web: Any = None
    """The web viewer's child process (``network.WebViewer``), stopped by ``close()``."""

    def close(self) -> None:
        """Flush everything and close the sinks (writes the .rrd footer, stops a web server).

        A viewer that went away mid-session cannot take the rest: the file is still
        completed, and the loss is one line.
        """
        try:
            if self.file is not None:
                import rerun as rr

                self.rec.send_property(paths.END_PROPERTY, rr.AnyValues(closed=True))
            self.rec.flush(timeout_sec=30.0)
        except RuntimeError as e:
            self.rec.disconnect()
            raise UserError(f"not every frame reached its sink ({str(e).splitlines()[0]})"
                            + (f"; {self._file_state()}" if self.file else "")) from None
        finally:
            if self.web is not None:
                self.web.close()
        self.rec.disconnect()

    def _file_state(self) -> str:
        from ..reading.rrd import is_complete

        assert self.file is not None
        if is_complete(self.file):
            return f"{self.file} is complete"
        return f"{self.file} is cut short (ccs-viz replay recovers its complete frames)"

    def out_of_room(self, frame_bytes: int) -> str | None:
        """Why the session must stop now to keep its file whole (the disk is nearly full), or None.

        A full disk in mid-write cuts the file at some byte, and every later frame is lost
        while the pipeline runs on; stopping while ``ROOM_FRAMES`` more frames (what Rerun's
        writer may still hold) and the file's footer fit leaves a complete file instead.
        frame_bytes: the raw bytes of one frame (image and depth), more than it takes in the file.
        """
        if self.file is None:
            return None
        try:
            free = shutil.disk_usage(self.file.parent).free
        except OSError:
            return None
        need = ROOM_FRAMES * frame_bytes + ROOM_SPARE_BYTES
        if free >= need:
            return None
        return (f"{free / 2**20:.0f} MB left on the disk of {self.file}, "
                f"under the {need / 2**20:.0f} MB a session keeps free")

    def serve_until_interrupted(self) -> None:
        """With ``--serve-web``, keep serving the finished session until Ctrl-C; else return at once.

        The data lives in this process's gRPC server, which ``close()`` shuts down.
        """
        import click

        if not self.serving:
            return
        self.rec.flush(timeout_sec=60.0)
        click.echo("session done; still serving it to the web viewer - Ctrl-C to quit", err=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in ("darwin", "win32")


def default_file(folder: Path = Path("recordings")) -> Path:
    return folder / time.strftime("session-%Y%m%d-%H%M%S.rrd")


def resolve(opts: SinkOptions) -> SinkOptions:
    """Fill in the default sink: spawn with a display, else a file in ``recordings/``."""
    if opts.any:
        return opts
    if has_display():
        return SinkOptions(spawn=True, web_port=opts.web_port, grpc_port=opts.grpc_port, bind=opts.bind)
    return SinkOptions(save=default_file(), web_port=opts.web_port, grpc_port=opts.grpc_port, bind=opts.bind)


def _check_listening(url: str) -> None:
    """Fail in one line, before the session starts, when nothing listens at a --connect URL."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url.replace("rerun+", "", 1).replace("rerun://", "https://", 1))
    host, port = parts.hostname or "127.0.0.1", parts.port or (443 if parts.scheme == "https" else 9876)
    try:
        socket.create_connection((host, port), timeout=3.0).close()
    except OSError as e:
        raise UserError(f"no Rerun viewer listening at {url} ({e.strerror or e}); start one with "
                        f"`rerun --port {port}` or use --spawn / --save") from None


def open_session(opts: SinkOptions, name: str, blueprint: Any) -> Session:
    """A new recording (own id, never the global one) with the requested sinks attached."""
    import rerun as rr

    from . import network

    opts = resolve(opts)
    bind = network.parse_bind(opts.bind)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
    rec.send_recording_name(name)
    sinks: list[Any] = []
    session = Session(rec)
    if opts.save is not None:
        path = Path(opts.save)
        if path.suffix != ".rrd":
            raise UserError(f"{path}: a recording file must end in .rrd")
        check_writable(path)
        sinks.append(rr.FileSink(str(path), write_footer=WRITE_FOOTER))
        session.file = path
        session.where.append(f"saving to {path}")
    if opts.spawn:
        if not has_display():
            raise UserError("--spawn needs a display (DISPLAY is not set); use --serve-web or --save FILE.rrd")
        # rr.spawn() cannot choose the address (it binds 0.0.0.0)
        network.spawn_viewer(bind, opts.grpc_port, SERVER_MEMORY_LIMIT, VIEWER_MEMORY_LIMIT)
        url = f"rerun+http://{network.connect_host(bind)}:{opts.grpc_port}/proxy"
        _check_listening(url)
        sinks.append(rr.GrpcSink(url))
        session.where.append("viewer spawned")
    if opts.connect is not None:
        if not opts.connect.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise UserError(f"--connect expects rerun+http://HOST:PORT/proxy, got {opts.connect!r}")
        _check_listening(opts.connect)
        sinks.append(rr.GrpcSink(opts.connect))
        session.where.append(f"streaming to {opts.connect}")
    if opts.serve_web:
        sinks.append(rr.GrpcServerSink(bind_ip=bind, port=opts.grpc_port, server_memory_limit=SERVER_MEMORY_LIMIT))
        session.serving = True
    if session.file is not None:
        _remove_old(session.file)
    try:
        rec.set_sinks(*sinks, default_blueprint=blueprint)
    except (ValueError, RuntimeError) as e:
        raise UserError(f"cannot open the Rerun sinks: {str(e).splitlines()[0]}") from None
    if opts.serve_web:
        grpc = f"rerun+http://{network.connect_host(bind)}:{opts.grpc_port}/proxy"
        try:
            session.web = network.serve_web_viewer(bind, opts.web_port, grpc)
        except UserError:
            rec.disconnect()
            raise
        session.where.append(f"web viewer at {session.web.url}/?url={quote(grpc, safe='')}"
                             + ("" if network.is_loopback(bind) else
                                " (from another machine: this one's address instead of "
                                f"{network.connect_host(bind)})"))
    warning = network.bind_warning(bind, f"{opts.grpc_port} and {opts.web_port}") if (
        opts.serve_web or opts.spawn) else None
    if warning:
        session.where.insert(0, warning)
    return session


def sink_options(fn: Callable) -> Callable:
    """``--spawn``, ``--save FILE.rrd`` (``-o``), ``--serve-web``, ``--connect URL``, ports."""
    import click

    for opt in reversed([
        click.option("--spawn", is_flag=True, help="Spawn the native Rerun viewer and stream to it."),
        click.option("--save", "-o", "save", type=click.Path(dir_okay=False, path_type=Path), default=None,
                     help="Write the recording to FILE.rrd."),
        click.option("--serve-web", is_flag=True,
                     help="Serve the Rerun web viewer (for a headless robot computer) on --bind's address, "
                          "127.0.0.1 by default: reach it from another machine with an SSH tunnel "
                          "(ssh -L 9090:localhost:9090 -L 9876:localhost:9876 robot) or --bind; it keeps "
                          f"the last {SERVER_MEMORY_LIMIT} of the session for late viewers."),
        click.option("--connect", metavar="URL", default=None,
                     help="Stream to a running viewer, e.g. rerun+http://HOST:9876/proxy."),
        click.option("--web-port", type=int, default=DEFAULT_WEB_PORT, show_default=True,
                     help="HTTP port of --serve-web."),
        click.option("--grpc-port", type=int, default=DEFAULT_GRPC_PORT, show_default=True,
                     help="gRPC port of --spawn / --serve-web."),
        click.option("--bind", metavar="ADDRESS", default=DEFAULT_BIND, show_default=True,
                     help="Address --serve-web and --spawn listen on; 0.0.0.0 (or an interface's address) "
                          "serves the network. The stream is UNAUTHENTICATED: anyone who reaches the ports "
                          "sees the camera."),
    ]):
        fn = opt(fn)
    return fn


def options_from(spawn: bool, save: Path | None, serve_web: bool, connect: str | None, web_port: int,
                 grpc_port: int, bind: str = DEFAULT_BIND) -> SinkOptions:
    return SinkOptions(spawn, save, serve_web, connect, web_port, grpc_port, bind)


def check_writable(path: Path) -> None:
    """A one-line error now, rather than from Rerun later, when the recording cannot be written.

    Creates a nameless file in the folder to find out, not the recording itself: Rerun's file
    sink must be the one to create that (see ``_remove_old``).
    """
    import tempfile

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_dir():
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR))
        if path.exists() and not os.access(path, os.W_OK):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        with tempfile.TemporaryFile(dir=path.parent):
            pass
    except OSError as e:
        raise UserError(f"{path}: cannot write ({e.strerror})") from None


def _remove_old(path: Path) -> None:
    """Remove an older file at ``path`` (once every other sink is known to work), so that
    Rerun's file sink creates the recording afresh instead of truncating one.

    Rerun opens the file with O_TRUNC. On ext4, truncating a file, even an empty one, marks it
    as replaced by truncation, and closing it then starts the write-back of the whole recording
    inside the close: 0.3 s at the end of a 150-frame session (735 MB) before the file is
    complete, and the disk busy while the next session starts. A reader that still has the
    old file open keeps reading the old file.
    """
    try:
        if path.is_file() and not path.is_symlink():
            path.unlink()
    except OSError as e:
        raise UserError(f"{path}: cannot replace ({e.strerror})") from None
