"""Planar push (official `FrankaPlanarPush-v0`, modemv2_official.md §3.1).

Push a 12 x 4 x 4.2 cm block across the table to a fixed goal 35-40 cm away; 5-D action (xyz +
yaw as cos/sin), right camera, 50 steps, solved when the block is within 5 cm of the goal.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from lerobot_modem.control.task_spaces import PLANAR_PUSH
from lerobot_modem.envs.base import ModemFrankaEnv

GOAL = np.array([0.48, -0.1, 0.845])
SUCCESS_DISTANCE = 0.05


class PlanarPushEnv(ModemFrankaEnv):
    task_key: ClassVar[str] = "planar_push"
    task_description = "Push the red block across the table to the goal position."
    action_spec = PLANAR_PUSH
    xml_file = "planar_push.xml"
    default_cameras = ("right",)
    episode_length = 50
    object_state_dim = 10  # block position (3), block quaternion (4), goal position (3)
    home_ee_position = (0.48, 0.15, 0.92)
    home_ee_yaw = 0.78

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        joint = self.model.joint("object")
        self._obj_qpos = int(self.model.jnt_qposadr[joint.id])
        self._obj_body = self.model.body("object").id

    def _reset_task(self, rng: np.random.Generator) -> None:
        # Official reset: x ~ U[0.44, 0.52], y ~ U[0.25, 0.31], z ~ U[0.845, 0.855], no rotation.
        pos = np.array([rng.uniform(0.44, 0.52), rng.uniform(0.25, 0.31), rng.uniform(0.845, 0.855)])
        self.data.qpos[self._obj_qpos : self._obj_qpos + 7] = np.concatenate((pos, [1.0, 0.0, 0.0, 0.0]))

    @property
    def object_position(self) -> np.ndarray:
        return self.data.xpos[self._obj_body].copy()

    @property
    def object_yaw(self) -> float:
        w, x, y, z = self.data.xquat[self._obj_body]
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    @property
    def goal_position(self) -> np.ndarray:
        return GOAL.copy()

    def _object_state(self) -> np.ndarray:
        return np.concatenate((self.data.xpos[self._obj_body], self.data.xquat[self._obj_body], GOAL))

    def _is_solved(self) -> bool:
        return bool(np.linalg.norm(self.data.xpos[self._obj_body] - GOAL) < SUCCESS_DISTANCE)
