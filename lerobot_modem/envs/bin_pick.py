"""Bin pick (official `FrankaBinPick-v0`, docs/official_code.md#bin-pick).

Pick a 6" x 2" x 2" block lying anywhere in a bin and lift it about 25 cm; 6-D action (xyz, yaw as
cos/sin, gripper), left + right cameras, 100 steps, solved when the block is within 7.5 cm of
(0.5, 0, 1.1). The official env also adds hidden roll/pitch noise to every action
(docs/official_code.md#hidden-action-noise); our hand keeps roll and pitch fixed, so that noise is
not reproduced.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from lerobot_modem.control.task_spaces import BIN_PICK
from lerobot_modem.envs.base import FreeObjectGoalEnv

GOAL = np.array([0.5, 0.0, 1.1])
SUCCESS_DISTANCE = 0.075


class BinPickEnv(FreeObjectGoalEnv):
    task_key: ClassVar[str] = "bin_pick"
    action_spec = BIN_PICK
    xml_file = "bin_pick.xml"
    goal = GOAL
    success_distance = SUCCESS_DISTANCE
    home_ee_position = (0.5, 0.0, 1.05)
    home_ee_yaw = math.pi / 2
    default_joint_step_limits = (0.15, 0.25, 0.1, 0.25, 0.1, 0.1, 0.35)  # official BinPick

    def _reset_task(self, rng: np.random.Generator) -> None:
        # Official: x ~ U[0.4, 0.6], y ~ U[-0.2, 0.2], z = 0.855, yaw ~ U[-pi/2, pi/2].
        yaw = rng.uniform(-math.pi / 2, math.pi / 2)
        self._place_object(np.array([rng.uniform(0.4, 0.6), rng.uniform(-0.2, 0.2), 0.856]), yaw)
