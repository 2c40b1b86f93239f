"""Everything ccs-viz takes from Rerun that Rerun does not promise to keep: one place to check.

Checked against rerun-sdk ``RERUN_CHECKED`` (pyproject.toml pins it). On a Rerun upgrade,
check each item below against the new release: ``test_rerun_internals_hold_for_the_installed_rerun``
(tests/test_viewer.py) fails first and checks item 1; the recovery of a file cut short, the
damaged-file and the round-trip tests exercise the others.

1. ``_ARROW_DATATYPE`` of ``rerun.components.ImageBufferBatch`` and ``LineStrip2DBatch``
   (``arrow_type``): ``recording.log`` builds those Arrow columns itself, without Rerun's
   per-call conversions; the column must have exactly the type Rerun would build.
2. The ``.rrd`` file framing (Rerun's ``re_log_encoding``), which ``reading.rrd`` and
   ``reading.rrd_vet`` walk by hand to check message sizes, to recover a file cut short and to
   cut a damaged one before the damage: a 12-byte stream header ``RRF2`` + version + options,
   then messages of a 16-byte header (kind u64 LE, payload length u64 LE) and the payload; kinds 1-3 carry
   content (``CONTENT_KINDS``), kind 0 ends the stream and is followed by a 32-byte trailer
   ending in ``RRF2FOOT`` + u32. A stream header may appear again mid-file (concatenated
   streams). ``MessageHeaders`` is the walk, ``complete_prefix`` the recovery of a file cut short.
3. Recording properties are stored under the entity ``/__properties/<name>``
   (``property_entity``), where ``send_property`` puts them.
4. A chunk's record batch (``Chunk.to_record_batch``) names Rerun's own columns ``rerun.*``
   and its default timeline ``log_time`` (``is_rerun_column``); the components' columns are
   ``Archetype:field`` (``ENCODED_IMAGE_BLOB`` ...).
5. A panic inside Rerun's reader surfaces as pyo3's ``PanicException``, a ``BaseException``
   (``is_panic``).
6. The reader without the ``rerun`` package (``Reader``): ``rerun_bindings.RrdReaderInternal``
   is what ``rerun.chunk.RrdReader`` wraps. On a file without Rerun's footer (every session file)
   it warns through ``rerun.error_utils.RerunWarning``, which imports the whole ``rerun`` package
   (half a second, 500 modules) for one warning. The reading child (``reading.rows_child``), a
   process of its own that imports nothing else of Rerun, puts a one-class stand-in for that
   module in ``sys.modules`` first; any doubt (the bindings gone, another name asked for) falls
   back to the public ``RrdReader``. ``test_reader_internals_hold`` (tests/test_replay_reading.py)
   fails when this stops holding. ``COLOR_MODEL_BGR``/``CHANNEL_U8`` are ``rr.ColorModel.BGR`` and
   ``rr.ChannelDatatype.U8``'s values (format 2's raw image), so a replay need not import ``rerun``.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator

TYPE_CHECKING = False
if TYPE_CHECKING:  # not imported at run time: the reading child starts without ``typing`` and ``pathlib``
    from typing import Any, BinaryIO

RERUN_CHECKED = "0.41"
"""The rerun-sdk release (major.minor) every item here was checked against."""

# ----------------------------------------------------------------------------- 1. Arrow types
def arrow_type(batch: type) -> Any:
    """The Arrow type of a Rerun component batch class's column (``ImageBufferBatch`` ...)."""
    return batch._ARROW_DATATYPE


# ----------------------------------------------------------------------------- 2. file framing
FOURCC = b"RRF2"
STREAM_HEADER = 12
MESSAGE_HEADER = 16
ARROW_MSG = 2
CONTENT_KINDS = (1, ARROW_MSG, 3)
"""SetStoreInfo, ArrowMsg, BlueprintActivationCommand (0, end of stream, is never kept)."""


def is_rrd(head: bytes) -> bool:
    """Whether a file's first bytes are a Rerun 0.41 stream header."""
    return head[:4] == FOURCC


class MessageHeaders:
    """The content messages' headers of an open ``.rrd`` file, in file order, as (byte offset,
    kind, payload length); stream headers are skipped.

    The walk reads headers only (it seeks over payloads) and ends where the framing stops
    making sense: a header cut short, the end of the file, or a kind that is not content (the
    end-of-stream message, garbage). A message's declared length is not checked against the
    file's size: the caller decides what a message that runs past the end means. ``end`` is
    then the offset where the walk stopped.
    """

    def __init__(self, f: BinaryIO) -> None:
        self.f = f
        self.end = 0

    def __iter__(self) -> Iterator[tuple[int, int, int]]:
        off = 0
        while True:
            self.f.seek(off)
            head = self.f.read(MESSAGE_HEADER)
            if is_rrd(head) and len(head) >= STREAM_HEADER:
                off += STREAM_HEADER
                continue
            self.end = off
            if len(head) < MESSAGE_HEADER:
                return
            kind, length = struct.unpack("<QQ", head)
            if kind not in CONTENT_KINDS:
                return
            yield off, kind, length
            off += MESSAGE_HEADER + length


