"""Run a generator a few items ahead of its consumer, on a thread of its own.

A replay reads and rebuilds frames (Rerun's reader, ``cv2.imdecode`` of the image region,
``zlib`` of the depth region: native code that releases the GIL) while the pipeline runs on
the frame before: on two cores the two overlap instead of adding up. The queue is bounded,
so a long recording is never held in memory; the consumer sees the items in order, then
whatever the generator raised, as if it had run the generator itself.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from typing import TypeVar

T = TypeVar("T")

AHEAD = 4
"""Items the producer may hold ready before it waits (a frame is ~7 MB rebuilt: 1280×720 image and depth)."""

_END = object()


class _Raised:
    def __init__(self, error: BaseException) -> None:
        self.error = error


def prefetched(gen: Iterator[T], ahead: int = AHEAD) -> Iterator[T]:
    """``gen``'s items, produced on a daemon thread up to ``ahead`` items early.

    Closing the returned iterator early (a stopped replay) stops the producer at its next
    item and closes ``gen`` on the producer's thread, where it runs.
    """
    q: queue.Queue = queue.Queue(maxsize=ahead)
    stop = threading.Event()

    def put(item: object) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in gen:
                if not put(item):
                    break
        except BaseException as e:  # noqa: BLE001 - handed to the consumer, raised there
            put(_Raised(e))
            return
        finally:
            close = getattr(gen, "close", None)
            if close is not None:
                close()
        put(_END)

    thread = threading.Thread(target=produce, name="ccs-viz-prefetch", daemon=True)
    thread.start()
    return _consume(q, stop, thread)


def _consume(q: queue.Queue, stop: threading.Event, thread: threading.Thread) -> Iterator[T]:
    try:
        while True:
            try:
                item = q.get(timeout=0.1)
            except queue.Empty:
                if not thread.is_alive() and q.empty():
                    return  # the producer ended without a word (cannot happen; never hang on it)
                continue
            if item is _END:
                return
            if isinstance(item, _Raised):
                raise item.error
            yield item
    finally:
        stop.set()
        thread.join()
