"""ccs-viz: the CCS socket-pose pipeline, stage by stage, in Rerun."""

from ccs_pose import __version__

__all__ = ["__version__"]
