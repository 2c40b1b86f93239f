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

The child is a fresh interpreter (``python -m ccs_pose.sim.render_child``), not a fork: the
parent may already run Rerun's encoder threads, and forking a process with threads
running is unsafe; unlike multiprocessing's "spawn" it does not re-import the caller's
``__main__``. The two talk over the child's stdin and stdout: slot numbers one way,
small pickles the other.
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
from collections.abc import Iterator
from multiprocessing import shared_memory
from typing import Any, BinaryIO

import numpy as np

from ..frame import Frame
from ..lifetime import child_env


class RenderProcessError(RuntimeError):
    """The render process failed or vanished; the message says how."""


SLOTS = 3
"""Frames in flight: one being rendered, one waiting, one being copied out."""
CHILD = "ccs_pose.sim.render_child"
"""The module the child process runs (its side of the protocol below)."""


def frames_in_process(spec: dict[str, Any], width: int, height: int, *, slots: int = SLOTS) -> Iterator[Frame]:
    """The frames of ``SimSource(**spec)``, rendered in a child process.

    Closing the generator (or leaving it early) stops and reaps the child and frees the
    shared memory. A child that fails or dies ends the iteration with a ``RenderProcessError``
    naming why, never a hang.
    """
    img_bytes = height * width * 3
    mems = [shared_memory.SharedMemory(create=True, size=img_bytes + height * width * 4) for _ in range(slots)]
    child = subprocess.Popen([sys.executable, "-m", CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             env=child_env(_one_core_env()))
    assert child.stdin is not None and child.stdout is not None
    try:
        send(child.stdin, (spec, [m.name for m in mems], width, height))
        for k in range(slots):
            send(child.stdin, k)
        while True:
            msg = recv(child.stdout)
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
        code = child.wait()
        raise RenderProcessError(f"the simulator's render process ended unexpectedly (exit code {code})") from None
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
        send(pipe, k)
    except BrokenPipeError:
        pass  # the next read says whether it ended normally or not


def send(pipe: BinaryIO, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    pipe.write(struct.pack("<I", len(data)) + data)
    pipe.flush()


def recv(pipe: BinaryIO) -> Any:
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
