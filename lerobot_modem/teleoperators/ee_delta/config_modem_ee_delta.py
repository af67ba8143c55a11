"""`--teleop.type=modem_ee_delta`: LeRobot's end-effector teleoperators on our absolute EE action."""

from __future__ import annotations

import math
from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_modem.control.task_spaces import TASK_ACTION_SPACES
from lerobot_modem.utils.config_errors import shows_config_errors


@TeleoperatorConfig.register_subclass("modem_ee_delta")
@shows_config_errors
@dataclass
class ModemEEDeltaConfig(TeleoperatorConfig):
    """Integrates a delta teleoperator (`gamepad`, `keyboard_ee`: delta_x/y/z and gripper 0 close /
    1 stay / 2 open) into the absolute, normalised TCP target our robots take.

    Attributes:
        source_type: the LeRobot teleoperator type giving the deltas (`gamepad`, `keyboard_ee`).
        source_use_gripper: let it command the gripper (LeRobot's `use_gripper`).
        task: task key whose action space the robot takes.
        robot_id: id of the connected robot to start from (None: the only one).
        step_m: TCP displacement per unit delta per control step (m).
    """

    source_type: str = "gamepad"
    source_use_gripper: bool = True
    task: str = "bin_pick"
    robot_id: str | None = None
    step_m: float = 0.01

    def source_config(self) -> TeleoperatorConfig:
        """The source teleoperator's config (its defaults, plus `use_gripper` where it has one)."""
        source = TeleoperatorConfig.get_choice_class(self.source_type)
        fields = getattr(source, "__dataclass_fields__", {})
        return source(**({"use_gripper": self.source_use_gripper} if "use_gripper" in fields else {}))

    def __post_init__(self) -> None:
        if self.task not in TASK_ACTION_SPACES:
            raise ValueError(f"task must be one of {sorted(TASK_ACTION_SPACES)}, got {self.task!r}")
        try:
            source = TeleoperatorConfig.get_choice_class(self.source_type)
        except KeyError:
            raise ValueError(
                f"source_type must be a registered teleoperator type (gamepad, keyboard_ee, ...), got {self.source_type!r}"
            ) from None
        if source is type(self):
            raise ValueError("source_type must name another teleoperator, not modem_ee_delta itself")
        if not (math.isfinite(self.step_m) and 0.0 < self.step_m <= 0.05):
            raise ValueError(f"step_m must be in (0, 0.05] m per step, got {self.step_m}")
