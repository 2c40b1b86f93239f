"""Optional dependencies (camera SDKs, onnxruntime): imported where used, with a message that
tells a missing package from an installed one that does not load.

"pip install pyrealsense2" is the wrong advice when pyrealsense2 is installed but was built
against another numpy, or lacks a shared library: the user would reinstall the same thing.
"""

from __future__ import annotations

import importlib
from types import ModuleType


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
