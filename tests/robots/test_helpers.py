"""The franka-sim tests' stream helper, against a stand-in arm whose first stream faults."""

from __future__ import annotations

import numpy as np

from lerobot_modem.control import unnormalise_action
from tests.robots import helpers
from tests.robots.helpers import SPEC, normalised, run_without_jitter_faults, tcp


class BrakingArm:
    """A stand-in for ModemFranka: it tracks each target with the pipeline's EMA 0.25, except
    that its `fault_at`-th action trips a reflex: it brakes 2 cm off in y and, while it recovers,
    ignores the next 10 actions (the aborted motion), then tracks again from where it stopped."""

    def __init__(self, fault_at: int):
        self.position = np.array([0.50, 0.0, 1.0])
        self.safety_violations, self.actions, self.fault_at, self.recovering = 0, 0, fault_at, 0
        self.safety = type("Safety", (), {"faults": []})()

    def get_observation(self) -> dict[str, float]:
        pose = [*self.position, 0.0, 1.0, 0.0, 0.0]  # the hand pointing down: quaternion Rx(pi)
        return dict(
            zip(("tcp.x", "tcp.y", "tcp.z", "tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz"), pose, strict=True)
        )

    def send_action(self, action: dict[str, float]) -> None:
        self.actions += 1
        if self.actions == self.fault_at:
            self.safety_violations += 1
            self.position, self.recovering = self.position + [0.0, -0.02, 0.0], 11
        if self.recovering:
            self.recovering -= 1
            return
        target = unnormalise_action(np.array([action[name] for name in SPEC.names]), SPEC).position
        self.position = self.position + 0.25 * (target - self.position)

    def wait_until_still(self) -> bool:
        return True


def test_a_stream_retried_after_a_fault_starts_where_the_first_did(monkeypatch):
    monkeypatch.setattr(helpers, "PERIOD", 0.0)  # no 12.5 Hz pacing for a stand-in
    arm = BrakingArm(fault_at=5)
    home = arm.position.copy()
    sine = [normalised(home + [0.0, 0.04 * np.sin(2 * np.pi * k / 25), 0.0], np.pi / 4) for k in range(50)]
    start, observations = run_without_jitter_faults(arm, sine)
    assert arm.safety_violations == 1
    # the retried stream runs from the first stream's start, not from where the arm braked
    assert np.allclose(start, home) and np.allclose(tcp(observations[0])[0], home, atol=1e-4)
    y = np.array([tcp(o)[0][1] - start[1] for o in observations])
    assert y.max() > 0.015 and y.min() < -0.015
