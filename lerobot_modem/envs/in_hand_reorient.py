"""In-hand reorient with the 10-DoF hand (official `FrankaBinReorient-v0`, docs/official_code.md#in-hand-reorient).

A bottle lies on its side in the bin; stand it upright (cap up), then leave the hand in the
official end pose, lifted clear. 15-D action (xyz, yaw as cos/sin, 10 hand joint targets), left +
right cameras, 150 steps. Solved = all of: bottle upright (its axis' world z > 0.999, ~2.6 deg),
bottle xy inside the EE workspace, TF_MCP in (0.5, 1.0), FF_MCP in (0.75, 1.25), PF_MCP in
(0.5, 1.0), EE z in (1.05, 1.1) -- the official test. Our bottle is smaller than the official one
(body radius 3.5 cm instead of ~5.9 cm) to suit our smaller primitive hand.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from lerobot_modem.control.task_spaces import IN_HAND_REORIENT
from lerobot_modem.envs.base import ModemFrankaEnv

UPRIGHT_COS = 0.999
BOTTLE_RADIUS = 0.035
# bottle frame: bottom at z = -0.05, neck from 0.05 to 0.12 (pinched at 0.095), cap top at 0.132
NECK_OFFSET = 0.095
BOTTOM_OFFSET = 0.05


class InHandReorientEnv(ModemFrankaEnv):
    task_key: ClassVar[str] = "in_hand_reorient"
    action_spec = IN_HAND_REORIENT
    xml_file = "in_hand_reorient.xml"
    end_effector = "dmanus"
    object_state_dim = 10  # bottle position (3), quaternion (4), axis direction (3)
    home_ee_position = (0.5, 0.0, 1.05)
    home_ee_yaw = math.pi / 2
    home_hand_positions = (0.0,) * 10
    default_joint_step_limits = (0.15, 0.25, 0.1, 0.25, 0.1, 0.1, 0.6)  # official BinReorient

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._obj_qpos = int(self.model.jnt_qposadr[self.model.joint("object").id])
        self._obj_body = self.model.body("object").id
        self._obj_dof = int(self.model.jnt_dofadr[self.model.joint("object").id])
        names = self.action_spec.hand_joint_names
        self._mcp = {f: names.index(f"{f}_mcp") for f in ("tf", "ff", "pf")}

    def _reset_task(self, rng: np.random.Generator) -> None:
        # Official: x ~ U[0.475, 0.525], y ~ U[-0.025, 0.025], lying on its side, euler
        # (pi/2, U[pi/2, 2pi], 0): a random heading of the bottle's axis.
        heading = rng.uniform(math.pi / 2, 2 * math.pi)
        lie = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])  # pi/2 about x
        turn = np.array([math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2)])
        quat = _quat_mul(turn, lie)
        pos = np.array([rng.uniform(0.475, 0.525), rng.uniform(-0.025, 0.025), 0.83 + BOTTLE_RADIUS + 0.002])
        self.data.qpos[self._obj_qpos : self._obj_qpos + 7] = np.concatenate((pos, quat))

    @property
    def object_position(self) -> np.ndarray:
        return self.data.xpos[self._obj_body].copy()

    @property
    def object_axis(self) -> np.ndarray:
        """Unit vector from the bottle's bottom to its cap (world frame)."""
        return self.data.xmat[self._obj_body].reshape(3, 3)[:, 2].copy()

    @property
    def object_angular_velocity(self) -> np.ndarray:
        """Bottle angular velocity (rad/s, the free joint's rotational part)."""
        return self.data.qvel[self._obj_dof + 3 : self._obj_dof + 6].copy()

    def _object_state(self) -> np.ndarray:
        d = self.data
        return np.concatenate((d.xpos[self._obj_body], d.xquat[self._obj_body], self.object_axis))

    def _is_solved(self) -> bool:
        spec = self.action_spec
        upright = self.object_axis[2] > UPRIGHT_COS
        xy = self.data.xpos[self._obj_body][:2]
        inside = bool(np.all(xy > spec.position_low[:2]) and np.all(xy < spec.position_high[:2]))
        hand = self.hand_positions
        end_pose = (
            0.5 < hand[self._mcp["tf"]] < 1.0
            and 0.75 < hand[self._mcp["ff"]] < 1.25
            and 0.5 < hand[self._mcp["pf"]] < 1.0
        )
        lifted = 1.05 < self.ee_position[2] < 1.1
        return bool(upright and inside and end_pose and lifted)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )
