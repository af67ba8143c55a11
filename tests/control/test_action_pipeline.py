import math

import numpy as np
import pytest

from lerobot_modem.control import (
    TASK_ACTION_SPACES,
    ActionPipeline,
    ActionSpaceSpec,
    EECommand,
    action_space_for,
    limit_yaw_step,
    normalise_command,
    unnormalise_action,
    validate_action,
    yaw_into_range,
)
from lerobot_modem.control.franka_limits import JOINT_TORQUE_LIMITS, JOINT_VELOCITY_LIMITS
from lerobot_modem.control.task_spaces import BIN_PICK, INCLINE_PUSH, PLANAR_PUSH


def test_task_dims_match_tasks_md():
    assert PLANAR_PUSH.dim == 5 and PLANAR_PUSH.names == ("x", "y", "z", "yaw_cos", "yaw_sin")
    assert INCLINE_PUSH.dim == 3
    assert BIN_PICK.dim == 6 and BIN_PICK.names[-1] == "gripper"
    assert set(TASK_ACTION_SPACES) == {"planar_push", "incline_push", "bin_pick", "in_hand_reorient"}
    hand = TASK_ACTION_SPACES["in_hand_reorient"]
    assert hand.dim == 15 and hand.names[5:] == (
        "tf_adb",
        "tf_mcp",
        "tf_pip",
        "tf_dip",
        "ff_adb",
        "ff_mcp",
        "ff_pip",
        "pf_adb",
        "pf_mcp",
        "pf_pip",
    )


def test_hand_joints_unnormalise_over_their_ranges():
    hand = TASK_ACTION_SPACES["in_hand_reorient"]
    action = np.zeros(15)
    action[3] = 1.0
    action[5:] = -1.0
    np.testing.assert_allclose(unnormalise_action(action, hand).hand, hand.hand_joint_low)
    action[5:] = 1.0
    np.testing.assert_allclose(unnormalise_action(action, hand).hand, hand.hand_joint_high)


def test_franka_limit_constants():
    np.testing.assert_array_equal(JOINT_TORQUE_LIMITS, [87, 87, 87, 87, 12, 12, 12])
    assert JOINT_VELOCITY_LIMITS.shape == (7,)
    with pytest.raises(ValueError):
        JOINT_TORQUE_LIMITS[0] = 1.0  # read-only


def test_unnormalise_corners_and_clip():
    low = unnormalise_action(np.array([-1, -1, -1, 1, 0.0]), PLANAR_PUSH)
    np.testing.assert_allclose(low.position, PLANAR_PUSH.position_low)
    # out-of-range actions are clipped into the workspace, never extrapolated
    high = unnormalise_action(np.array([5, 5, 5, 1, 0.0]), PLANAR_PUSH)
    np.testing.assert_allclose(high.position, PLANAR_PUSH.position_high)
    # atan2(0, 1) = 0 lies below the range [0.28, 1.28] -> clipped to its low end
    assert low.yaw == pytest.approx(0.28)


def test_yaw_decoding_and_wrap():
    yaw = 0.9
    cmd = unnormalise_action(np.array([0, 0, 0, math.cos(yaw), math.sin(yaw)]), PLANAR_PUSH)
    assert cmd.yaw == pytest.approx(yaw)
    # (cos, sin) need not be unit length: only the angle matters
    cmd = unnormalise_action(np.array([0, 0, 0, 0.1 * math.cos(yaw), 0.1 * math.sin(yaw)]), PLANAR_PUSH)
    assert cmd.yaw == pytest.approx(yaw)
    # +3.1 rad is -3.18 rad: for the range [-pi, 0] it must land at -pi, not clip to 0
    assert yaw_into_range(3.1, (-math.pi, 0.0)) == pytest.approx(-math.pi)
    assert limit_yaw_step(3.0, -3.0, 0.1) == pytest.approx(-3.1)


def test_gripper_is_binarised():
    closed = unnormalise_action(np.array([0, 0, 0, 1, 0, 0.01]), BIN_PICK)
    opened = unnormalise_action(np.array([0, 0, 0, 1, 0, -0.01]), BIN_PICK)
    assert closed.gripper == 1.0 and opened.gripper == 0.0


