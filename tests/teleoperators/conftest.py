import pytest

from tests.robots.franka_sim import franka_sim_host  # noqa: F401  (the session's franka-sim)


@pytest.fixture(autouse=True)
def calibration_in_tmp(tmp_path, monkeypatch):
    """LeRobot devices create their calibration folder on construction: keep it out of ~/.cache."""
    monkeypatch.setattr("lerobot.teleoperators.teleoperator.HF_LEROBOT_CALIBRATION", tmp_path / "calibration")
    monkeypatch.setattr("lerobot.robots.robot.HF_LEROBOT_CALIBRATION", tmp_path / "calibration")
