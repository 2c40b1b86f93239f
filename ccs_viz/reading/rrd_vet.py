"""Read a stranger's ``.rrd`` once in a child process before this process touches it.

Rerun 0.41's reader is built to abort on a panic: a crafted or bit-flipped Arrow buffer
("the offset of the new Buffer cannot exceed the existing length", found by ``ccs-viz bench
fuzz rrd``) kills the reading process with SIGABRT, which no ``except`` can catch. So
``vet(path)`` has a child (``python -m ccs_viz.reading.rrd_vet FILE``) decode every chunk the way
``ccs_viz.reading.rrd`` will (the reader, ``to_record_batch``, a full Arrow validation), printing one
line per chunk. When the child dies or finds a chunk Arrow calls invalid, the file is cut
before that chunk (its message in the file's framing), the prefix is vetted in turn, and the
caller reads only that prefix: every frame before the damage still replays, nothing after it
is decoded here. About 1 s (mostly the child's start-up: Rerun's import) per recording opened.

A verdict "safe to read whole" depends on nothing but the file's bytes and the Rerun that
reads them, so it is remembered (``remembered``): a file opened again (a folder of bug-report
recordings replayed after every change to the pipeline) is hashed, 0.07 s for 32 MB, not
read by a child. A damaged file's verdict is never remembered; it is worked out each time.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..recording import paths
from ..rerun_internals import (
    ARROW_MSG,
    MESSAGE_HEADER,
    STREAM_HEADER,
    MessageHeaders,
    complete_prefix,
    is_rerun_column,
    property_entity,
)

TIMEOUT_S = 120.0
"""Longest a child may read one recording: 700 MB read in about 3 s."""


VERDICTS_KEPT = 2000
"""Remembered verdicts at most (empty files named by a hash); past it the oldest half goes."""

_VET_VERSION = "2"
"""Part of every remembered verdict's key: raise it when what the child checks changes."""


@dataclass(frozen=True)
class Vetted:
    """What vetting found: ``safe`` None when the whole file is safe to read here, else the length
    of its longest safe prefix (0: none); ``properties``: the recording properties the child read
    on its way (``read_property``) from what the parent will read, None when not known; ``rows``."""

    safe: int | None
    properties: dict[str, Any] | None = None
    rows: list[tuple[int, int]] | None = None
    """The messages a replay reads (``rows_index``), None when not known: read the whole file."""


def vet(path: Path) -> Vetted:
    """Vet ``path`` (a remembered verdict, else a child reads it)."""
    key = _verdict_key(path)
    if key is not None:
        known = _recalled(key)
        if known is not None:
            return known
    bad, props, rows = _child(path)
    if bad is None:
        if key is not None:
            _remember(key, props, rows)
        return Vetted(None, props, rows)
    with tempfile.TemporaryDirectory(prefix="ccs-viz-vet-") as tmp:
        for _ in range(8):  # the prefix must pass too; shorter each time (bounded)
            cut = _cut_before_chunk(path, bad)
            if cut <= STREAM_HEADER:
                return Vetted(0)
            probe = Path(tmp) / "prefix.rrd"
            copy_prefix(path, probe, cut)
            again, props, rows = _child(probe)
            if again is None:
                return Vetted(cut, props, rows)
            bad = min(again, bad - 1)
            if bad < 0:
                return Vetted(0)
    return Vetted(0)


_PROPERTY = property_entity(paths.PROPERTY)
_END = property_entity(paths.END_PROPERTY)


def read_property(entity: str, rb: Any, out: dict[str, Any]) -> None:
    """Fold one chunk's recording-property rows into ``out`` (``rb``: its record batch, made
    when needed): the ``ccs_viz`` property's last values, and ``closed`` when the session's
    closing property (``paths.END_PROPERTY``) is there."""
    if entity == _END:
        out["closed"] = True
        return
    if entity != _PROPERTY:
        return
    rb = rb() if callable(rb) else rb
    for name in rb.schema.names:
        if is_rerun_column(name):
            continue
        cell = rb.column(name)[rb.num_rows - 1].as_py()
        if cell:
            out[name] = cell[0]


PROPERTY_ENTITIES = (_PROPERTY, _END)


