"""A teleoperator that plays a fixed list of EE deltas, shaped like LeRobot's gamepad output."""

from __future__ import annotations

from lerobot.teleoperators.teleoperator import Teleoperator

from tests.teleoperators.config_fake_deltas import FakeDeltasConfig


class FakeDeltas(Teleoperator):
    config_class = FakeDeltasConfig
    name = "modem_test_deltas"

    def __init__(self, config: FakeDeltasConfig) -> None:
        super().__init__(config)
        self.config, self._connected, self._step = config, False, 0

    action_features = {"delta_x": float, "delta_y": float, "delta_z": float, "gripper": float}
    feedback_features: dict = {}

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, calibrate: bool = True) -> None:
        self._connected, self._step = True, 0

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def get_action(self) -> dict[str, float]:
        dx, dy, dz, gripper = self.config.script[min(self._step, len(self.config.script) - 1)]
        self._step += 1
        return {"delta_x": dx, "delta_y": dy, "delta_z": dz, "gripper": gripper}

    def send_feedback(self, feedback: dict) -> None:
        pass

    def disconnect(self) -> None:
        self._connected = False
