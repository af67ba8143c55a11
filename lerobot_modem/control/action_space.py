"""The normalised Cartesian action space of a task and the pure functions that map it to EE targets.

Policy actions are *absolute* end-effector targets normalised to [-1, 1] (official MoDem-V2 intent,
docs/official_code.md#simulated-tasks): xyz over the task's workspace box, yaw as (cos, sin) decoded with atan2,
optionally a gripper value binarised at 0 and hand joint targets normalised over their ranges.
Roll and pitch are fixed (the hand points down). The same functions serve the simulator and the real
Franka so that one action means one target on both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ActionSpaceSpec:
    """How a task's normalised action maps to an end-effector command.

    Attributes:
        task: task key the spec belongs to (used in error messages).
        position_low: lower corner of the EE workspace box (m, world frame).
        position_high: upper corner of the EE workspace box (m, world frame).
        yaw_range: (low, high) admissible yaw (rad) when yaw is part of the action as (cos, sin);
            None when the yaw is fixed at `fixed_yaw`.
        fixed_yaw: yaw used when `yaw_range` is None (rad).
        roll: fixed roll of the hand (rad); pi points the fingers down.
        pitch: fixed pitch of the hand (rad).
        has_gripper: whether one action dimension commands the gripper (> 0 closes, else opens).
        gripper_fixed_closure: gripper closure in [0, 1] (0 open, 1 closed) when not in the action.
        hand_joint_names: names of the hand joints commanded by the trailing action dimensions.
        hand_joint_low: lower joint limits (rad) of those hand joints.
        hand_joint_high: upper joint limits (rad) of those hand joints.
        max_position_step: largest EE displacement per control step per axis (m), relative to the
            measured EE position.
        max_position_step_slow: tighter per-axis limit used below `slow_below_z` (m), or None.
        slow_below_z: height (m) under which `max_position_step_slow` applies, or None.
        max_yaw_step: largest yaw change per control step relative to the measured yaw (rad).
        ema_new_weight: weight of the new target in the low-pass filter
            `cmd = w * new + (1 - w) * previous` (official: 0.25).
    """

    task: str
    position_low: tuple[float, float, float]
    position_high: tuple[float, float, float]
    yaw_range: tuple[float, float] | None = None
    fixed_yaw: float = 0.0
    roll: float = math.pi
    pitch: float = 0.0
    has_gripper: bool = False
    gripper_fixed_closure: float = 0.0
    hand_joint_names: tuple[str, ...] = ()
    hand_joint_low: tuple[float, ...] = ()
    hand_joint_high: tuple[float, ...] = ()
    max_position_step: tuple[float, float, float] = (0.15, 0.15, 0.15)
    max_position_step_slow: tuple[float, float, float] | None = None
    slow_below_z: float | None = None
    max_yaw_step: float = 0.5
    ema_new_weight: float = 0.25
    names: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        low, high = np.asarray(self.position_low, float), np.asarray(self.position_high, float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(low < high):
            raise ValueError(
                f"{self.task}: position_low/position_high must be 3 values with low < high, "
                f"got {self.position_low} and {self.position_high}"
            )
        if self.yaw_range is not None and not self.yaw_range[0] < self.yaw_range[1]:
            raise ValueError(
                f"{self.task}: yaw_range must be (low, high) with low < high, got {self.yaw_range}"
            )
        n_hand = len(self.hand_joint_names)
        if len(self.hand_joint_low) != n_hand or len(self.hand_joint_high) != n_hand:
            raise ValueError(f"{self.task}: hand_joint_names/low/high must have the same length")
        if not 0.0 < self.ema_new_weight <= 1.0:
            raise ValueError(f"{self.task}: ema_new_weight must be in (0, 1], got {self.ema_new_weight}")
        if not 0.0 <= self.gripper_fixed_closure <= 1.0:
            raise ValueError(f"{self.task}: gripper_fixed_closure must be in [0, 1]")
        names = ["x", "y", "z"]
        if self.yaw_range is not None:
            names += ["yaw_cos", "yaw_sin"]
        if self.has_gripper:
            names.append("gripper")
        names += list(self.hand_joint_names)
        object.__setattr__(self, "names", tuple(names))

    @property
    def dim(self) -> int:
        return len(self.names)

    def vector_from(self, action: dict, device: str) -> np.ndarray:
        """A robot's action dict -> the normalised vector in `names` order; the keys must be
        exactly `names` and the values numbers, else ValueError naming `device` and the keys."""
        missing = [n for n in self.names if n not in action]
        unknown = [k for k in action if k not in self.names]
        if missing or unknown:
            raise ValueError(
                f"action for {device} (task {self.task}) must have exactly the keys {list(self.names)}; "
                f"missing {missing}, unknown {unknown}"
            )
        try:
            return np.array([float(action[n]) for n in self.names])
        except (TypeError, ValueError) as error:
            raise ValueError(f"action values must be numbers for keys {list(self.names)}: {error}") from None


@dataclass
class EECommand:
    """An end-effector command in physical units (world frame)."""

    position: np.ndarray  # (3,) m
    yaw: float  # rad
    gripper: float  # closure in [0, 1]: 0 open, 1 closed
    hand: np.ndarray  # (n_hand,) rad

    def copy(self) -> EECommand:
        return EECommand(self.position.copy(), float(self.yaw), float(self.gripper), self.hand.copy())


def wrap_angle(angle: float) -> float:
    """Wrap to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def yaw_into_range(yaw: float, yaw_range: tuple[float, float]) -> float:
    """Pick the 2*pi-equivalent of `yaw` nearest the range centre, then clip to the range.

    atan2 returns (-pi, pi]; a range like [-pi, 0] would otherwise clip +3.1 rad (= -3.18) to 0.
    """
    low, high = yaw_range
    centre = 0.5 * (low + high)
    yaw = centre + wrap_angle(yaw - centre)
    return float(min(max(yaw, low), high))


