"""Simulated CCS Type 1 scenes with exact ground truth: the camera every user has.

``render(R, t_mm, condition, seed, config)`` paints the inlet of ``ccs_pose.model`` in 3-D
(bores with walls, floors and pins, chamfered rims, the J1772 shroud and sleeves, the
housing, the car body and its charge-port door) through a pinhole camera, under one of the
thesis's lighting conditions, with sensor noise, blur and vignetting, a stereo-like depth
map and emulated detector rectangles. The frame's ``truth`` holds the pose and the
projected circles. Same arguments, same bytes.

This package never imports rerun; it depends on numpy and OpenCV only.
"""

from ..frame import Frame, Truth
from .config import SceneConfig
from .lighting import CONDITIONS
from .render import circle_centre_3d, ellipse_centre_px, render
from .sim_source import TRAJECTORIES, SimSource
from .simulate import simulate_dataset
from .trajectory import approach, protocol_labels, random_poses, thesis_protocol

__all__ = ["SceneConfig", "render", "Frame", "Truth", "CONDITIONS", "TRAJECTORIES", "SimSource",
           "simulate_dataset", "random_poses", "thesis_protocol", "protocol_labels", "approach",
           "circle_centre_3d", "ellipse_centre_px"]
