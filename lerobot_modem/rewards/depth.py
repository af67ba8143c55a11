"""In-hand reorientation success from the top camera's depth (paper appendix; official
`check_reorient_success`).

With the hand opened and moved away, an upright bottle rises far above the bin floor, so inside
the bin mask many pixels are nearer to the top camera than a depth threshold; a bottle lying on
its side stays below it. Success = at least `min_pixels` masked pixels with 0 < depth <= threshold
(official: 250 pixels). Depth is metric (metres), the same in sim and on the RealSense.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_modem.rewards._checks import as_depth, as_mask, positive


def pixels_nearer_than(depth_m: np.ndarray, mask: np.ndarray, max_depth_m: float) -> int:
    """Number of masked pixels with a valid depth in (0, max_depth_m]; 0 and NaN are invalid readings."""
    depth = as_depth(depth_m, "depth_m")
    region = as_mask(mask, depth.shape)
    positive(max_depth_m, "max_depth_m")
    values = depth[region]
    valid = np.isfinite(values) & (values > 0.0)
    return int(np.count_nonzero(valid & (values <= max_depth_m)))


@dataclass(frozen=True)
class UprightDepthDetector:
    """Attributes:
    max_depth_m: depth (m) from the top camera below which a pixel belongs to something standing
        tall in the bin: camera height above the bin floor minus about 3/4 of the bottle's height.
    min_pixels: how many such pixels make the bottle upright (scale with the image area).
    """

    max_depth_m: float
    min_pixels: int = 250

    def __post_init__(self) -> None:
        positive(self.max_depth_m, "max_depth_m")
        if int(self.min_pixels) < 1:
            raise ValueError(f"min_pixels must be >= 1, got {self.min_pixels}")

    def __call__(self, depth_m: np.ndarray, mask: np.ndarray) -> bool:
        return pixels_nearer_than(depth_m, mask, self.max_depth_m) >= self.min_pixels
