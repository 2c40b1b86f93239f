"""The robot in the loop: the xArm 5's kinematics, inverse kinematics with the rotation a
5-DoF arm cannot take, hand-eye calibration and the robot files of a dataset.

Frames, stated once: base (the xArm's, z up, millimetres); TCP (the flange, tool z out of
it); camera (OpenCV's); socket (docs/socket-model.md). A transform ``(R, t)`` named ``a → b`` maps
X_b = R X_a + t, as the pipeline's pose does (socket → camera).
"""
