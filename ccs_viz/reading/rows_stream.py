"""The replaying side of the reading child (``rows_child``): its messages as they arrive.

The child is started with as little as it needs (``python -S``, this interpreter's import path
handed over), so its start-up overlaps this process's own; its stdout is a pipe, so it reads
ahead of the replay by what the pipe holds and then waits: memory stays bounded for a file of
any length. A child that aborts (Rerun's reader on a crafted file), says nothing for
``SILENT_S`` (a hang) or breaks the framing ends the messages with ``error`` set: what came
before stands.

``CCS_VIZ_RRD_VET=0`` (``ccs-viz bench fuzz rrd`` only) reads in this process instead, through
the same encoding, so the fuzzer reaches the reading code itself; an abort of Rerun's reader
then stops the fuzzing process, which the bench counts.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ccs_pose import limits

from .rows_wire import HEAD, WireError, decode, sizes

SILENT_S = 60.0
"""Longest the child may send nothing while this process waits for it: past it, a hang."""


class RowStream:
    """The messages of one reading of ``path``: ``(kind, fields)`` in the child's order."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.error: str | None = None
        """Why the messages ended early (the child died, hung, or broke the framing); None if not."""
        self.ended = False
        self._proc: subprocess.Popen | None = None
        from .rows_child import Layout

        layout = Layout.of_paths()
        if os.environ.get("CCS_VIZ_RRD_VET") == "0":
            from .rows_child import messages

            self._chunks: Iterator[bytes] | None = messages(path, layout)
            self._buf = b""
        else:
            self._chunks = None
            self._proc = subprocess.Popen(_child_command(path, layout.to_json()), stdin=subprocess.DEVNULL,
                                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=_child_env(),
                                          bufsize=0)

    def __iter__(self) -> Iterator[tuple[str, dict[str, Any]]]:
        while not self.ended:
            try:
                head = self._read(HEAD.size)
                if head is None:
                    return
                n_json, n_blobs = sizes(head, limits.MAX_RRD_MESSAGE_BYTES)
                body = self._read(n_json + n_blobs)
                if body is None:
                    return
                fields = decode(body[:n_json], body[n_json:])
            except WireError as e:
                self._stop(f"the reading child's messages are broken ({e})")
                return
            kind = fields.pop("k", None)
            if kind == "end":
                self.ended = True
                self.close()
            yield str(kind), fields

    def _read(self, n: int) -> bytes | None:
        """Exactly ``n`` bytes from the child, or None (``error`` says why) when it stopped."""
        if self._proc is None:
            return self._read_here(n)
        fd = self._proc.stdout.fileno()
        parts, got = [], 0
        while got < n:
            ready, _, _ = select.select([fd], [], [], SILENT_S)
            if not ready:
                self._stop(f"Rerun's reader hung (nothing for {SILENT_S:.0f} s)")
                return None
            part = os.read(fd, min(n - got, 1 << 20))
            if not part:
                code = self._proc.wait()
                why = f"signal {-code}" if code < 0 else f"exit status {code}"
                self._stop(f"Rerun's reader crashed on a damaged message ({why})")
                return None
            parts.append(part)
            got += len(part)
        return b"".join(parts)

    def _read_here(self, n: int) -> bytes | None:
        while len(self._buf) < n:
            try:
                self._buf += next(self._chunks)
            except StopIteration:
                self._stop("the reading ended without its last message")
                return None
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def _stop(self, why: str) -> None:
        self.error, self.ended = why, True
        self.close()

    def close(self) -> None:
        """End the child (a replay stopped early, or done)."""
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            proc.stdout.close()
        self._chunks = None


def _child_command(path: Path, layout: str) -> list[str]:
    # -S: no site processing (the editable install's finder, .pth files): the path is handed over
    return [sys.executable, "-S", "-m", "ccs_viz.reading.rows_child", str(path), layout]


def _child_env() -> dict[str, str]:
    root = str(Path(__file__).resolve().parents[2])
    here = [root] + [p for p in sys.path if p and p != root]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(here), "RUST_BACKTRACE": "0"}