def complete_prefix(path: str | os.PathLike) -> int | None:
    """Length of the longest prefix of the file made of whole messages (no end-of-stream), or
    None: what Rerun's reader takes from a file cut short."""
    size = os.path.getsize(path)
    good: int | None = None
    with open(path, "rb") as f:  # the walk ends at an end-of-stream with a lost trailer, or garbage
        for off, _, length in MessageHeaders(f):
            end = off + MESSAGE_HEADER + length
            if end > size:
                break  # a message cut short
            good = end
    return good


# ----------------------------------------------------------------------------- 3. properties
def property_entity(name: str) -> str:
    """The entity path of the recording property ``name``."""
    return "/__properties/" + name


# ----------------------------------------------------------------------------- 4. columns
RERUN_TIMELINES = ("log_time",)
ENCODED_IMAGE_BLOB = "EncodedImage:blob"
IMAGE_BUFFER = "Image:buffer"
IMAGE_FORMAT = "Image:format"
TEXT_DOCUMENT_TEXT = "TextDocument:text"


def is_rerun_column(name: str) -> bool:
    """A record-batch column Rerun adds itself (row ids, its own timeline), not logged data."""
    return name.startswith("rerun.") or name in RERUN_TIMELINES


# ----------------------------------------------------------------------------- 5. panics
def is_panic(e: BaseException) -> bool:
    """Whether ``e`` is a panic in Rerun's Rust code (pyo3's ``PanicException``)."""
    return type(e).__name__ == "PanicException"


# ----------------------------------------------------------------------------- 6. the reader alone
COLOR_MODEL_BGR = 4
CHANNEL_U8 = 6


class Reader:
    """Rerun's reader of one ``.rrd``: with ``alone``, ``rerun_bindings.RrdReaderInternal`` without
    the ``rerun`` package when the bindings allow (item 6), else the public ``rerun.chunk.RrdReader``.

    ``alone`` only in a process that imports no other part of Rerun (the reading child): the
    stand-in module would hide the real one from a later ``import rerun``. Raises what the
    reader raises on a file it refuses (a cut file: ``RuntimeError``).
    """

    def __init__(self, path: str, alone: bool = False) -> None:
        import sys
        import warnings

        self.internal = False
        stand_in = getattr(sys.modules.get("rerun"), "__ccs_viz_stand_in__", False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if alone and ("rerun" not in sys.modules or stand_in):
                try:
                    from rerun_bindings import RrdReaderInternal

                    if not stand_in:
                        _stand_in_warning_module()
                    self._reader = RrdReaderInternal(path)
                    self._stores = [s.application_id for s in self._reader.store_entries() if s.kind == "recording"]
                    self.internal = True
                    return
                except (ImportError, AttributeError, TypeError):  # the bindings moved: the public API
                    for name in ("rerun.error_utils", "rerun"):
                        if getattr(sys.modules.get(name), "__ccs_viz_stand_in__", False):
                            del sys.modules[name]
            from rerun.chunk import RrdReader

            self._reader = RrdReader(path)
            self._stores = [s.application_id for s in self._reader.recordings()]

    def recordings(self) -> list[str]:
        """The application ids of the file's recording stores."""
        return self._stores

    def chunks(self, content: list[str]) -> Any:
        """The chunks of the entities ``content``, through Rerun's manifest when the file has its
        footer (only those chunks are read), else streamed; (chunks, whether through a footer)."""
        try:
            return self._reader.store().stream().filter(content=content), True
        except (RuntimeError, ValueError):
            return self._reader.stream().filter(content=content), False


def _stand_in_warning_module() -> None:
    """``rerun.error_utils.RerunWarning`` in ``sys.modules``, with nothing else of Rerun."""
    import sys
    import types

    pkg, mod = types.ModuleType("rerun"), types.ModuleType("rerun.error_utils")

    class RerunWarning(Warning):
        """Stand-in for Rerun's warning class (``open_reader``)."""

    mod.RerunWarning = RerunWarning
    pkg.error_utils = mod
    pkg.__ccs_viz_stand_in__ = mod.__ccs_viz_stand_in__ = True
    sys.modules["rerun"], sys.modules["rerun.error_utils"] = pkg, mod
