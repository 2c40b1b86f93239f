"""Read a stranger's ``.rrd`` whole in a child process before this process reads it itself.

A replay never reads a recording in its own process (``rows_child`` does, and streams the
rows). Cutting a clip does: it copies every chunk of the file through Rerun's reader into the
clip's recording stream. Rerun 0.41's reader aborts on some damage (a crafted or bit-flipped
Arrow buffer, found by ``ccs-viz bench fuzz rrd``), which no ``except`` can catch. So
``vet(path)`` has a child (``python -m ccs_viz.reading.rrd_vet FILE``) decode every chunk the
way the clip will (the reader, ``to_record_batch``, a full Arrow validation), printing one
line per chunk. When the child dies or finds a chunk Arrow calls invalid, the file is cut
before that chunk (its message in the file's framing), the prefix is vetted in turn, and the
caller reads only that prefix (``safe_copy``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

from ..rerun_internals import ARROW_MSG, MESSAGE_HEADER, STREAM_HEADER, MessageHeaders, complete_prefix

TIMEOUT_S = 120.0
"""Longest a child may read one recording: 700 MB read in about 3 s."""


def vet(path: Path) -> int | None:
    """None when the whole file is safe to read here, else the length of its longest safe
    prefix (0: none)."""
    bad = _child(path)
    if bad is None:
        return None
    with tempfile.TemporaryDirectory(prefix="ccs-viz-vet-") as tmp:
        for _ in range(8):  # the prefix must pass too; shorter each time (bounded)
            cut = _cut_before_chunk(path, bad)
            if cut <= STREAM_HEADER:
                return 0
            probe = Path(tmp) / "prefix.rrd"
            copy_prefix(path, probe, cut)
            again = _child(probe)
            if again is None:
                return cut
            bad = min(again, bad - 1)
            if bad < 0:
                return 0
    return 0


def safe_copy(path: Path, tmp: Path) -> tuple[Path, int | None]:
    """The file to read in this process: ``path`` itself when all of it is safe, else a copy
    of its safe prefix in ``tmp``; (that file, the prefix's length or None)."""
    safe = vet(path) if os.environ.get("CCS_VIZ_RRD_VET") != "0" else None
    if safe is None:
        return path, None
    out = tmp / ("safe-" + path.name)
    copy_prefix(path, out, safe)
    return out, safe


def _child(path: Path) -> int | None:
    """None when a child read every chunk, else the number of chunks it read before it failed."""
    env = {**os.environ, "RUST_BACKTRACE": "0"}
    with subprocess.Popen([sys.executable, "-m", __name__, str(path)], stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, env=env) as proc:
        try:
            out, _ = proc.communicate(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return 0
    lines = out.decode(errors="replace").splitlines()
    if proc.returncode == 0 and lines and lines[-1] == "done":
        return None
    return sum(1 for ln in lines if ln == "ok")


def _cut_before_chunk(path: Path, k: int) -> int:
    """The byte offset of the k-th Arrow message (0-based): everything before it is kept; where
    the framing ends (a message cut short, garbage) when the file has fewer."""
    seen = 0
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        headers = MessageHeaders(f)
        for off, kind, length in headers:
            if kind == ARROW_MSG:
                if seen == k:
                    return off
                seen += 1
            if off + MESSAGE_HEADER + length > size:
                return off
    return headers.end


def copy_prefix(src: Path, dst: Path, n: int) -> None:
    """The first ``n`` bytes of ``src`` into ``dst`` (a cut or vetted prefix that the reader takes)."""
    with open(src, "rb") as fi, open(dst, "wb") as fo:
        left = n
        while left > 0:
            buf = fi.read(min(left, 1 << 22))
            if not buf:
                break
            fo.write(buf)
            left -= len(buf)


def _read_all(path: str) -> None:
    """Child: every chunk, as a clip reads it, one "ok" line each, then "done"."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    with tempfile.TemporaryDirectory(prefix="ccs-viz-vet-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        readable = Path(path)
        try:
            reader = RrdReader(str(readable))
            reader.recordings()
        except Exception:  # noqa: BLE001 - cut short: the clip reads the recovered prefix, so do we
            cut = complete_prefix(readable)
            if cut is None:
                print("done", flush=True)
                return
            readable = Path(tmp) / "r.rrd"
            copy_prefix(Path(path), readable, cut)
            try:
                reader = RrdReader(str(readable))
                reader.recordings()
            except Exception:  # noqa: BLE001 - the clip says "damaged beyond recovery"
                print("done", flush=True)
                return
        try:
            for chunk in reader.stream():
                try:
                    chunk.to_record_batch().validate(full=True)
                except pa.ArrowException:  # malformed Arrow data: not safe to touch from Python either
                    sys.exit(3)
                print("ok", flush=True)
        except Exception:  # noqa: BLE001 - a reader error (lz4, IPC): the clip's reading stops there, safely
            pass
    print("done", flush=True)


if __name__ == "__main__":
    _read_all(sys.argv[1])
