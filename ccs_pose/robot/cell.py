"""A simulated charging cell: where the socket is in the robot's base frame, and how the
camera is mounted on the flange (the hand-eye transform a calibration must find).

The mounting follows the thesis (Listing A.5, x_rob = t_z, y_rob = t_x, z_rob = t_y): the
camera looks along the tool's x axis with its image "down" along the flange axis, so the
fixed axis permutation of the ``robot`` result field is this mount with no offset and no tilt.
A simulated cell tilts the camera by a few degrees and moves it off the flange by a few
centimetres, differently for every seed, so a calibration has something to find.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .transforms import exp_rotation, make, rot_z

NOMINAL_MOUNT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Camera → TCP rotation of the thesis's mounting: camera z (optical axis) = tool x."""


@dataclass(frozen=True)
class Cell:
    socket_in_base: np.ndarray
    """Socket → base, 4×4 mm: the parked car's inlet, fixed while the arm moves."""
    hand_eye: np.ndarray
    """Camera → TCP, 4×4 mm (X_tcp = R X_cam + t)."""

    @classmethod
    def for_seed(cls, seed: int) -> Cell:
        """The cell of a simulator seed (the same for every approach of that seed)."""
        return cls.random(np.random.default_rng([int(seed), 0xCE11]))

    @classmethod
    def random(cls, rng: np.random.Generator) -> Cell:
        """A car parked 650–750 mm in front of the base, turned by up to ±10°, its inlet rolled by
        up to ±3°; a camera tilted by up to ±4° about each axis and 20–60 mm ahead of, ±30 mm
        beside and 40–80 mm above the flange."""
        yaw = np.radians(rng.uniform(-10.0, 10.0))
        roll = np.radians(rng.uniform(-3.0, 3.0))
        z = rot_z(yaw) @ np.array([1.0, 0.0, 0.0])  # into the face, away from the robot
        y = np.array([0.0, 0.0, -1.0])  # down
        R_s = np.column_stack([np.cross(y, z), y, z]) @ exp_rotation([0.0, 0.0, roll])
        p_s = np.array([rng.uniform(650.0, 750.0), rng.uniform(-60.0, 60.0), rng.uniform(250.0, 400.0)])
        tilt = np.radians(rng.uniform(-4.0, 4.0, size=3))
        R_c = NOMINAL_MOUNT @ exp_rotation(tilt)
        t_c = np.array([rng.uniform(20.0, 60.0), rng.uniform(-30.0, 30.0), rng.uniform(-80.0, -40.0)])
        return cls(socket_in_base=make(R_s, p_s), hand_eye=make(R_c, t_c))
