"""Optional dependencies (camera SDKs, onnxruntime): imported where used, with a message that
tells a missing package from an installed one that does not load.

"pip install pyrealsense2" is the wrong advice when pyrealsense2 is installed but was built
against another numpy, or lacks a shared library: the user would reinstall the same thing.
"""

from __future__ import annotations

import importlib
from types import ModuleType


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
