"""MuJoCo MoDem-V2 Franka tasks as gymnasium envs and LeRobot env types (PRODUCT.md layout).

Importing this package registers the gymnasium ids `lerobot_modem/<task>-v0` and the LeRobot env
types `modem_<task>` (`--env.type=modem_planar_push`).
"""

from lerobot_modem.envs.registration import ENV_ENTRY_POINTS, gym_id, register_envs

register_envs()

from lerobot_modem.envs.configs import ModemEnvConfig, ModemPlanarPushEnvConfig  # noqa: E402

__all__ = ["ENV_ENTRY_POINTS", "ModemEnvConfig", "ModemPlanarPushEnvConfig", "gym_id", "register_envs"]
