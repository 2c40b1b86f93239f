"""OpenCV's own worker threads, set by each command that runs the pipeline.

The pipeline's OpenCV calls work on crops a few hundred pixels wide, where splitting a
call over threads costs about what it saves (one thread measured a little faster), and
what runs beside the pipeline has the other core: the simulator's render process and
Rerun's encoder threads in ``live``, the other worker in ``tune``. The library leaves the setting alone
(it is process-wide); the commands choose. Results do not depend on it.
"""

from __future__ import annotations

PIPELINE_THREADS = 1


def set_opencv_threads(n: int = PIPELINE_THREADS) -> None:
    import cv2

    cv2.setNumThreads(n)
