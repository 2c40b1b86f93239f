"""numpy.linalg's kernels for the many tiny matrices of a frame, without the wrappers' overhead.

On a 3×3 (or a batch of ten), ``np.linalg.eigh``, ``inv`` and ``solve`` spend several times
their LAPACK call in argument checks, type dispatch and an error-state context — and the
robust method makes about a hundred such calls a frame. These call the same gufuncs the
wrappers call, so the results are the same bit for bit (another solver — cv2.eigen, a closed
form — differs in the last bits, which later steps turn into other edge picks: a result
change, not just noise). For finite float64 input: a singular matrix gives inf/NaN (and
numpy's RuntimeWarning) where the wrappers raise LinAlgError, so callers whose matrices can be
singular must check the result, or use numpy.linalg itself.
"""

from __future__ import annotations

import numpy as np

try:
    from numpy.linalg import _umath_linalg as _KERNELS
except ImportError:  # pragma: no cover - a numpy that moved its kernels: the public wrappers
    _KERNELS = None


def eigh(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.linalg.eigh(S)`` (lower triangle, eigenvalues ascending, vectors as columns)."""
    if _KERNELS is None:  # pragma: no cover
        return np.linalg.eigh(S)
    return _KERNELS.eigh_lo(S, signature="d->dd")


def inv(A: np.ndarray) -> np.ndarray:
    """``np.linalg.inv(A)`` for one or a stack of square matrices."""
    if _KERNELS is None:  # pragma: no cover
        return np.linalg.inv(A)
    return _KERNELS.inv(A, signature="d->d")


def solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(A, B)`` with B a matrix (or a stack of them, ``(..., n, k)``), not a vector."""
    if _KERNELS is None:  # pragma: no cover
        return np.linalg.solve(A, B)
    return _KERNELS.solve(A, B, signature="dd->d")
