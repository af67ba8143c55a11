"""modem_dmanus against a protocol-level fake serial device (tests/robots/fake_dynamixel.py)."""

from __future__ import annotations

import json
import math

import draccus
import numpy as np
import pytest
from lerobot.motors import MotorCalibration

from lerobot_modem.control import action_space_for
from lerobot_modem.robots import DMANUS_MOTOR_IDS, ModemDManus, ModemDManusConfig
from lerobot_modem.robots.dmanus import counts_to_rad, rad_to_counts
from tests.robots.fake_dynamixel import (
    HOMING_OFFSET,
    MAX_LIMIT,
    MIN_LIMIT,
    TORQUE_ENABLE,
    FakeDynamixelDevice,
)

XM430_W350 = 1020
SPEC = action_space_for("in_hand_reorient")
LOW = dict(zip(SPEC.hand_joint_names, SPEC.hand_joint_low, strict=True))
HIGH = dict(zip(SPEC.hand_joint_names, SPEC.hand_joint_high, strict=True))


@pytest.fixture
def device():
    fake = FakeDynamixelDevice(dict.fromkeys(DMANUS_MOTOR_IDS.values(), XM430_W350))
    yield fake
    fake.close()


def wide_calibration() -> dict[str, MotorCalibration]:
    """Homing +100 counts, a range of motion wider than every joint's task range."""
    return {
        j: MotorCalibration(id=i, drive_mode=0, homing_offset=100, range_min=400, range_max=3700)
        for j, i in DMANUS_MOTOR_IDS.items()
    }


def write_calibration_file(directory, robot_id: str, calibration: dict[str, MotorCalibration]) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / f"{robot_id}.json", "w") as f, draccus.config_type("json"):
        draccus.dump(calibration, f, indent=4)


def make_hand(port: str, calibration_dir, **overrides) -> ModemDManus:
    return ModemDManus(ModemDManusConfig(port=port, calibration_dir=calibration_dir, id="hand", **overrides))


@pytest.fixture
def hand(device, tmp_path):
    write_calibration_file(tmp_path, "hand", wide_calibration())
    robot = make_hand(device.port, tmp_path, max_relative_target=None)
    robot.connect(calibrate=False)
    yield robot
    if robot.is_connected:
        robot.disconnect()


def test_connect_writes_the_calibration_file_to_the_motors(device, hand):
    assert hand.is_connected and hand.is_calibrated
    for i in DMANUS_MOTOR_IDS.values():
        assert device.register(i, HOMING_OFFSET, 4) == 100
        assert (device.register(i, MIN_LIMIT, 4), device.register(i, MAX_LIMIT, 4)) == (400, 3700)
        assert device.register(i, TORQUE_ENABLE, 1) == 1  # configure() re-enables torque
        assert device.register(i, 11, 1) == 3  # Operating_Mode: position


def test_reads_positions_in_radians(device, hand):
    # calibration pose = count 2047 after homing; tf_mcp held 0.5 rad further, pf_pip 0.25 rad back
    device.set_actual(31, int(rad_to_counts(0.5)) - 100)
    device.set_actual(12, int(rad_to_counts(-0.25)) - 100)
    obs = hand.get_observation()
    assert set(obs) == set(hand.observation_features)
    assert obs["tf_mcp.pos"] == pytest.approx(0.5, abs=2 * math.pi / 4096)
    assert obs["pf_pip.pos"] == pytest.approx(-0.25, abs=2 * math.pi / 4096)
    assert obs["tf_mcp.vel"] == 0.0


def test_writes_targets_and_enforces_joint_limits(device, hand):
    action = {f"{j}.pos": 0.5 * (LOW[j] + HIGH[j]) for j in hand.joints}
    action |= {"tf_mcp.pos": 5.0, "ff_adb.pos": -3.0, "pf_pip.pos": 1.0}  # two beyond their ranges
    sent = hand.send_action(action)
    step = 2 * math.pi / 4096
    assert sent["tf_mcp.pos"] == pytest.approx(HIGH["tf_mcp"], abs=step)
    assert sent["ff_adb.pos"] == pytest.approx(LOW["ff_adb"], abs=step)
    assert sent["pf_pip.pos"] == pytest.approx(1.0, abs=step)
    obs = hand.get_observation()
    for j in hand.joints:
        assert LOW[j] - step <= obs[f"{j}.pos"] <= HIGH[j] + step
    assert obs["tf_mcp.pos"] == pytest.approx(HIGH["tf_mcp"], abs=step)
    assert device.goal_writes and not device.refused_goals


def test_calibrated_range_is_enforced_too(device, tmp_path):
    narrow = {
        j: MotorCalibration(id=i, drive_mode=0, homing_offset=0, range_min=1900, range_max=2200)
        for j, i in DMANUS_MOTOR_IDS.items()
    }
    write_calibration_file(tmp_path, "hand", narrow)
    hand = make_hand(device.port, tmp_path, max_relative_target=None)
    hand.connect(calibrate=False)
    try:
        sent = hand.send_action({f"{j}.pos": HIGH[j] for j in hand.joints})
        assert sent["tf_mcp.pos"] == pytest.approx(float(counts_to_rad(2200)))
        assert not device.refused_goals  # the motors never had to refuse a goal
    finally:
        hand.disconnect()


def test_per_step_cap_relative_to_measured(device, tmp_path):
    write_calibration_file(tmp_path, "hand", wide_calibration())
    hand = make_hand(device.port, tmp_path, max_relative_target=0.2)
    hand.connect(calibrate=False)
    try:
        now = hand.get_observation()["tf_mcp.pos"]
        sent = hand.send_action({f"{j}.pos": HIGH[j] for j in hand.joints})
        assert sent["tf_mcp.pos"] == pytest.approx(now + 0.2, abs=2 * math.pi / 4096)
    finally:
        hand.disconnect()


