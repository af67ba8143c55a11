"""lerobot-modem: MoDem-V2 as a native LeRobot plugin.

Importing this package registers every type we ship with LeRobot's registries (policy
`modem_v2`, and — as they land — env types `modem_<task>`, robots and teleoperators).
"""

import lerobot_modem.envs  # noqa: F401  (gymnasium ids + `--env.type=modem_<task>`)
import lerobot_modem.rewards  # noqa: F401  (real-world sparse reward detectors)
import lerobot_modem.robots  # noqa: F401  (modem_franka, modem_dmanus, modem_franka_dmanus)
import lerobot_modem.teleoperators  # noqa: F401  (modem_scripted_expert, modem_ee_delta)
from lerobot_modem.policy import (  # noqa: F401
    ModemV2Config,
    ModemV2Policy,
    make_modem_v2_pre_post_processors,
)

__all__ = ["ModemV2Config", "ModemV2Policy", "make_modem_v2_pre_post_processors"]
__version__ = "0.1.0"
