"""A RealSense serial that is not plugged in: connect fails fast, says what to check, and the arm
is released (issue 5, acceptance 6). LeRobot's RealSenseCamera runs on a fake driver module that
answers like librealsense with no such camera (tests/robots/fake_pyrealsense.py)."""

from __future__ import annotations

import importlib
import sys
import time

import pytest

from lerobot_modem.robots import ModemFranka
from tests.robots import fake_pyrealsense
from tests.robots.conftest import sim_franka_config


@pytest.fixture
def no_realsense(monkeypatch):
    from lerobot.utils import import_utils

    fake = fake_pyrealsense.make_module()
    monkeypatch.setitem(sys.modules, "pyrealsense2", fake)
    monkeypatch.setitem(import_utils._require_package_cache, "pyrealsense2", True)  # "installed"
    module = importlib.import_module("lerobot.cameras.realsense.camera_realsense")
    monkeypatch.setattr(module, "rs", fake)  # also when a real pyrealsense2 was imported before
    return module


def test_unknown_camera_serial_fails_fast_and_releases_the_arm(franka_sim_host, tmp_path, no_realsense):
    from lerobot.cameras.realsense import RealSenseCameraConfig

    camera = RealSenseCameraConfig(serial_number_or_name="123456789012", fps=30, width=64, height=64)
    robot = ModemFranka(
        sim_franka_config(franka_sim_host, tmp_path, home_on_connect=False, cameras={"top": camera})
    )
    start = time.monotonic()
    with pytest.raises(ConnectionError) as raised:
        robot.connect()
    message = str(raised.value)
    assert "camera 'top' (type intelrealsense, 123456789012) did not connect" in message
    assert "serial number is right" in message and "lerobot-find-cameras realsense" in message
    assert time.monotonic() - start < 10.0  # fast: no retries against a device that is not there
    assert not robot.is_connected
    # the FCI connection was given back: the next robot can connect at once
    other = ModemFranka(sim_franka_config(franka_sim_host, tmp_path / "b", home_on_connect=False))
    other.connect()
    other.disconnect()
