"""Push-task success by colour in LUV space over an image mask (paper appendix; official ColorThreshold).

The official detector crops a window of the first camera, converts RGB to CIE LUV, takes the mean
chroma (u, v) and calls the step solved when the angle between that chroma and a configured
direction `target_uv` is below a threshold: the object's colour has covered the goal region.
The hue angle ignores brightness (L) and saturation, so it tolerates lighting changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_modem.rewards._checks import as_mask, as_rgb, positive


def mean_uv(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mean LUV chroma (u, v) of the masked pixels of an RGB image (uint8 or float in [0, 1])."""
    rgb = as_rgb(image, "image")
    region = as_mask(mask, rgb.shape[:2])
    luv = cv2.cvtColor(rgb, cv2.COLOR_RGB2Luv)  # float input: L in [0, 100], u and v unscaled
    return luv[region][:, 1:].mean(axis=0).astype(np.float64)


def uv_angle(uv: np.ndarray, target_uv: tuple[float, float]) -> float:
    """Angle (rad) between a chroma vector and the target direction; pi for a grey (zero) chroma."""
    target = np.asarray(target_uv, dtype=np.float64)
    if target.shape != (2,) or not np.all(np.isfinite(target)) or np.linalg.norm(target) == 0.0:
        raise ValueError(f"target_uv must be two finite numbers, not both zero, got {target_uv}")
    norm = float(np.linalg.norm(uv))
    if norm < 1e-9:
        return math.pi
    cosine = float(np.dot(uv, target) / (norm * np.linalg.norm(target)))
    return math.acos(min(1.0, max(-1.0, cosine)))


@dataclass(frozen=True)
class LuvColourDetector:
    """Push success: the masked region's mean LUV chroma points within `max_angle` of `target_uv`.

    Attributes:
        target_uv: chroma direction (u, v) of the object colour, e.g. from `mean_uv` over an image
            of the object at the goal; the official config for a green object is (0, 0.55) in its units.
        max_angle: largest angle (rad) between the region's chroma and `target_uv` counted as solved.
        min_chroma: smallest chroma magnitude counted (grey regions have no meaningful hue).
    """

    target_uv: tuple[float, float]
    max_angle: float = 0.35
    min_chroma: float = 5.0

    def __post_init__(self) -> None:
        uv_angle(np.array([1.0, 0.0]), self.target_uv)  # validates target_uv
        if not 0.0 < self.max_angle < math.pi:
            raise ValueError(f"max_angle must be in (0, pi) rad, got {self.max_angle}")
        if self.min_chroma < 0.0:
            raise ValueError(f"min_chroma must be >= 0, got {self.min_chroma}")

    def angle(self, image: np.ndarray, mask: np.ndarray) -> float:
        return uv_angle(mean_uv(image, mask), self.target_uv)

    def __call__(self, image: np.ndarray, mask: np.ndarray) -> bool:
        uv = mean_uv(image, mask)
        if float(np.linalg.norm(uv)) < self.min_chroma:
            return False
        return uv_angle(uv, self.target_uv) < self.max_angle


def push_rewards(
    images: np.ndarray, mask: np.ndarray, detector: LuvColourDetector, min_solved_steps: int = 5
) -> tuple[np.ndarray, bool]:
    """Per-step sparse rewards of one push episode and its success (official: >= 5 solved steps).

    `images[t]` is the frame observed after action t, so `rewards[t]` is the reward of step t.
    """
    frames = np.asarray(images)
    if frames.ndim != 4:
        raise ValueError(f"images must be a (T, H, W, 3) stack of frames, got shape {frames.shape}")
    positive(min_solved_steps, "min_solved_steps")
    rewards = np.array([float(detector(frame, mask)) for frame in frames], dtype=np.float32)
    return rewards, bool(rewards.sum() >= min_solved_steps)
