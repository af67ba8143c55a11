"""Planar push (official `FrankaPlanarPush-v0`, docs/official_code.md#planar-push).

Push a 12 x 4 x 4.2 cm block across the table to a fixed goal 35-40 cm away; 5-D action (xyz +
yaw as cos/sin), right camera, 50 steps, solved when the block is within 5 cm of the goal.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from lerobot_modem.control.task_spaces import PLANAR_PUSH
from lerobot_modem.envs.base import FreeObjectGoalEnv

GOAL = np.array([0.48, -0.1, 0.845])
SUCCESS_DISTANCE = 0.05


class PlanarPushEnv(FreeObjectGoalEnv):
    task_key: ClassVar[str] = "planar_push"
    action_spec = PLANAR_PUSH
    xml_file = "planar_push.xml"
    goal = GOAL
    success_distance = SUCCESS_DISTANCE
    home_ee_position = (0.48, 0.15, 0.92)
    home_ee_yaw = 0.78

    def _reset_task(self, rng: np.random.Generator) -> None:
        # Official reset: x ~ U[0.44, 0.52], y ~ U[0.25, 0.31], z ~ U[0.845, 0.855], no rotation.
        self._place_object(
            np.array([rng.uniform(0.44, 0.52), rng.uniform(0.25, 0.31), rng.uniform(0.845, 0.855)])
        )
