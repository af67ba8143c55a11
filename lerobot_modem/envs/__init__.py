"""MuJoCo MoDem-V2 Franka tasks as gymnasium envs and LeRobot env types (PRODUCT.md layout).

Importing this package registers the gymnasium ids `lerobot_modem/<task>-v0` and the LeRobot env
types `modem_<task>` (`--env.type=modem_planar_push`, `modem_incline_push`, `modem_bin_pick`,
`modem_in_hand_reorient`).
"""

from lerobot_modem.envs.registration import ENV_ENTRY_POINTS, gym_id, register_envs

register_envs()

from lerobot_modem.envs.configs import (  # noqa: E402
    ModemBinPickEnvConfig,
    ModemEnvConfig,
    ModemInclinePushEnvConfig,
    ModemInHandReorientEnvConfig,
    ModemPlanarPushEnvConfig,
)

__all__ = [
    "ENV_ENTRY_POINTS",
    "ModemBinPickEnvConfig",
    "ModemEnvConfig",
    "ModemInHandReorientEnvConfig",
    "ModemInclinePushEnvConfig",
    "ModemPlanarPushEnvConfig",
    "gym_id",
    "register_envs",
]
