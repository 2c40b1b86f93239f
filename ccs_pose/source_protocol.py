"""The one interface every frame source implements (simulator, dataset, cameras, video)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Protocol, runtime_checkable

from .frame import Frame


class SourceError(RuntimeError):
    """A source cannot be opened or used; the message is one line naming the fix."""


@runtime_checkable
class Source(Protocol):
    """A closeable iterator of frames.

    Iteration ends when the source has no more frames — also when a camera stops
    delivering them — so a session always ends cleanly. ``close()`` is idempotent.
    """

    name: str

    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...
