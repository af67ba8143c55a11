"""Config of a scripted delta teleoperator for the tests (type `modem_test_deltas`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.teleoperators.config import TeleoperatorConfig


@TeleoperatorConfig.register_subclass("modem_test_deltas")
@dataclass
class FakeDeltasConfig(TeleoperatorConfig):
    """Attributes:
    script: the (delta_x, delta_y, delta_z, gripper) it emits, one per get_action, then repeats
        the last one (gripper: 0 close, 1 stay, 2 open, like LeRobot's gamepad).
    """

    script: list[list[float]] = field(default_factory=lambda: [[0.0, 0.0, 0.0, 1.0]])
