"""Rendered frames of the simulated tasks for the reward-detector tests.

The object is placed directly (qpos + mj_forward), then a camera of the task scene is rendered;
masks come from projecting world-frame regions through the MuJoCo camera model, so no mask is
derived from the images under test.
"""

from __future__ import annotations

import math

import cv2
import gymnasium as gym
import mujoco
import numpy as np

import lerobot_modem.envs  # noqa: F401  (registers the gymnasium ids)


class Scene:
    def __init__(self, task: str, seed: int = 0) -> None:
        self.env = gym.make(f"lerobot_modem/{task}-v0", obs_type="state").unwrapped
        self.env.reset(seed=seed)
        self.model, self.data = self.env.model, self.env.data
        self._object_qpos = int(self.model.jnt_qposadr[self.model.joint("object").id])

    def close(self) -> None:
        self.env.close()

    def place_object(self, position, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        self.data.qpos[self._object_qpos : self._object_qpos + 7] = np.concatenate((position, quat))
        mujoco.mj_forward(self.model, self.data)

    def move_arm_away(self) -> None:
        """Turn the arm to the side (joint 1), out of the top camera's view of the workspace."""
        joint1 = self.model.jnt_qposadr[self.model.joint("joint1").id]
        self.data.qpos[joint1] = 2.0
        mujoco.mj_forward(self.model, self.data)

    def render(self, camera: str, size: int, depth: bool = False) -> np.ndarray:
        renderer = mujoco.Renderer(self.model, size, size)
        try:
            if depth:
                renderer.enable_depth_rendering()
            renderer.update_scene(self.data, camera=camera)
            return renderer.render().copy()
        finally:
            renderer.close()

    def project(self, camera: str, points: np.ndarray, size: int) -> np.ndarray:
        """World points (N, 3) -> pixel (column, row) coordinates in a size x size image."""
        cam = self.model.camera(camera).id
        position, rotation = self.data.cam_xpos[cam], self.data.cam_xmat[cam].reshape(3, 3)
        focal = 0.5 * size / math.tan(math.radians(self.model.cam_fovy[cam]) / 2)
        local = (np.asarray(points) - position) @ rotation  # camera frame: x right, y up, looks along -z
        return np.stack(
            (size / 2 + focal * local[:, 0] / -local[:, 2], size / 2 - focal * local[:, 1] / -local[:, 2]), 1
        )

    def region_mask(self, camera: str, centre, half_x: float, half_y: float, size: int) -> np.ndarray:
        """Mask of a horizontal world rectangle centred on `centre`, as seen by the camera."""
        corners = [np.asarray(centre) + [sx * half_x, sy * half_y, 0.0] for sx in (-1, 1) for sy in (-1, 1)]
        pixels = np.round(self.project(camera, np.array(corners), size)).astype(np.int32)
        mask = np.zeros((size, size), dtype=np.uint8)
        cv2.fillConvexPoly(mask, cv2.convexHull(pixels), 1)
        return mask.astype(bool)
