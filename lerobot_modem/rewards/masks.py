"""Image regions for the detectors, configured per camera in pixels (docs/hardware.md)."""

from __future__ import annotations

import numpy as np


def rectangle_mask(shape: tuple[int, int], top: int, bottom: int, left: int, right: int) -> np.ndarray:
    """Boolean (H, W) mask of rows [top, bottom) and columns [left, right) (the official crop window)."""
    height, width = int(shape[0]), int(shape[1])
    if not (0 <= top < bottom <= height and 0 <= left < right <= width):
        raise ValueError(
            f"mask rectangle must satisfy 0 <= top < bottom <= {height} and 0 <= left < right <= {width}, "
            f"got top={top}, bottom={bottom}, left={left}, right={right}"
        )
    mask = np.zeros((height, width), dtype=bool)
    mask[top:bottom, left:right] = True
    return mask


def window_mask(shape: tuple[int, int], centre_row: int, centre_col: int, half_size: int) -> np.ndarray:
    """Square window of side 2*half_size around a pixel, cut at the image border (bin-pick drop point)."""
    height, width = int(shape[0]), int(shape[1])
    if half_size <= 0:
        raise ValueError(f"half_size must be > 0 pixels, got {half_size}")
    if not (0 <= centre_row < height and 0 <= centre_col < width):
        raise ValueError(
            f"window centre (row={centre_row}, col={centre_col}) must lie inside the image {height}x{width}"
        )
    return rectangle_mask(
        shape,
        max(0, centre_row - half_size),
        min(height, centre_row + half_size),
        max(0, centre_col - half_size),
        min(width, centre_col + half_size),
    )
