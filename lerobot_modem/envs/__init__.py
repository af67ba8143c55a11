"""MuJoCo MoDem-V2 Franka tasks as gymnasium envs and LeRobot env types (docs/tasks.md).

Importing this package registers the gymnasium ids `lerobot_modem/<task>-v0` and the LeRobot env
types `modem_<task>` (`--env.type=modem_planar_push`, `modem_incline_push`, `modem_bin_pick`,
`modem_in_hand_reorient`).

| task key | action (normalised [-1, 1]) | cameras | steps | agent_pos | environment_state |
|---|---|---|---|---|---|
| planar_push | 5: xyz, yaw cos/sin | right | 50 | 23 | 10 |
| incline_push | 3: xyz | top | 50 | 23 | 10 |
| bin_pick | 6: xyz, yaw cos/sin, gripper | left, right | 100 | 23 | 10 |
| in_hand_reorient | 15: xyz, yaw cos/sin, 10 hand joints | left, right | 150 | 41 | 10 |

Observations: {"pixels": {cam: (H, W, 3) uint8 [, f"{cam}_depth": (H, W, 1) uint8]},
"agent_pos": float32} in `pixels` mode; `state` adds "environment_state" and renders nothing;
`pixels_state` has both; with depth on, obs["depth"][cam] holds metres as float32. `info` carries
"is_success" and the safety monitor's "safety_*" entries. Scripted experts: `experts.make_expert`.
"""

from lerobot_modem.envs.registration import gym_id, register_envs

register_envs()

from lerobot_modem.envs.configs import (  # noqa: E402
    ModemBinPickEnvConfig,
    ModemEnvConfig,
    ModemInclinePushEnvConfig,
    ModemInHandReorientEnvConfig,
    ModemPlanarPushEnvConfig,
)

__all__ = [
    "ModemBinPickEnvConfig",
    "ModemEnvConfig",
    "ModemInHandReorientEnvConfig",
    "ModemInclinePushEnvConfig",
    "ModemPlanarPushEnvConfig",
    "gym_id",
    "register_envs",
]
