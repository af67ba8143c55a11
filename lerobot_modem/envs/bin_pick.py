"""Bin pick (official `FrankaBinPick-v0`, modemv2_official.md §3.3).

Pick a 6" x 2" x 2" block lying anywhere in a bin and lift it about 25 cm; 6-D action (xyz, yaw as
cos/sin, gripper), left + right cameras, 100 steps, solved when the block is within 7.5 cm of
(0.5, 0, 1.1). The official env also adds hidden roll/pitch noise to every action (§1.7); our hand
keeps roll and pitch fixed, so that noise is not reproduced.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from lerobot_modem.control.task_spaces import BIN_PICK
from lerobot_modem.envs.base import ModemFrankaEnv

GOAL = np.array([0.5, 0.0, 1.1])
SUCCESS_DISTANCE = 0.075


class BinPickEnv(ModemFrankaEnv):
    task_key: ClassVar[str] = "bin_pick"
    task_description = "Pick the red block out of the bin and lift it high above the bin."
    action_spec = BIN_PICK
    xml_file = "bin_pick.xml"
    default_cameras = ("left", "right")
    episode_length = 100
    object_state_dim = 10  # block position (3), block quaternion (4), goal position (3)
    home_ee_position = (0.5, 0.0, 1.05)
    home_ee_yaw = math.pi / 2
    default_joint_step_limits = (0.15, 0.25, 0.1, 0.25, 0.1, 0.1, 0.35)  # official BinPick

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._obj_qpos = int(self.model.jnt_qposadr[self.model.joint("object").id])
        self._obj_body = self.model.body("object").id

    def _reset_task(self, rng: np.random.Generator) -> None:
        # Official: x ~ U[0.4, 0.6], y ~ U[-0.2, 0.2], z = 0.855, yaw ~ U[-pi/2, pi/2].
        yaw = rng.uniform(-math.pi / 2, math.pi / 2)
        pos = np.array([rng.uniform(0.4, 0.6), rng.uniform(-0.2, 0.2), 0.856])
        quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        self.data.qpos[self._obj_qpos : self._obj_qpos + 7] = np.concatenate((pos, quat))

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
