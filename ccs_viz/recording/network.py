"""Which network address the Rerun servers of a session listen on: loopback unless asked.

A session's stream (``--serve-web``, ``--spawn``) is unauthenticated: anyone who reaches its
ports sees the camera. Rerun 0.41 binds both of its Python-side servers to every interface
by default (``GrpcServerSink(bind_ip="0.0.0.0")``; ``serve_web_viewer()`` and ``spawn()`` take
no address at all), so ccs-viz chooses the address itself:

- the gRPC server: ``GrpcServerSink(bind_ip=ADDRESS)``;
- the web viewer's HTTP server, and the spawned native viewer: Rerun's own binary (shipped
  in the ``rerun-sdk`` wheel as ``rerun_cli/rerun``) started with ``--bind ADDRESS``, since its
  command line is the only way Rerun 0.41 takes an address for them. The web-viewer child is
  SIGKILLed by Linux when this process dies (``ccs_pose.lifetime``).

``--bind`` defaults to 127.0.0.1; another address serves that network, with a warning.
"""

from __future__ import annotations

import ipaddress
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import UserError

DEFAULT_BIND = "127.0.0.1"

UNAUTHENTICATED = ("warning: serving on {addr}: the stream is unauthenticated - anyone who can reach "
                   "{addr} on ports {ports} sees the camera and the recording")


def parse_bind(address: str) -> str:
    """An IP address to listen on (``localhost`` is 127.0.0.1); a one-line UserError otherwise."""
    text = address.strip()
    if text.lower() == "localhost":
        return DEFAULT_BIND
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise UserError(f"--bind expects an IP address (127.0.0.1, 0.0.0.0, 192.168.1.5, ::1), "
                        f"got {address!r}") from None


def is_loopback(address: str) -> bool:
    return ipaddress.ip_address(address).is_loopback


def bind_warning(address: str, ports: str) -> str | None:
    """The one-line warning for an address that is not loopback, else None."""
    return None if is_loopback(address) else UNAUTHENTICATED.format(addr=address, ports=ports)


def connect_host(address: str) -> str:
    """The host a local client uses to reach a server bound to ``address``."""
    ip = ipaddress.ip_address(address)
    if ip.is_unspecified:
        return "127.0.0.1" if ip.version == 4 else "[::1]"
    return address if ip.version == 4 else f"[{address}]"


def rerun_binary() -> Path:
    """Rerun's viewer/server executable from the installed rerun-sdk wheel."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return Path(override)
    try:
        import rerun_cli
    except ImportError:
        raise UserError("Rerun's viewer binary is not installed (the rerun-sdk wheel ships it as rerun_cli); "
                        "reinstall rerun-sdk") from None
    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    if not exe.is_file():
        raise UserError(f"Rerun's viewer binary is missing ({exe}); reinstall rerun-sdk")
    return exe


@dataclass
class WebViewer:
    """Rerun's web-viewer HTTP server in a child process bound to one address."""

    process: subprocess.Popen
    url: str

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def serve_web_viewer(bind: str, web_port: int, grpc_url: str, timeout_s: float = 15.0) -> WebViewer:
    """Start the web viewer on ``bind:web_port``, pointed at ``grpc_url``; wait until it listens."""
    from ccs_pose.lifetime import pdeathsig_preexec

    _check_free(bind, web_port, "--web-port")
    cmd = [str(rerun_binary()), "--serve-web", "--bind", bind, "--web-viewer-port", str(web_port), grpc_url]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=pdeathsig_preexec(), env={**os.environ, "RERUN_TELEMETRY": "0"})
    viewer = WebViewer(proc, f"http://{connect_host(bind)}:{web_port}")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            err = proc.stderr.read().decode(errors="replace").strip().splitlines() if proc.stderr else []
            raise UserError(f"the web viewer did not start ({err[-1] if err else f'exit code {proc.returncode}'})")
        if _listening(connect_host(bind).strip("[]"), web_port):
            if proc.stderr is not None:
                proc.stderr.close()  # nothing more is read from it; a full pipe must not block the child
            return viewer
        time.sleep(0.05)
    viewer.close()
    raise UserError(f"the web viewer did not listen on {bind}:{web_port} within {timeout_s:.0f} s")


def spawn_viewer(bind: str, grpc_port: int, server_memory_limit: str = "1GiB", memory_limit: str = "75%") -> None:
    """The native viewer, hosting its gRPC server on ``bind:grpc_port``; detached (it outlives the session)."""
    cmd = [str(rerun_binary()), "--port", str(grpc_port), "--bind", bind, "--memory-limit", memory_limit,
           "--server-memory-limit", server_memory_limit]
    try:
        subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    except OSError as e:
        raise UserError(f"cannot start the Rerun viewer ({e.strerror or e}); "
                        "use --save FILE.rrd or --serve-web") from None
    deadline = time.monotonic() + 15.0
    while time.monotonic() < deadline and not _listening(connect_host(bind).strip("[]"), grpc_port):
        time.sleep(0.1)


def _listening(host: str, port: int) -> bool:
    try:
        socket.create_connection((host, port), timeout=0.5).close()
        return True
    except OSError:
        return False


def _check_free(bind: str, port: int, option: str) -> None:
    """A one-line error now when the port is taken, rather than a child that fails later."""
    family = socket.AF_INET6 if ipaddress.ip_address(bind).version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((bind, port))
        except OSError as e:
            raise UserError(f"cannot listen on {bind}:{port} ({e.strerror or e}); choose another {option}") from None
