"""Incline push (official `FrankaBinPush-v0`, docs/official_code.md#incline-push).

Push a tethered capsule up a bin tilted 0.4 rad to the goal at its top wall; 3-D action (xyz, the
hand keeps a fixed orientation), top camera, 50 steps, solved when the capsule is within 5 cm of
the goal. At reset the capsule is dropped near the low end and rolls down until the tether holds it
(reset by gravity, as in the official env).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from lerobot_modem.control.task_spaces import INCLINE_PUSH
from lerobot_modem.envs.base import ModemFrankaEnv

SUCCESS_DISTANCE = 0.05
CAPSULE_RADIUS = 0.03


class InclinePushEnv(ModemFrankaEnv):
    task_key: ClassVar[str] = "incline_push"
    action_spec = INCLINE_PUSH
    xml_file = "incline_push.xml"
    object_state_dim = 10  # capsule position (3), capsule quaternion (4), goal position (3)
    home_ee_position = (0.5, 0.22, 1.0)
    home_ee_yaw = INCLINE_PUSH.fixed_yaw
    settle_substeps = 300  # 0.6 s: the capsule rolls down onto the tether

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._obj_qpos = int(self.model.jnt_qposadr[self.model.joint("object").id])
        self._obj_body = self.model.body("object").id
        self._incline = self.model.body("incline").id
        self._goal = self.model.site("goal").id
        mujoco_quat = self.model.body_quat[self._obj_body].copy()
        self._object_quat0 = mujoco_quat  # axis along world x, so it rolls along the slope

    def _reset_task(self, rng: np.random.Generator) -> None:
        # Official: x ~ U[0.48, 0.52], y ~ U[0.125, 0.126], z ~ U[0.945, 0.955]; dropped, then settles.
        pos = np.array([rng.uniform(0.48, 0.52), rng.uniform(0.125, 0.126), rng.uniform(0.945, 0.955)])
        self.data.qpos[self._obj_qpos : self._obj_qpos + 7] = np.concatenate((pos, self._object_quat0))

    @property
    def object_position(self) -> np.ndarray:
        return self.data.xpos[self._obj_body].copy()

    @property
    def goal_position(self) -> np.ndarray:
        return self.data.site_xpos[self._goal].copy()

    def to_incline_frame(self, world: np.ndarray) -> np.ndarray:
        """World point -> bin frame (y down the slope, z normal to the floor, floor top at z = 0)."""
        rot = self.data.xmat[self._incline].reshape(3, 3)
        return rot.T @ (np.asarray(world) - self.data.xpos[self._incline])

    def from_incline_frame(self, local: np.ndarray) -> np.ndarray:
        rot = self.data.xmat[self._incline].reshape(3, 3)
        return self.data.xpos[self._incline] + rot @ np.asarray(local)

    def _object_state(self) -> np.ndarray:
        d = self.data
        return np.concatenate((d.xpos[self._obj_body], d.xquat[self._obj_body], d.site_xpos[self._goal]))

    def _is_solved(self) -> bool:
        distance = np.linalg.norm(self.data.xpos[self._obj_body] - self.data.site_xpos[self._goal])
        return bool(distance < SUCCESS_DISTANCE)
