"""The thesis's published numbers (real ZED Mini images), printed next to ours.

Chapter 5 and section 4.7. Shares are fractions; errors are the thesis's standard
deviations in mm and degrees (position over 18 starting positions, orientation over 69
images with the degenerate 4–5-point cases excluded).
"""

from __future__ import annotations

VALIDATION = {"n_frames": 120, "share_ge4": 0.94, "share_ge6": 0.80, "share_all8": 0.49,
              "circle_rate_mean": 0.80, "circle_rate_std": 0.11,
              "std": {"x": 2.95, "y": 2.47, "z": 2.07, "roll": 0.68, "pitch": 1.98, "yaw": 1.68}}
"""Figure 5.1, Figure 5.3, Tables 5.1 and 5.2 (all lighting conditions)."""

LED = {"n_frames": 93, "share_ge4": 0.98, "share_ge6": 0.91}
"""Figure 5.2: the adequate-LED-light subset of the validation set."""

GAMMAS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
BLOCK_SIZES = (5, 7, 9, 11, 13, 15, 17, 19, 21)
FIG_4_22 = (  # share of training images with >= 4 centres, rows block size, columns gamma (percent)
    (61.8, 71.5, 81.3, 82.1, 84.6, 82.9, 88.6, 90.2, 88.6, 90.2),
    (75.6, 87.0, 86.2, 91.1, 93.5, 92.7, 92.7, 95.9, 94.3, 92.7),
    (77.2, 87.0, 89.4, 94.3, 93.5, 92.7, 94.3, 95.1, 95.1, 92.7),
    (78.0, 84.6, 90.2, 91.9, 91.9, 91.9, 91.9, 91.9, 92.7, 92.7),
    (78.0, 87.0, 91.9, 93.5, 92.7, 95.1, 94.3, 95.1, 92.7, 92.7),
    (82.9, 89.4, 93.5, 93.5, 93.5, 94.3, 95.1, 93.5, 91.9, 92.7),
    (82.9, 87.8, 92.7, 92.7, 92.7, 93.5, 93.5, 92.7, 91.9, 93.5),
    (82.1, 89.4, 91.9, 92.7, 91.1, 91.9, 91.1, 92.7, 91.1, 89.4),
    (83.7, 88.6, 91.9, 91.9, 91.9, 91.9, 91.1, 88.6, 87.8, 85.4),
)
"""Figure 4.22. (Its percentages are multiples of 1/123, so the thesis's "120" training
images were probably 123.) Figure 4.23 is published only as curves; its stated maximum is
84.6 % at (11, 0.7) and (11, 0.8), and the chosen (13, 0.7) gives 82.9 %."""
