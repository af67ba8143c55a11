"""modem_franka through the real franky driver against franka-sim on 127.0.0.1 (strict limits).

One robot for the module (franka-sim serves one client at a time), homed before every test.

Faults from franka-sim's timing jitter are tolerated up to `JITTER_FAULTS` (see helpers.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lerobot_modem.control import wrap_angle
from lerobot_modem.control.franka_limits import READY_JOINT_POSITIONS
from lerobot_modem.robots import PROPRIOCEPTION_NAMES
from tests.robots.helpers import (
    JITTER_FAULTS,
    SPEC,
    normalised,
    run_at_12hz,
    run_without_jitter_faults,
    stream_until_still,
    tcp,
    yaw_of,
)


@pytest.fixture
def franka_at_home(homed_franka):
    """The homed robot; afterwards, the faults of the test must be few and all recovered."""
    before = homed_franka.safety_violations
    yield homed_franka
    faults = homed_franka.safety.faults[before:]
    assert len(faults) <= JITTER_FAULTS and all(f.recovered for f in faults), faults


def test_connect_and_state(franka_at_home):
    obs = franka_at_home.get_observation()
    assert list(obs) == list(PROPRIOCEPTION_NAMES)
    q = np.array([obs[f"joint{i}.pos"] for i in range(1, 8)])
    assert np.allclose(q, READY_JOINT_POSITIONS, atol=1e-2)
    position, quat = tcp(obs)
    # home TCP: the real FR3's (0.307, 0, 0.487) in the base frame, shifted by base_position
    assert np.allclose(position, [0.507, 0.0, 1.037], atol=5e-3)
    assert abs(np.linalg.norm(quat) - 1.0) < 1e-5
    assert abs(yaw_of(quat) - math.pi / 4) < 1e-2
    assert obs["gripper.opening"] > 0.07
    assert franka_at_home.is_connected


def test_absolute_pose_with_yaw(franka_at_home):
    target, yaw = np.array([0.55, -0.04, 0.99]), 1.2
    stream_until_still(franka_at_home, [normalised(target, yaw)] * 40)  # EMA 0.25/step: 40 steps > 99.99 %
    position, quat = tcp(franka_at_home.get_observation())
    assert np.linalg.norm(position - target) < 3e-3
    assert abs(wrap_angle(yaw_of(quat) - yaw)) < 1e-2


def test_stream_of_targets_at_12hz(franka_at_home):
    home, _ = tcp(franka_at_home.get_observation())
    targets = [home + [0.0, 0.04 * math.sin(2 * math.pi * k / 25), 0.0] for k in range(50)]
    start, observations = run_without_jitter_faults(
        franka_at_home, [normalised(t, math.pi / 4) for t in targets]
    )
    y = np.array([tcp(o)[0][1] - start[1] for o in observations])
    assert y.max() > 0.015 and y.min() < -0.015  # it follows the sine, through the EMA lag
    assert np.abs(np.diff(y)).max() < 0.02  # smooth: no jumps between ticks


def test_gripper_close_and_open(franka_at_home):
    here, _ = tcp(franka_at_home.get_observation())
    closed = run_at_12hz(franka_at_home, [normalised(here, math.pi / 4, gripper=1.0)] * 8)
    assert closed[-1]["gripper.opening"] < 0.01
    opened = run_at_12hz(franka_at_home, [normalised(here, math.pi / 4, gripper=-1.0)] * 15)
    assert opened[-1]["gripper.opening"] > 0.07


def test_per_step_limit(franka_at_home):
    measured, _ = tcp(franka_at_home.get_observation())
    corner = normalised([SPEC.position_high[0], SPEC.position_low[1], SPEC.position_high[2]], math.pi / 4)
    franka_at_home.pipeline.reset(measured, math.pi / 4)  # no EMA memory: the step limit alone shows
    franka_at_home.send_action(corner)
    moved = np.abs(franka_at_home.last_command.position - measured)
    # step limit 0.075 m (x, y) relative to the measured TCP, then EMA with weight 0.25
    # (the arm may still settle by a fraction of a millimetre between the two readings)
    assert np.all(moved <= 0.25 * np.array(SPEC.max_position_step) + 1e-3)
    assert moved[0] == pytest.approx(0.25 * 0.075, abs=1e-3)  # unlimited it would be 0.25 * 0.21 m


def test_bad_action_names_the_keys(franka_at_home):
    with pytest.raises(ValueError, match=r"missing \['gripper'\]"):
        franka_at_home.send_action({k: 0.0 for k in SPEC.names if k != "gripper"})
    with pytest.raises(ValueError, match="non-finite"):
        franka_at_home.send_action({**normalised([0.5, 0.0, 1.0], 0.8), "y": float("nan")})
