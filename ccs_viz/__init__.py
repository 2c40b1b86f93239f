"""ccs-viz: the CCS socket-pose pipeline, stage by stage, in Rerun."""

from typing import Any

__all__ = ["__version__"]


def __getattr__(name: str) -> Any:
    # lazily: a process that imports one small module of ccs_viz (the reading child,
    # ``reading.rows_child``) does not load the ccs_pose package for a version string
    if name == "__version__":
        from ccs_pose import __version__

        return __version__
    raise AttributeError(f"module 'ccs_viz' has no attribute {name!r}")
