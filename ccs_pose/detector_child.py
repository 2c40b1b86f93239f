"""The child of ``detector_vet.vet``: load one model and run the detector's probe under a memory cap.

Exit 0 when it loads and runs, 3 with the detector's one-line reason on stdout, 4 when it
ran out of the ``RLIMIT_AS`` the parent's cap sets.
"""

from __future__ import annotations

import resource
import sys

from .limits import MAX_MODEL_MEMORY_BYTES


def main(path: str, backend: str, size: str) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MAX_MODEL_MEMORY_BYTES, MAX_MODEL_MEMORY_BYTES))
    from .detector import DetectorError, YoloDetector  # after the cap: onnxruntime's own allocations count

    try:
        hw = None if size == "none" else tuple(int(v) for v in size.split("x"))
        YoloDetector(path, backend=backend, input_size=hw, vetted=True)
    except DetectorError as e:
        print(str(e), flush=True)
        sys.exit(3)
    except MemoryError:
        sys.exit(4)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3])
