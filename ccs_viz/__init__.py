"""ccs-viz: the CCS socket-pose pipeline, stage by stage, in Rerun."""

__all__ = ["__version__"]


def __getattr__(name: str) -> str:
    # lazily: a process that imports one small module of ccs_viz (the reading child,
    # ``reading.rows_child``) does not load the ccs_pose package for a version string
    if name == "__version__":
        from ccs_pose import __version__

        return __version__
    raise AttributeError(f"module 'ccs_viz' has no attribute {name!r}")
