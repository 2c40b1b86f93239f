"""Load an ONNX model once in a memory-capped child process before this process loads it.

A model file is a program for onnxruntime: its graph decides how much memory an inference
takes (one flipped byte in an ``Expand``'s shape made a 40 kB model allocate 23 GB, found by
the Hypothesis test of model loading), and no check of the file short of running it bounds
that. So ``vet(path, backend)`` has a child (``python -m ccs_pose.detector_child``) load the model
and run the detector's own probe inference under ``RLIMIT_AS`` = ``limits.MAX_MODEL_MEMORY_BYTES``;
only a model that passes is loaded here. Inference on camera frames has the probe's shapes
(the network input is fixed), so it needs what the probe needed. About a second per model.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from .limits import MAX_MODEL_MEMORY_BYTES

TIMEOUT_S = 120.0
CHILD = "ccs_pose.detector_child"
"""The child's module (it imports the detector; this module does not, so the two form no cycle)."""


def vet(path: Path, backend: str, input_size: tuple[int, int] | None = None) -> str | None:
    """None when the model loads and runs within the caps; else the one-line reason it does not."""
    size = "none" if input_size is None else f"{input_size[0]}x{input_size[1]}"
    try:
        proc = subprocess.run([sys.executable, "-m", CHILD, str(path), backend, size], capture_output=True,
                              text=True, errors="replace", timeout=TIMEOUT_S,
                              env={**os.environ, "OMP_NUM_THREADS": "1"})
    except subprocess.TimeoutExpired:
        return f"{path}: loading and one inference took over {TIMEOUT_S:.0f} s in a test process; not loaded"
    if proc.returncode == 0:
        return None
    lines = proc.stdout.strip().splitlines()
    if proc.returncode == 3 and lines:
        return lines[-1]
    why = "out of memory" if proc.returncode == 4 else f"exit {proc.returncode}"
    return (f"{path}: the model needs more than {MAX_MODEL_MEMORY_BYTES >> 20} MB (or crashed) for one inference "
            f"in a test process ({why}); not loaded")
