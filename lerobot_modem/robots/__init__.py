"""Real robots as LeRobot `Robot`s (docs/hardware.md): importing this package registers their types.

`--robot.type=modem_franka` (Franka arm + Franka Hand via franky-control) and
`--robot.type=modem_dmanus` (10-DoF D'Manus hand on a Dynamixel bus) and
`--robot.type=modem_franka_dmanus` (the arm carrying the hand, for in-hand reorientation) and
`--robot.type=modem_sim` (a simulated task behind the same interface, for runs without hardware).
"""

from lerobot_modem.robots.dmanus import DMANUS_MOTOR_IDS, ModemDManus, ModemDManusConfig
from lerobot_modem.robots.franka import PROPRIOCEPTION_NAMES, ModemFranka, ModemFrankaConfig
from lerobot_modem.robots.franka_dmanus import ModemFrankaDManus, ModemFrankaDManusConfig
from lerobot_modem.robots.gym_env import RobotTaskEnv
from lerobot_modem.robots.safety import FaultRecord, SafetyLog, SafetyStopError
from lerobot_modem.robots.sim import ModemSim, ModemSimConfig

__all__ = [
    "DMANUS_MOTOR_IDS",
    "ModemDManus",
    "ModemDManusConfig",
    "PROPRIOCEPTION_NAMES",
    "RobotTaskEnv",
    "FaultRecord",
    "ModemFranka",
    "ModemFrankaConfig",
    "ModemFrankaDManus",
    "ModemFrankaDManusConfig",
    "ModemSim",
    "ModemSimConfig",
    "SafetyLog",
    "SafetyStopError",
]
