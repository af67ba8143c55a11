"""Reward back-filling rules (docs/hardware.md#real-world-rewards-and-resets) on synthetic trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_modem.rewards import (
    backfill_in_hand_rewards,
    backfill_pick_rewards,
    heights_above_table,
    last_step_below,
    mcp_joints_open,
)

TABLE_Z = 0.824


def pick_trajectory() -> np.ndarray:
    """Hover, descend into the bin, grasp, a brief dip back down, then lift and hold."""
    z = np.concatenate(
        (
            np.full(5, 1.05),  # hover
            np.linspace(1.05, 0.86, 5),  # descend
            np.full(4, 0.862),  # close
            [0.95, 0.90],  # lift, dip (0.90 - 0.824 = 7.6 cm: still low)
            np.linspace(0.95, 1.10, 6),  # lift to the goal
        )
    )
    return heights_above_table(z, TABLE_Z)


def test_pick_rewards_after_last_low_step():
    heights = pick_trajectory()
    last = last_step_below(heights)
    assert last == 15  # the dip, not the first low step
    rewards = backfill_pick_rewards(heights, success=True)
    assert rewards.dtype == np.float32 and rewards.shape == heights.shape
    assert rewards[: last + 1].sum() == 0 and np.all(rewards[last + 1 :] == 1.0)


def test_pick_rewards_zero_on_failure():
    assert backfill_pick_rewards(pick_trajectory(), success=False).sum() == 0


def test_pick_rewards_boundary_is_strict():
    heights = np.array([0.2, 0.0999, 0.1, 0.3])  # exactly 10 cm is no longer "below"
    assert backfill_pick_rewards(heights, True).tolist() == [0.0, 0.0, 1.0, 1.0]


def test_pick_rewards_when_never_low():
    assert last_step_below(np.array([0.3, 0.4])) == -1
    assert backfill_pick_rewards(np.array([0.3, 0.4]), True).tolist() == [1.0, 1.0]


def test_in_hand_rewards_need_lifted_hand_and_open_mcps():
    heights = np.array([0.3, 0.05, 0.04, 0.05, 0.2, 0.25, 0.3, 0.3])
    # thumb, index, pinky MCP flexion (rad); open below 0.6 each
    mcp = np.array(
        [
            [1.2, 1.3, 1.2],
            [1.2, 1.3, 1.2],
            [0.2, 0.2, 0.2],  # opened while still low: no reward
            [0.2, 0.2, 0.2],
            [0.2, 0.2, 0.2],  # lifted and open: reward
            [0.2, 0.9, 0.2],  # index closed again: no reward at this step
            [0.2, 0.2, 0.2],
            [0.2, 0.2, 0.2],
        ]
    )
    mcp_open = mcp_joints_open(mcp, 0.6)
    assert mcp_open.tolist() == [False, False, True, True, True, False, True, True]
    rewards = backfill_in_hand_rewards(heights, mcp_open, success=True)
    assert rewards.tolist() == [0, 0, 0, 0, 1, 0, 1, 1]
    assert backfill_in_hand_rewards(heights, mcp_open, success=False).sum() == 0


def test_mcp_open_thresholds_per_joint():
    mcp = np.array([[0.55, 0.9, 0.55]])
    assert not mcp_joints_open(mcp, 0.6)[0]
    assert mcp_joints_open(mcp, np.array([0.6, 1.0, 0.6]))[0]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: backfill_pick_rewards(np.zeros((3, 2)), True), "heights must be a non-empty 1-D"),
        (lambda: backfill_pick_rewards(np.array([0.1, np.nan]), True), "non-finite values at steps \\[1\\]"),
        (lambda: backfill_in_hand_rewards(np.ones(3), np.ones(2, bool), True), "mcp_open must have one flag"),
        (lambda: mcp_joints_open(np.ones((4, 2)), 0.5), "shape \\(T, 3\\)"),
        (lambda: heights_above_table([], TABLE_Z), "ee_z must be a non-empty"),
    ],
)
def test_bad_trajectories_name_the_field(call, message):
    with pytest.raises(ValueError, match=message):
        call()
