"""Optional dependencies (camera SDKs, onnxruntime): imported where used, with a message that
tells a missing package from an installed one that does not load; and OpenCV's log level,
whose API moved between the versions the project admits.

"pip install pyrealsense2" is the wrong advice when pyrealsense2 is installed but was built
against another numpy, or lacks a shared library: the user would reinstall the same thing.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

import cv2

OPENCV_SILENT, OPENCV_ERRORS = 0, 2
"""OpenCV's ``cv::utils::logging`` levels LOG_LEVEL_SILENT and LOG_LEVEL_ERROR."""


@contextmanager
def opencv_log_level(level: int) -> Iterator[None]:
    """OpenCV's own log at ``level`` for the duration (``cv2.utils.logging`` from OpenCV 4.13,
    ``cv2.setLogLevel`` before it)."""
    log = getattr(cv2.utils, "logging", cv2)
    before = log.getLogLevel()
    log.setLogLevel(level)
    try:
        yield
    finally:
        log.setLogLevel(before)


def preload_libusb() -> bool:
    """Load the libusb that the ``libusb-package`` wheel ships, for camera SDKs linked against it.

    pyrealsense2's Linux wheels need ``libusb-1.0.so.0`` from the system (``apt-get install
    libusb-1.0-0``); a fresh machine may lack it. Once a library with that soname is loaded
    globally, the dynamic linker takes it for the SDK's dependency, so nothing need be installed
    system-wide. True when it was loaded (False elsewhere, or when the wheel is absent).
    """
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        import libusb_package

        path = libusb_package.get_library_path()
        if path is None:
            return False
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
        return True
    except (ImportError, OSError, AttributeError):
        return False


def optional_import(name: str, install_hint: str, error: type[Exception]) -> ModuleType:
    """``import name``, or ``error(install_hint)`` when it is not installed, or ``error`` naming
    the import's own first line when it is installed but broken."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name is None or name == e.name or name.startswith(e.name + "."):
            raise error(install_hint) from None
        raise error(f"{name} is installed but cannot be imported: {_first_line(e)}") from None
    except (ImportError, OSError) as e:  # a wrong numpy ABI, a missing shared library
        raise error(f"{name} is installed but cannot be imported: {_first_line(e)}") from None


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__