def test_normalise_roundtrip():
    cmd = EECommand(position=np.array([0.5, 0.1, 1.0]), yaw=1.0, gripper=1.0, hand=np.zeros(0))
    back = unnormalise_action(normalise_command(cmd, BIN_PICK), BIN_PICK)
    np.testing.assert_allclose(back.position, cmd.position, atol=1e-6)
    assert back.yaw == pytest.approx(cmd.yaw, abs=1e-6) and back.gripper == 1.0


@pytest.mark.parametrize("bad", [np.zeros(4), np.zeros((1, 5)), np.zeros(6)])
def test_wrong_shape_names_expectation(bad):
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        validate_action(bad, PLANAR_PUSH)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_names_field(value):
    action = np.zeros(5)
    action[4] = value
    with pytest.raises(ValueError, match="yaw_sin"):
        validate_action(action, PLANAR_PUSH)


def test_pipeline_step_limit_and_ema():
    pipe = ActionPipeline(PLANAR_PUSH)
    start = np.array([0.5, 0.0, 0.9])
    pipe.reset(start, 0.5)
    far = normalise_command(
        EECommand(position=np.array([0.8, 0.4, 0.9]), yaw=0.5, gripper=1.0, hand=np.zeros(0)), PLANAR_PUSH
    )
    cmd = pipe.step(far, start, 0.5)
    # step-limited to start + 0.15 per axis, then filtered 0.25 * new + 0.75 * previous
    expected = 0.25 * np.array([0.65, 0.15, 0.9]) + 0.75 * start
    np.testing.assert_allclose(cmd.position, expected, atol=1e-9)
    # repeated commands converge to the target
    for _ in range(60):
        cmd = pipe.step(far, cmd.position, cmd.yaw)
    np.testing.assert_allclose(cmd.position, [0.8, 0.4, 0.9], atol=1e-3)


def test_pipeline_slow_zone():
    pipe = ActionPipeline(BIN_PICK)
    low_ee = np.array([0.5, 0.0, 0.9])
    pipe.reset(low_ee, 1.0)
    up = normalise_command(
        EECommand(position=np.array([0.5, 0.0, 1.3]), yaw=1.0, gripper=0.0, hand=np.zeros(0)), BIN_PICK
    )
    dz = pipe.step(up, low_ee, 1.0).position[2] - low_ee[2]
    assert dz == pytest.approx(0.25 * 0.075)


def test_pipeline_rejects_nan_without_touching_state():
    pipe = ActionPipeline(PLANAR_PUSH)
    pipe.reset(np.array([0.5, 0.0, 0.9]), 0.5)
    before = pipe.previous
    with pytest.raises(ValueError, match="x"):
        pipe.step(np.array([np.nan, 0, 0, 1, 0]), np.array([0.5, 0.0, 0.9]), 0.5)
    np.testing.assert_array_equal(pipe.previous.position, before.position)


def test_pipeline_requires_reset():
    with pytest.raises(RuntimeError, match="reset"):
        ActionPipeline(PLANAR_PUSH).step(np.zeros(5), np.zeros(3), 0.0)


def test_spec_validation():
    with pytest.raises(ValueError, match="position_low"):
        ActionSpaceSpec(task="t", position_low=(1, 0, 0), position_high=(0, 1, 1))
    with pytest.raises(ValueError, match="unknown task"):
        action_space_for("nope")


def test_depth_encoding_is_linear_in_metres_and_saturates():
    from lerobot_modem.control.depth import DEPTH_RANGE_M, depth_to_uint8, uint8_to_depth

    depth = np.array([0.0, 1.0, DEPTH_RANGE_M, 10.0, np.inf, np.nan], dtype=np.float32)
    encoded = depth_to_uint8(depth)
    assert encoded.dtype == np.uint8
    np.testing.assert_array_equal(encoded, [0, 102, 255, 255, 255, 255])
    assert uint8_to_depth(encoded)[1] == pytest.approx(1.0, abs=DEPTH_RANGE_M / 255)
