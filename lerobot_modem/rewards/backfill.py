"""Reward back-filling for the tasks whose success is only known after the episode (docs/hardware.md).

- Bin pick: if the episode succeeded, +1 for every step after the last step at which the gripper
  was below 10 cm above the table (the block is lifted for good from there on).
- In-hand reorientation: if the bottle ended upright, +1 for every step after the last step at
  which the hand was below 10 cm above the table and at which the three metacarpal (MCP) joints
  are open (the hand has released the bottle and is lifted clear).

Trajectories are per-step arrays of one episode; step t is the state after action t, so reward t
belongs to action t, the LeRobot `next.reward` convention.
"""

from __future__ import annotations

import numpy as np

# Official: the gripper/hand counts as "down in the bin" while it is within 10 cm of the table.
LOW_HEIGHT_M = 0.10


def _heights(values: np.ndarray, field: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{field} must be a non-empty 1-D per-step array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{field} has non-finite values at steps {np.flatnonzero(~np.isfinite(arr)).tolist()}"
        )
    return arr


def heights_above_table(ee_z: np.ndarray, table_z: float) -> np.ndarray:
    """EE heights above the table top (m) from world-frame z (sim and real: table top at 0.824)."""
    return _heights(ee_z, "ee_z") - float(table_z)


def last_step_below(heights: np.ndarray, threshold: float = LOW_HEIGHT_M) -> int:
    """Index of the last step with height < threshold, or -1 if there is none."""
    low = np.flatnonzero(_heights(heights, "heights") < threshold)
    return int(low[-1]) if low.size else -1


def backfill_pick_rewards(heights: np.ndarray, success: bool, threshold: float = LOW_HEIGHT_M) -> np.ndarray:
    """Bin pick: rewards (T,) float32, 1 after the last low step if the episode succeeded, else 0."""
    h = _heights(heights, "heights")
    rewards = np.zeros(h.shape, dtype=np.float32)
    if success:
        rewards[last_step_below(h, threshold) + 1 :] = 1.0
    return rewards


def mcp_joints_open(mcp_positions: np.ndarray, open_below: np.ndarray | float) -> np.ndarray:
    """Per step, whether every MCP joint is open: flexion (rad) below its `open_below` value.

    mcp_positions: (T, 3) MCP joint angles (thumb, index, pinky); flexion closes the finger.
    """
    arr = np.asarray(mcp_positions, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"mcp_positions must have shape (T, 3) (thumb, index, pinky MCP), got {arr.shape}")
    limits = np.broadcast_to(np.asarray(open_below, dtype=np.float64), (3,))
    return np.all(arr < limits, axis=1)


def backfill_in_hand_rewards(
    heights: np.ndarray, mcp_open: np.ndarray, success: bool, threshold: float = LOW_HEIGHT_M
) -> np.ndarray:
    """In-hand: rewards (T,) float32; 1 where success, after the last low step, and the MCPs open."""
    h = _heights(heights, "heights")
    open_ = np.asarray(mcp_open, dtype=bool)
    if open_.shape != h.shape:
        raise ValueError(f"mcp_open must have one flag per step, shape {h.shape}, got {open_.shape}")
    rewards = np.zeros(h.shape, dtype=np.float32)
    if success:
        after = np.arange(h.size) > last_step_below(h, threshold)
        rewards[after & open_] = 1.0
    return rewards