def test_interactive_calibration_in_lerobot_format(device, tmp_path, monkeypatch):
    for i in DMANUS_MOTOR_IDS.values():
        device.set_actual(i, 1500)  # the calibration pose, wherever the encoders happen to be
    sweeps = iter([(-300,), (+400,)])

    def person_moves_then_presses_enter() -> bool:
        move = next(sweeps, None)
        if move is None:
            return True
        for i in DMANUS_MOTOR_IDS.values():
            device.set_actual(i, 1500 + move[0])
        return False

    monkeypatch.setattr("builtins.input", lambda *_: "")
    monkeypatch.setattr("lerobot.motors.motors_bus.enter_pressed", person_moves_then_presses_enter)
    hand = make_hand(device.port, tmp_path, inverted_joints=["pf_adb"])
    hand.connect(calibrate=True)
    try:
        saved = json.loads((tmp_path / "hand.json").read_text())
        assert set(saved) == set(DMANUS_MOTOR_IDS)
        assert saved["tf_mcp"] == {
            "id": 31,
            "drive_mode": 0,
            "homing_offset": 547,
            "range_min": 1747,
            "range_max": 2447,
        }
        assert saved["pf_adb"]["drive_mode"] == 1
        assert hand.is_calibrated
        device.set_actual(31, 1500)
        assert hand.get_observation()["tf_mcp.pos"] == pytest.approx(0.0)  # back at the pose: 0 rad
        reloaded = make_hand(device.port, tmp_path)
        assert reloaded.calibration == hand.calibration  # LeRobot's loader reads it back
    finally:
        hand.disconnect()


def test_lost_motor_raises_a_clear_error(device, tmp_path):
    write_calibration_file(tmp_path, "hand", wide_calibration())
    hand = make_hand(device.port, tmp_path)  # default per-step cap: send_action reads positions
    hand.connect(calibrate=False)
    hand.get_observation()
    device.unplug(21)
    with pytest.raises(ConnectionError, match=r"ff_mcp \(ID 21\) stopped answering .*power and daisy-chain"):
        hand.get_observation()
    with pytest.raises(ConnectionError, match=r"ff_mcp \(ID 21\)"):
        hand.send_action({f"{j}.pos": 0.0 for j in hand.joints})
    with pytest.raises(ConnectionError, match=r"ff_mcp \(ID 21\)"):
        hand.disconnect()  # torque off fails on the lost motor; the port is closed anyway
    assert not hand.is_connected


def test_missing_motor_at_connect(tmp_path):
    ids = [i for i in DMANUS_MOTOR_IDS.values() if i != 12]
    fake = FakeDynamixelDevice(dict.fromkeys(ids, XM430_W350))
    try:
        hand = make_hand(fake.port, tmp_path)
        with pytest.raises(ConnectionError, match=r"(?s)Missing motor IDs.*12.*12 V supply"):
            hand.connect()
        assert not hand.is_connected
    finally:
        fake.close()


def test_no_serial_port(tmp_path):
    hand = make_hand("/dev/modem-no-such-u2d2", tmp_path)
    with pytest.raises(ConnectionError, match="no serial port /dev/modem-no-such-u2d2.*lerobot-find-port"):
        hand.connect()


def test_uncalibrated_hand_refuses_to_move(device, tmp_path):
    hand = make_hand(device.port, tmp_path)
    hand.connect(calibrate=False)  # what lerobot-calibrate does before calling calibrate()
    try:
        with pytest.raises(RuntimeError, match="not calibrated.*lerobot-calibrate --robot.type=modem_dmanus"):
            hand.send_action({f"{j}.pos": 0.0 for j in hand.joints})
        with pytest.raises(RuntimeError, match="not calibrated"):
            hand.get_observation()
        assert not device.goal_writes
    finally:
        hand.disconnect()


def test_bad_actions_name_the_keys(hand):
    with pytest.raises(ValueError, match=r"missing \['tf_adb.pos'\]"):
        hand.send_action({f"{j}.pos": 0.0 for j in hand.joints[1:]})
    with pytest.raises(ValueError, match=r"non-finite targets for \['ff_pip.pos'\]"):
        hand.send_action({f"{j}.pos": (math.nan if j == "ff_pip" else 0.0) for j in hand.joints})


def test_disconnect_disables_torque(device, hand):
    hand.disconnect()
    assert all(device.register(i, TORQUE_ENABLE, 1) == 0 for i in DMANUS_MOTOR_IDS.values())


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="motor_model"):
        ModemDManusConfig(motor_model="xm999")
    with pytest.raises(ValueError, match="inverted_joints"):
        ModemDManusConfig(inverted_joints=["wrist"])
    assert np.isclose(counts_to_rad(rad_to_counts(1.0)), 1.0, atol=1e-3)


def test_a_reply_later_than_the_adapters_34_ms_still_arrives(device, hand):
    # The fake answers when the OS schedules it; on a loaded CI machine that once took longer than
    # the SDK's 34 ms (16 ms latency timer) for a write at connect, which lerobot does not retry.
    # The fake widens the SDK's timer while it is up.
    device.next_reply_delay_s = 0.06
    hand.configure()  # torque off, one WRITE per motor (no retry), torque on
    assert device.next_reply_delay_s == 0.0  # the delayed reply was the one waited for
    assert device.register(21, 11, 1) == 3
