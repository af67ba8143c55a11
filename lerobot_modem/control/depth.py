"""Depth-image encoding shared by the sim cameras and the real RealSense cameras.

LeRobot carries camera frames as uint8 HWC (its env preprocessing asserts uint8 and divides by
255), so depth travels as a 1-channel uint8 image that is *linear in metres*:
`metres = value / 255 * DEPTH_RANGE_M`. One constant for sim and real keeps the units identical
(docs/tasks.md#depth: depth is metric in both). 2.5 m covers every fixed camera's view of the workspace
(the top camera is 1.4 m above the table) at about 1 cm per step.
"""

from __future__ import annotations

import numpy as np

DEPTH_RANGE_M = 2.5


def depth_to_uint8(depth_m: np.ndarray) -> np.ndarray:
    """Metres -> uint8, linear over [0, DEPTH_RANGE_M]; farther (or invalid) pixels saturate."""
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=DEPTH_RANGE_M, posinf=DEPTH_RANGE_M)
    return np.round(np.clip(depth / DEPTH_RANGE_M, 0.0, 1.0) * 255.0).astype(np.uint8)


def uint8_to_depth(encoded: np.ndarray) -> np.ndarray:
    """uint8 -> metres (float32), the inverse of `depth_to_uint8` up to its 1 cm quantisation."""
    return np.asarray(encoded, dtype=np.float32) * (DEPTH_RANGE_M / 255.0)
