"""Bin-pick success by image difference (paper appendix; official `check_grasp_success`).

After the episode the arm holds its grasp above the bin, moves out of the camera's way, an image
of the bin is taken, the gripper opens over the drop point, and a second image is taken. A block
that was really held lands in the bin and changes the window around the drop point; an empty grasp
changes nothing. Success = mean absolute difference inside that window above a threshold
(official: 0.15 on [0, 1] images).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_modem.rewards._checks import as_mask, as_rgb


def mean_abs_difference(before: np.ndarray, after: np.ndarray, mask: np.ndarray) -> float:
    """Mean |after - before| over the masked pixels and the colour channels, images in [0, 1]."""
    a, b = as_rgb(before, "before"), as_rgb(after, "after")
    if a.shape != b.shape:
        raise ValueError(f"before and after must have the same shape, got {a.shape} and {b.shape}")
    region = as_mask(mask, a.shape[:2])
    return float(np.abs(b[region] - a[region]).mean())


@dataclass(frozen=True)
class ImageDifferenceDetector:
    """Attributes:
    threshold: smallest mean absolute difference (images in [0, 1]) that counts as a drop.
    """

    threshold: float = 0.15

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"threshold must be in (0, 1) (images in [0, 1]), got {self.threshold}")

    def __call__(self, before: np.ndarray, after: np.ndarray, mask: np.ndarray) -> bool:
        return mean_abs_difference(before, after, mask) > self.threshold
