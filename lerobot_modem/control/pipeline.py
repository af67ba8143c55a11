"""ActionPipeline: normalised action -> safe, smoothed EE command (shared by sim and real Franka).

Order as in the official env step (docs/official_code.md#env-step-order): unnormalise and clip to the workspace,
limit the displacement relative to the *measured* EE pose, then low-pass against the previous
command. The simulator then runs its IK; the real arm sends the command to franky.
"""

from __future__ import annotations

import numpy as np

from lerobot_modem.control.action_space import (
    ActionSpaceSpec,
    EECommand,
    clip_to_workspace,
    ema,
    ema_yaw,
    limit_step,
    limit_yaw_step,
    position_step_limit,
    unnormalise_action,
    yaw_into_range,
)


class ActionPipeline:
    """Holds the previous command (the EMA state); everything else is in pure functions."""

    def __init__(self, spec: ActionSpaceSpec) -> None:
        self.spec = spec
        self._previous: EECommand | None = None

    @property
    def previous(self) -> EECommand | None:
        return None if self._previous is None else self._previous.copy()

    def reset(self, ee_position: np.ndarray, ee_yaw: float, hand: np.ndarray | None = None) -> None:
        """Start from the measured pose, so the first command does not jump towards stale targets."""
        yaw = yaw_into_range(ee_yaw, self.spec.yaw_range) if self.spec.yaw_range else self.spec.fixed_yaw
        n_hand = len(self.spec.hand_joint_names)
        self._previous = EECommand(
            position=clip_to_workspace(ee_position, self.spec),
            yaw=yaw,
            gripper=self.spec.gripper_fixed_closure,
            hand=np.zeros(n_hand) if hand is None else np.asarray(hand, dtype=np.float64).copy(),
        )

    def step(self, action: np.ndarray, ee_position: np.ndarray, ee_yaw: float) -> EECommand:
        """Map one normalised action to the EE command to track this control step.

        Raises ValueError (naming the field) on a wrong shape or a non-finite value, before any
        state changes.
        """
        if self._previous is None:
            raise RuntimeError("ActionPipeline.step called before reset(ee_position, ee_yaw)")
        spec = self.spec
        target = unnormalise_action(action, spec)
        ee_position = np.asarray(ee_position, dtype=np.float64)
        position = limit_step(target.position, ee_position, position_step_limit(spec, ee_position))
        position = ema(position, self._previous.position, spec.ema_new_weight)
        if spec.yaw_range is not None:
            yaw = limit_yaw_step(target.yaw, ee_yaw, spec.max_yaw_step)
            yaw = yaw_into_range(ema_yaw(yaw, self._previous.yaw, spec.ema_new_weight), spec.yaw_range)
        else:
            yaw = spec.fixed_yaw
        # Gripper and hand are not smoothed (official): a binary grasp must not fade in over steps.
        command = EECommand(
            position=clip_to_workspace(position, spec), yaw=yaw, gripper=target.gripper, hand=target.hand
        )
        self._previous = command.copy()
        return command
