"""Input checks shared by the detectors: every bad input names its field and the expectation."""

from __future__ import annotations

import numpy as np


def as_rgb(image: np.ndarray, field: str) -> np.ndarray:
    """RGB image (H, W, 3) as float32 in [0, 1]; uint8 is scaled by 1/255, floats must be in [0, 1]."""
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"{field} must be an RGB image of shape (H, W, 3), got shape {arr.shape}")
    if arr.dtype == np.uint8:
        return arr.astype(np.float32) / 255.0
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(f"{field} must be uint8 or float in [0, 1], got dtype {arr.dtype}")
    if not np.all(np.isfinite(arr)) or arr.min() < 0.0 or arr.max() > 1.0:
        raise ValueError(f"{field} as a float image must have finite values in [0, 1]")
    return arr.astype(np.float32)


def as_mask(mask: np.ndarray, shape: tuple[int, int], field: str = "mask") -> np.ndarray:
    """Boolean (H, W) mask matching an image of `shape`, with at least one pixel set."""
    arr = np.asarray(mask)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.shape != tuple(shape):
        raise ValueError(f"{field} must have the image's shape {tuple(shape)}, got {arr.shape}")
    arr = arr.astype(bool)
    if not arr.any():
        raise ValueError(f"{field} selects no pixel; configure a non-empty region")
    return arr


def as_depth(depth: np.ndarray, field: str) -> np.ndarray:
    """Metric depth (H, W) or (H, W, 1) in metres as float32 (NaN/inf kept: treated as invalid)."""
    arr = np.asarray(depth)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2:
        raise ValueError(f"{field} must be a depth image of shape (H, W) or (H, W, 1), got {np.shape(depth)}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(
            f"{field} must be metric depth in metres (float), got dtype {arr.dtype}; "
            "decode uint8 depth with lerobot_modem.control.depth.uint8_to_depth first"
        )
    return arr.astype(np.float32)


def positive(value: float, field: str) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"{field} must be a finite value > 0, got {value}")
    return value
