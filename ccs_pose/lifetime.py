"""Child processes that die with their parent, however the parent ends (``kill -9`` included).

A parent that exits normally stops its children itself (the simulator's render process on
stdin EOF, the web viewer in ``Session.close``). A parent killed with SIGKILL runs no
cleanup, and a child left behind keeps a camera, a port or shared memory. Two mechanisms:

- ``watch_parent()``, called inside a Python child: on Linux ``prctl(PR_SET_PDEATHSIG,
  SIGKILL)`` (no thread: the render process must stay single-threaded), elsewhere a daemon
  thread that polls the parent's pid every ``POLL_S``. Linux sends the signal when the
  *thread* that started the child exits, so start such a child from the thread that also
  stops it (the render process is started and reaped by the generator that reads it).
- ``pdeathsig_preexec()``: for a child that is not ours to change (Rerun's web-viewer
  binary), the same prctl between fork and exec; started from the main thread.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable

POLL_S = 0.1
"""How often the watch thread looks at the parent: a child outlives it by at most this."""

PARENT_ENV = "CCS_VIZ_PARENT_PID"
"""Set by the parent for its Python children: the pid they must outlive no longer than POLL_S."""

_PR_SET_PDEATHSIG = 1


def child_env(env: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for a Python child that calls ``watch_parent()``: names this process."""
    return {**(os.environ if env is None else env), PARENT_ENV: str(os.getpid())}


def watch_parent(exit_code: int = 1) -> threading.Thread | None:
    """End this process as soon as its parent is gone; returns the watch thread where one is needed.

    The parent is ``$CCS_VIZ_PARENT_PID`` when set (so a parent that died before this call is
    noticed too), else the current parent.
    """
    try:
        parent = int(os.environ.get(PARENT_ENV, "") or os.getppid())
    except ValueError:
        parent = os.getppid()
    if parent <= 1:
        return None

    def gone() -> bool:
        return os.getppid() != parent

    if _set_pdeathsig():
        if gone():  # the parent died before the prctl
            os._exit(exit_code)
        return None
    if gone():
        os._exit(exit_code)

    def loop() -> None:
        while not gone():
            time.sleep(POLL_S)
        os._exit(exit_code)

    t = threading.Thread(target=loop, name="watch-parent", daemon=True)
    t.start()
    return t


def _set_pdeathsig() -> bool:
    """SIGKILL this process when its parent thread exits (Linux); False where unavailable."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        return ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def pdeathsig_preexec() -> Callable[[], None] | None:
    """A ``preexec_fn`` that has Linux SIGKILL the child when this process dies; None elsewhere."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        prctl = libc.prctl
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def preexec() -> None:
        prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        if os.getppid() != parent:  # the parent died between fork and prctl
            os._exit(1)

    return preexec
