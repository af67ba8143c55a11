"""Fixtures for the real-robot tests: franka-sim for the whole session, robots built against it."""

from __future__ import annotations

import math
import os

import pytest

from lerobot_modem.robots import ModemFranka, ModemFrankaConfig
from tests.robots.franka_sim import franka_sim_host  # noqa: F401  (session fixture)


@pytest.fixture(autouse=True)
def calibration_in_tmp(tmp_path, monkeypatch):
    """LeRobot robots create their calibration folder on construction: keep it out of ~/.cache."""
    monkeypatch.setattr("lerobot.robots.robot.HF_LEROBOT_CALIBRATION", tmp_path / "calibration")


@pytest.fixture(autouse=True)
def one_torch_thread():
    """The franka-sim runs a 1 kHz loop in its own process: with torch's OpenMP pool on both of
    a 2-core machine's cores (its workers spin after each parallel op) the simulator misses
    ticks and the arm lifts late (measured: the back-fill tests fail with 2 threads, pass with 1)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(autouse=True)
def restore_scheduling():
    """libfranka (as root) makes the connecting thread SCHED_FIFO 99; the rest of the test session
    must not inherit a real-time main thread from these tests."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    yield
    os.sched_setscheduler(0, policy, param)


def sim_franka_config(host: str, calibration_dir, **overrides) -> ModemFrankaConfig:
    """A modem_franka config for franka-sim.

    franka-sim reports link7 as its EE (10.7 cm above the flange, no hand mount rotation), so the
    TCP is 0.107 + 0.1034 m further along z and turned by the Franka Hand's -45 deg; the base is
    placed so that the home TCP lies inside the bin-pick workspace.
    """
    fields = dict(
        task="bin_pick",
        robot_ip=host,
        realtime="ignore",
        ee_to_tcp_translation=[0.0, 0.0, 0.2104],
        ee_to_tcp_yaw=-math.pi / 4,
        base_position=[0.2, 0.0, 0.55],
        home_on_connect=True,
        calibration_dir=calibration_dir,
        id="sim",
    )
    fields.update(overrides)
    return ModemFrankaConfig(**fields)


@pytest.fixture(scope="module")
def franka(franka_sim_host, tmp_path_factory):  # noqa: F811  (the imported fixture)
    robot = ModemFranka(sim_franka_config(franka_sim_host, tmp_path_factory.mktemp("calibration")))
    robot.connect()
    yield robot
    if robot.is_connected:
        robot.disconnect()


@pytest.fixture
def homed_franka(franka):
    """The module's robot back at home (franka-sim's pose persists across tests and connections)."""
    franka.home()
    yield franka