def validate_action(action: np.ndarray, spec: ActionSpaceSpec) -> np.ndarray:
    """Return the action as float64 (dim,), or raise ValueError naming the offending field.

    NaN/inf must be stopped here: the simulator would propagate them into qacc and the real arm
    would receive garbage targets.
    """
    arr = np.asarray(action, dtype=np.float64)
    if arr.shape != (spec.dim,):
        raise ValueError(
            f"action for task '{spec.task}' must have shape ({spec.dim},) with fields {list(spec.names)}, "
            f"got shape {arr.shape}"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        fields = [spec.names[i] for i in np.flatnonzero(bad)]
        raise ValueError(f"action for task '{spec.task}' has non-finite values in field(s) {fields}: {arr}")
    return arr


def unnormalise_action(action: np.ndarray, spec: ActionSpaceSpec) -> EECommand:
    """Map a normalised action to an EE command, clipped to the workspace (no step limit, no EMA)."""
    a = np.clip(validate_action(action, spec), -1.0, 1.0)
    low, high = np.asarray(spec.position_low), np.asarray(spec.position_high)
    position = low + 0.5 * (a[:3] + 1.0) * (high - low)
    i = 3
    if spec.yaw_range is not None:
        yaw = yaw_into_range(math.atan2(a[i + 1], a[i]), spec.yaw_range)
        i += 2
    else:
        yaw = spec.fixed_yaw
    if spec.has_gripper:
        gripper = 1.0 if a[i] > 0.0 else 0.0  # binarised as in the official BinPick
        i += 1
    else:
        gripper = spec.gripper_fixed_closure
    hand_low, hand_high = np.asarray(spec.hand_joint_low), np.asarray(spec.hand_joint_high)
    hand = hand_low + 0.5 * (a[i:] + 1.0) * (hand_high - hand_low)
    return EECommand(position=clip_to_workspace(position, spec), yaw=yaw, gripper=gripper, hand=hand)


def normalise_command(command: EECommand, spec: ActionSpaceSpec) -> np.ndarray:
    """Inverse of `unnormalise_action` (scripted experts and demos emit actions through it)."""
    low, high = np.asarray(spec.position_low), np.asarray(spec.position_high)
    parts = [2.0 * (clip_to_workspace(command.position, spec) - low) / (high - low) - 1.0]
    if spec.yaw_range is not None:
        parts.append(np.array([math.cos(command.yaw), math.sin(command.yaw)]))
    if spec.has_gripper:
        parts.append(np.array([1.0 if command.gripper > 0.5 else -1.0]))
    if spec.hand_joint_names:
        hand_low, hand_high = np.asarray(spec.hand_joint_low), np.asarray(spec.hand_joint_high)
        parts.append(2.0 * (np.asarray(command.hand) - hand_low) / (hand_high - hand_low) - 1.0)
    return np.clip(np.concatenate(parts), -1.0, 1.0).astype(np.float32)


def normalise_target(
    spec: ActionSpaceSpec,
    position: np.ndarray,
    yaw: float | None = None,
    gripper: float | None = None,
    hand: np.ndarray | None = None,
    default_hand: np.ndarray | None = None,
) -> np.ndarray:
    """The normalised action of an absolute EE target (scripted experts, teleoperators): what
    is not given is the task's fixed value (yaw, gripper closure) or `default_hand` (zeros)."""
    if hand is None:
        hand = np.zeros(len(spec.hand_joint_names)) if default_hand is None else default_hand
    command = EECommand(
        position=np.asarray(position, dtype=np.float64),
        yaw=spec.fixed_yaw if yaw is None else float(yaw),
        gripper=spec.gripper_fixed_closure if gripper is None else float(gripper),
        hand=np.asarray(hand, dtype=np.float64),
    )
    return normalise_command(command, spec)


def clip_to_workspace(position: np.ndarray, spec: ActionSpaceSpec) -> np.ndarray:
    return np.clip(np.asarray(position, dtype=np.float64), spec.position_low, spec.position_high)


def position_step_limit(spec: ActionSpaceSpec, current_position: np.ndarray) -> np.ndarray:
    """Per-axis displacement limit at the current EE height (tighter near the bin floor)."""
    slow = spec.max_position_step_slow
    if slow is not None and spec.slow_below_z is not None and current_position[2] < spec.slow_below_z:
        return np.asarray(slow, dtype=np.float64)
    return np.asarray(spec.max_position_step, dtype=np.float64)


def limit_step(target: np.ndarray, current: np.ndarray, max_step: np.ndarray | float) -> np.ndarray:
    """Clip `target` into `current +- max_step` (per axis)."""
    return np.clip(target, current - max_step, current + max_step)


def limit_yaw_step(target: float, current: float, max_step: float) -> float:
    """Clip the yaw change along the shorter way round."""
    delta = wrap_angle(target - current)
    return current + float(np.clip(delta, -max_step, max_step))


def ema(new: np.ndarray | float, previous: np.ndarray | float, new_weight: float) -> np.ndarray | float:
    """Low-pass filter `new_weight * new + (1 - new_weight) * previous` (official: 0.25 / 0.75)."""
    return new_weight * new + (1.0 - new_weight) * previous


def ema_yaw(new: float, previous: float, new_weight: float) -> float:
    """EMA on the circle, so that filtering across +-pi does not swing the hand the long way round."""
    return previous + new_weight * wrap_angle(new - previous)
