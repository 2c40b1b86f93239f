"""The simulator rendering in a child process, frames handed over through shared memory.

A 1280×720 scene costs ~20–25 ms of Python and OpenCV on one core; in the live loop the
pipeline and the logging need the same core for another ~15 ms, so one thread cannot
reach 30 frames/s however it is arranged (the GIL serialises a render thread). A child
process renders frame i + 1, i + 2 while the parent works on frame i. The pixels do not
go through a pipe (6.5 MB pickled per frame costs as much as it saves): the child renders
them straight into one of a few shared-memory slots and sends only the slot number and the
small fields; the parent copies them out (about 1 ms) and hands the slot back. Frame i is
rendered from seed ``[seed, i]`` either way, so the bytes are identical to an in-process
``SimSource``.

The child is a fresh interpreter (``python -m ccs_pose.sim.process``), not a fork: the
parent may already run Rerun's encoder threads, and forking a process with threads
running is unsafe; unlike multiprocessing's "spawn" it does not re-import the caller's
``__main__``. The two talk over the child's stdin and stdout: slot numbers one way,
small pickles the other.
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
import subprocess
import sys
from collections.abc import Iterator
from multiprocessing import shared_memory
from typing import Any, BinaryIO

import numpy as np

from ..frame import Frame
from ..lifetime import child_env, watch_parent


class RenderProcessError(RuntimeError):
    """The render process failed or vanished; the message says how."""


SLOTS = 3
"""Frames in flight: one being rendered, one waiting, one being copied out."""


def frames_in_process(spec: dict[str, Any], width: int, height: int, *, slots: int = SLOTS) -> Iterator[Frame]:
    """The frames of ``SimSource(**spec)``, rendered in a child process.

    Closing the generator (or leaving it early) stops and reaps the child and frees the
    shared memory. A child that fails or dies ends the iteration with a ``RenderProcessError``
    naming why, never a hang.
    """
    img_bytes = height * width * 3
    mems = [shared_memory.SharedMemory(create=True, size=img_bytes + height * width * 4) for _ in range(slots)]
    child = subprocess.Popen([sys.executable, "-m", __name__], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             env=child_env(_one_core_env()))
    assert child.stdin is not None and child.stdout is not None
    try:
        _send(child.stdin, (spec, [m.name for m in mems], width, height))
        for k in range(slots):
            _send(child.stdin, k)
        while True:
            msg = _recv(child.stdout)
            if msg is None:
                return
            if isinstance(msg, str):
                raise RenderProcessError(f"the simulator's render process failed: {msg}")
            k, fields, has_depth = msg
            buf = mems[k].buf
            image = np.frombuffer(buf, np.uint8, img_bytes).reshape(height, width, 3).copy()
            depth = (np.frombuffer(buf, np.float32, width * height, offset=img_bytes).reshape(height, width).copy()
                     if has_depth else None)
            _give_back(child.stdin, k)
            yield Frame(image=image, depth_mm=depth, **fields)
    except EOFError:
        raise RenderProcessError(f"the simulator's render process ended unexpectedly (exit code {child.wait()})") from None
    finally:
        _shutdown(child)
        for m in mems:
            m.close()
            m.unlink()


def _one_core_env() -> dict[str, str]:
    """The child's environment: one BLAS thread.

    The child renders on one core by design (OpenCV is set to one thread too). Left to its
    default, numpy's OpenBLAS starts a thread per core, and their spin-waiting after the
    renderer's small matrix products took 1.5–1.8 ms of CPU a frame (5–6 % of a render)
    from the parent's pipeline and Rerun's writer (the child's thread times, 95 frames).
    """
    return {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


def _give_back(pipe: BinaryIO, k: int) -> None:
    """Return slot k to the child; a child that already finished its frames has no use for it."""
    try:
        _send(pipe, k)
    except BrokenPipeError:
        pass  # the next read says whether it ended normally or not


def _send(pipe: BinaryIO, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    pipe.write(struct.pack("<I", len(data)) + data)
    pipe.flush()


def _recv(pipe: BinaryIO) -> Any:
    head = pipe.read(4)
    if len(head) < 4:
        raise EOFError
    n = struct.unpack("<I", head)[0]
    data = pipe.read(n)
    if len(data) < n:
        raise EOFError
    return pickle.loads(data)


def _shutdown(child: subprocess.Popen) -> None:
    """Closing stdin is the stop signal; a child that does not exit in time is killed."""
    for pipe in (child.stdin, child.stdout):
        try:
            pipe.close()  # type: ignore[union-attr]
        except OSError:
            pass
    try:
        child.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


def _render_loop() -> None:
    """Child: wait for a free slot, render into it, announce it; stop when stdin closes."""
    import cv2

    from .source import SimSource

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes our stdin
    watch_parent()  # a parent killed with -9 closes nothing: go with it
    cv2.setNumThreads(1)  # the parent's pipeline has the other core
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing but messages on the pipe
    try:
        spec, names, width, height = _recv(inp)
    except EOFError:
        return
    mems = [_attach(n) for n in names]
    img_bytes = height * width * 3
    views = [(np.frombuffer(m.buf, np.uint8, img_bytes).reshape(height, width, 3),
              np.frombuffer(m.buf, np.float32, width * height, offset=img_bytes).reshape(height, width)) for m in mems]
    taken: list[int] = []

    def free_slot() -> tuple[np.ndarray, np.ndarray]:
        """Wait for a slot the parent has handed back; the next frame is rendered straight into it."""
        taken.append(_recv(inp))
        return views[taken[-1]]

    try:
        for frame in SimSource(**spec).frames_into(free_slot):
            fields = {"name": frame.name, "intrinsics": frame.intrinsics, "rects": frame.rects, "index": frame.index,
                      "timestamp_s": frame.timestamp_s, "truth": frame.truth}
            has_depth = frame.depth_mm is not None
            # its arrays are views of the slot: none may be left when the segments close, even
            # when the parent has stopped reading and the send below breaks
            del frame
            _send(out, (taken.pop(), fields, has_depth))
        _send(out, None)
    except (EOFError, BrokenPipeError):
        pass  # the parent stopped reading
    except Exception as e:  # noqa: BLE001 - reported to the parent as one line
        try:
            _send(out, f"{type(e).__name__}: {e}")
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
    from multiprocessing import resource_tracker

    mem = shared_memory.SharedMemory(name=name)
    resource_tracker.unregister(mem._name, "shared_memory")  # type: ignore[attr-defined]
    return mem


if __name__ == "__main__":
    _render_loop()