def verdicts_dir() -> Path:
    """Where "safe" verdicts are kept: ``$CCS_VIZ_CACHE_DIR``, else ``$XDG_CACHE_HOME/ccs-viz``,
    else ``~/.cache/ccs-viz``; a ``vetted`` folder in it."""
    base = os.environ.get("CCS_VIZ_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "ccs-viz")
    return Path(base) / "vetted"


def _verdict_key(path: Path) -> str | None:
    """SHA-256 of the file's bytes, the reading Rerun's version and the vet's; None when unreadable."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        rerun = version("rerun-sdk")
    except PackageNotFoundError:
        return None
    h = hashlib.sha256(f"ccs-viz vet {_VET_VERSION} rerun {rerun}\n".encode())
    try:
        with open(path, "rb") as f:
            while buf := f.read(1 << 20):
                h.update(buf)
    except OSError:
        return None
    return h.hexdigest()


def _recalled(key: str) -> Vetted | None:
    """A remembered "safe" verdict with its properties (None in it when unreadable), or None."""
    try:
        text = (verdicts_dir() / key).read_text()
    except (OSError, UnicodeDecodeError):
        return None
    try:
        known = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        known = None
    known = known if isinstance(known, dict) else {}
    props = known.get("properties")
    return Vetted(None, props if isinstance(props, dict) else None, _spans_of(known.get("rows")))


def _spans_of(value: Any) -> list[tuple[int, int]] | None:
    """Message spans from JSON, None unless a list of [offset, length] pairs of non-negative ints."""
    if not isinstance(value, list):
        return None
    spans = [tuple(v) for v in value if isinstance(v, list) and len(v) == 2
             and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v)]
    return spans if len(spans) == len(value) else None


def _remember(key: str, props: dict[str, Any] | None, rows: list[tuple[int, int]] | None) -> None:
    """Keep a "safe" verdict and the properties read; a cache that cannot be written (a read-only
    home) is no error."""
    folder = verdicts_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{key}.{os.getpid()}"
        tmp.write_text(json.dumps({"properties": props, "rows": rows}))
        tmp.replace(folder / key)
        kept = list(folder.iterdir())
        if len(kept) > VERDICTS_KEPT:
            kept.sort(key=lambda f: f.stat().st_mtime)
            for f in kept[: len(kept) // 2]:
                f.unlink(missing_ok=True)
    except OSError:
        pass


def _child(path: Path) -> tuple[int | None, dict[str, Any] | None, list[tuple[int, int]] | None]:
    """(None when a child read every chunk, else the number of chunks it read before it failed;
    the properties it read and the rows' messages, None when it did not say)."""
    env = {**os.environ, "RUST_BACKTRACE": "0"}
    with subprocess.Popen([sys.executable, "-m", __name__, str(path)], stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, env=env) as proc:
        _warm()
        try:
            out, _ = proc.communicate(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return 0, None, None
    lines = out.decode(errors="replace").splitlines()
    if proc.returncode == 0 and lines and lines[-1] == "done":
        props = _said(lines, "properties ")
        return None, props if isinstance(props, dict) else None, _spans_of(_said(lines, "rows "))
    return sum(1 for ln in lines if ln == "ok"), None, None


def _warm() -> None:
    """While the child reads: import what this process reads the file with next (Rerun's import,
    half a second, then overlaps the child's instead of following it)."""
    import rerun.chunk  # noqa: F401


def _said(lines: list[str], word: str) -> Any:
    said = [ln[len(word):] for ln in lines if ln.startswith(word)]
    try:
        return json.loads(said[-1]) if said else None
    except (json.JSONDecodeError, RecursionError):
        return None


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
    """Child: every chunk, as ``ccs_viz.reading.rrd`` reads it, one "ok" line each, then the
    recording properties read on the way ("properties {json}", when they make JSON) and "done"."""
    from rerun.chunk import RrdReader

    with tempfile.TemporaryDirectory(prefix="ccs-viz-vet-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        readable = Path(path)
        try:
            reader = RrdReader(str(readable))
            reader.recordings()
        except Exception:  # noqa: BLE001 - cut short: the parent reads the recovered prefix, so do we
            cut = complete_prefix(readable)
            if cut is None:
                print("done", flush=True)
                return
            readable = Path(tmp) / "r.rrd"
            copy_prefix(Path(path), readable, cut)
            try:
                reader = RrdReader(str(readable))
                reader.recordings()
            except Exception:  # noqa: BLE001 - the parent says "damaged beyond recovery"
                print("done", flush=True)
                return
        _read_chunks(reader, readable)
    print("done", flush=True)


def _read_chunks(reader: Any, readable: Path) -> None:
    """Child: the "ok" lines, then "properties {json}" and, when every chunk read, "rows [spans]"
    (``rows_index``: the messages of the rows a replay reads)."""
    import pyarrow as pa

    from .rows_index import ROW_ENTITIES, plan

    props: dict[str, Any] = {}
    chunks: list[tuple[str, bool]] = []
    try:
        for chunk in reader.stream():
            try:
                rb = chunk.to_record_batch()
                rb.validate(full=True)
            except pa.ArrowException:  # malformed Arrow data: not safe to touch from Python either
                sys.exit(3)
            print("ok", flush=True)
            entity = chunk.entity_path
            if entity in PROPERTY_ENTITIES:
                read_property(entity, rb, props)
            chunks.append((chunk.id, entity in ROW_ENTITIES))
    except Exception:  # noqa: BLE001 - a reader error (lz4, IPC): the parent's reading stops there, safely
        chunks = []
    try:
        print("properties " + json.dumps(props, allow_nan=True), flush=True)
    except (TypeError, ValueError):  # values JSON cannot hold: the parent reads the properties itself
        pass
    spans = plan(readable, chunks) if chunks else None
    if spans is not None:
        print("rows " + json.dumps(spans), flush=True)


if __name__ == "__main__":
    _read_all(sys.argv[1])
