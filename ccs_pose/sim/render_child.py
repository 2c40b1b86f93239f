"""The render process's side: render ``SimSource`` frames into the parent's shared memory.

Run by ``process.frames_in_process`` as ``python -m ccs_pose.sim.render_child``; see there
for the protocol.
"""

from __future__ import annotations

import signal
import sys
from multiprocessing import resource_tracker, shared_memory

import cv2
import numpy as np

from ..lifetime import watch_parent
from .process import recv, send
from .sim_source import SimSource


def _render_loop() -> None:
    """Child: wait for a free slot, render into it, announce it; stop when stdin closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes our stdin
    watch_parent()  # a parent killed with -9 closes nothing: go with it
    cv2.setNumThreads(1)  # the parent's pipeline has the other core
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing but messages on the pipe
    try:
        spec, names, width, height = recv(inp)
    except EOFError:
        return
    mems = [_attach(n) for n in names]
    img_bytes = height * width * 3
    views = [(np.frombuffer(m.buf, np.uint8, img_bytes).reshape(height, width, 3),
              np.frombuffer(m.buf, np.float32, width * height, offset=img_bytes).reshape(height, width)) for m in mems]
    taken: list[int] = []

    def free_slot() -> tuple[np.ndarray, np.ndarray]:
        """Wait for a slot the parent has handed back; the next frame is rendered straight into it."""
        taken.append(recv(inp))
        return views[taken[-1]]

    try:
        for frame in SimSource(**spec).frames_into(free_slot):
            fields = {"name": frame.name, "intrinsics": frame.intrinsics, "rects": frame.rects, "index": frame.index,
                      "timestamp_s": frame.timestamp_s, "truth": frame.truth}
            has_depth = frame.depth_mm is not None
            # its arrays are views of the slot: none may be left when the segments close, even
            # when the parent has stopped reading and the send below breaks
            del frame
            send(out, (taken.pop(), fields, has_depth))
        send(out, None)
    except (EOFError, BrokenPipeError):
        pass  # the parent stopped reading
    except Exception as e:  # noqa: BLE001 - reported to the parent as one line
        try:
            send(out, f"{type(e).__name__}: {e}")
        except (BrokenPipeError, OSError):
            pass
    finally:
        views.clear()  # the arrays over the segments go first, or closing them fails
        for m in mems:
            try:
                m.close()
            except BufferError:
                pass  # a frame still held by a traceback: the exit unmaps it anyway


def _attach(name: str) -> shared_memory.SharedMemory:
    """Open the parent's segment without letting this process's resource tracker unlink it at exit.

    (Python < 3.13 registers every attached segment as if this process owned it.)
    """
    mem = shared_memory.SharedMemory(name=name)
    resource_tracker.unregister(mem._name, "shared_memory")  # type: ignore[attr-defined]
    return mem


if __name__ == "__main__":
    _render_loop()
