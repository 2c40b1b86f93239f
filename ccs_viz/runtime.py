"""What a run's numbers depend on besides the code, the parameters and the inputs: the numeric
libraries and the CPU's vector instructions.

NumPy and OpenCV choose their SIMD code paths when they start (SSE4, AVX2, AVX-512, NEON),
and each path sums and fuses multiply-adds in its own order, so the same recording replayed
on another machine can move a pose by micrometres (seen on the example recording, replayed
on another host). A recording keeps these so that a replay that
does not agree to the last digit can say why, and which tolerance to use.
"""

from __future__ import annotations

import platform
from typing import Any

SIMD_FEATURES = ("AVX512F", "AVX2", "FMA3", "AVX", "SSE42", "ASIMD", "SVE")
"""The CPU features whose presence changes the code paths NumPy and OpenCV take."""


def runtime() -> dict[str, str]:
    """This process's Python, NumPy, OpenCV, machine and SIMD features, as strings."""
    import cv2
    import numpy as np

    return {"python": platform.python_version(), "numpy": np.__version__, "opencv": cv2.__version__,
            "machine": platform.machine(), "simd": _simd()}


def _simd() -> str:
    try:  # NumPy's own run-time detection (a private module, hence the fallback)
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:
        return "unknown"
    return " ".join(f for f in SIMD_FEATURES if features.get(f)) or "none"


def runtime_note(a: dict[str, Any], b: dict[str, Any], label: str) -> str | None:
    """One line naming what differs between runtimes a and b (``label``: which is which), or None
    when nothing known does. A recording made before runtimes were kept ({}) says nothing."""
    changes = [f"{k} {a[k]} → {b[k]}" for k in b if k in a and str(a[k]) != str(b[k])]
    if not changes:
        return None
    return (f"{label}: {', '.join(changes)}: results can differ in their last digits "
            "(--tol-mm, --tol-deg, --tol-px let such differences agree)")
