"""The MoDem-V2 policy: config, world model, planner, LeRobot policy class and processors."""

from lerobot_modem.policy.configuration_modem_v2 import METHOD_PRESETS, ModemV2Config
from lerobot_modem.policy.modeling_modem_v2 import EPISODE_SUCCESS, RETURN_TO_GO, ModemV2Policy
from lerobot_modem.policy.processor_modem_v2 import make_modem_v2_pre_post_processors

__all__ = [
    "EPISODE_SUCCESS",
    "METHOD_PRESETS",
    "ModemV2Config",
    "ModemV2Policy",
    "RETURN_TO_GO",
    "make_modem_v2_pre_post_processors",
]
