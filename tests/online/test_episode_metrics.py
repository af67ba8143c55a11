"""What the engine makes of an episode: the official success criterion beside ours, and the
rewards the update sees (the torque-penalty baseline)."""

import numpy as np
import pytest

from lerobot_modem.envs import ModemPlanarPushEnvConfig
from lerobot_modem.online.config import OnlineConfig
from lerobot_modem.online.engine import official_success, training_rewards
from lerobot_modem.policy import ModemV2Config


@pytest.mark.parametrize(
    "solved, expected",
    [
        ([False] * 10, False),
        ([False] * 5 + [True] * 5, True),  # first solved 5 steps before the end
        ([False] * 6 + [True] * 4, False),  # solved at the end, but only for 4 steps
        ([False, True] + [False] * 8, True),  # sticky: solved early, pushed away later
    ],
)
def test_official_success_is_first_solved_at_least_five_steps_before_the_end(solved, expected):
    assert official_success(solved) is expected


def test_torque_penalty_changes_the_rewards_the_update_sees():
    rewards, torques = np.array([0.0, 1.0, 1.0]), np.array([10.0, 20.0, 0.0])
    assert np.array_equal(training_rewards(rewards, torques, 0.0), rewards)
    np.testing.assert_allclose(training_rewards(rewards, torques, 0.01), [-0.1, 0.8, 1.0])
    with pytest.raises(ValueError, match="reports no joint torques"):
        training_rewards(rewards, None, 0.01)


def test_violation_penalty_costs_each_flagged_step():
    rewards, flags = np.array([0.0, 1.0, 1.0]), np.array([True, True, False])
    assert np.array_equal(training_rewards(rewards, None, 0.0, flags, 0.0), rewards)
    np.testing.assert_allclose(training_rewards(rewards, None, 0.0, flags, 1.0), [-1.0, 0.0, 1.0])
    torques = np.array([10.0, 0.0, 0.0])
    np.testing.assert_allclose(training_rewards(rewards, torques, 0.01, flags, 1.0), [-1.1, 0.0, 1.0])
    with pytest.raises(ValueError, match="no per-step safety flag"):
        training_rewards(rewards, None, 0.0, None, 1.0)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_violation_penalty_must_be_a_finite_cost(bad):
    with pytest.raises(ValueError, match="violation_penalty: expected a finite float >= 0"):
        ModemV2Config(violation_penalty=bad)


def test_torque_penalty_in_env_and_policy_is_refused():
    cfg = OnlineConfig(
        env=ModemPlanarPushEnvConfig(torque_penalty=0.01),
        policy=ModemV2Config(method="modem_v1_torque_penalty", push_to_hub=False),
        output_dir="unused",
    )
    with pytest.raises(ValueError, match="subtract it twice"):
        cfg.validate()
