"""Scripted, state-based experts (the paper's "hand-coded" demos), one per task.

Each expert reads privileged state from the unwrapped env, emits a normalised action through the
env's own action space (so demos are in exactly the policy's action units), and adds small
Gaussian noise from its own generator: deterministic given the seed.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from lerobot_modem.control import wrap_angle
from lerobot_modem.envs.bin_pick import BinPickEnv
from lerobot_modem.envs.in_hand_reorient import BOTTOM_OFFSET, NECK_OFFSET, InHandReorientEnv
from lerobot_modem.envs.incline_push import InclinePushEnv
from lerobot_modem.envs.planar_push import PlanarPushEnv


class ScriptedExpert:
    """Base class: `reset(seed)` once per episode, then `act(env)` every step."""

    def __init__(self, noise_std: float = 0.02) -> None:
        self.noise_std = noise_std
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, env: gym.Env) -> np.ndarray:
        action = self._act(env.unwrapped)
        noise = self.rng.normal(0.0, self.noise_std, size=action.shape)
        return np.clip(action + noise, -1.0, 1.0).astype(np.float32)

    def _act(self, env: gym.Env) -> np.ndarray:
        raise NotImplementedError


class PlanarPushExpert(ScriptedExpert):
    """Get behind the block (seen from the goal), lower the closed fingers, push it to the goal.

    If the block turns or slips sideways so that the fingers are no longer behind it, the expert
    lifts and re-approaches; it stops pushing once the block is close to the goal.
    """

    approach_height = 0.92
    push_height = 0.845  # TCP at the block's mid-height (fingertips 5 mm lower)
    finger_half_width = 0.012
    contact_margin = 0.012
    # How far ahead of the contact point the target is placed while pushing: the official EMA
    # (cmd = 0.25 new + 0.75 prev) closes a quarter of the gap per step, so this sets the speed.
    push_lead = 0.1
    done_distance = 0.015

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.phase = "approach"

    def _act(self, env: PlanarPushEnv) -> np.ndarray:
        obj, goal, ee = env.object_position, env.goal_position, env.ee_position
        to_goal = goal[:2] - obj[:2]
        distance = float(np.linalg.norm(to_goal))
        direction = to_goal / max(distance, 1e-6)
        # the block's extent along the push direction grows as it turns (half-extents 6 x 2 cm)
        block_yaw = env.object_yaw
        local = (
            direction[0] * math.cos(block_yaw) + direction[1] * math.sin(block_yaw),
            -direction[0] * math.sin(block_yaw) + direction[1] * math.cos(block_yaw),
        )
        extent = 0.06 * abs(local[0]) + 0.02 * abs(local[1])
        contact_distance = extent + self.finger_half_width + self.contact_margin
        behind = obj[:2] - direction * contact_distance
        # lateral offset of the fingers from the block-goal line, and how far behind the block
        rel = ee[:2] - obj[:2]
        lateral = abs(rel[0] * direction[1] - rel[1] * direction[0])
        along = -float(rel @ direction)
        yaw = 0.78
        # Near the goal the block-goal direction swings with small offsets: keep pushing there.
        if self.phase == "push" and distance > 0.09 and (lateral > 0.03 or along < 0.02):
            self.phase = "approach"
        if distance < self.done_distance:
            self.phase = "done"
        if self.phase == "approach":
            target = np.array([*behind, self.approach_height])
            if np.linalg.norm(ee[:2] - behind) < 0.03:
                self.phase = "descend"
        elif self.phase == "descend":
            # aim below the push height so the EMA-filtered command gets there in a few steps
            target = np.array([*behind, self.push_height - 0.03])
            if ee[2] < self.push_height + 0.012:
                self.phase = "push"
        elif self.phase == "push":
            lead = min(self.push_lead, distance + 0.03)  # a little overshoot so it arrives
            target = np.array([*(behind + direction * lead), self.push_height])
        else:  # done: hold still behind the block
            target = np.array([*ee[:2], self.push_height])
        if self.phase == "approach" and ee[2] < self.approach_height - 0.03:
            target = np.array([*ee[:2], self.approach_height])  # lift first, never sweep the block
        return env.normalise(target, yaw)


def run_expert_episode(env: gym.Env, expert: ScriptedExpert, seed: int) -> dict[str, float]:
    """One seeded episode; success = solved at the final step (stricter than 'ever solved')."""
    expert.reset(seed)
    env.reset(seed=seed)
    info: dict = {}
    ever = False
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(expert.act(env))
        ever |= bool(info["is_success"])
        steps += 1
        if steps >= env.unwrapped.episode_length:
            break
    return {
        "success": float(info["is_success"]),
        "ever_success": float(ever),
        "violations": float(info["safety_episode_violations"]),
        "steps": float(steps),
    }


class InclinePushExpert(ScriptedExpert):
    """Come down behind the capsule (downhill), push it up the slope and hold it at the top wall.

    Works in the bin frame (y down the slope, z normal to the floor), where the push is a straight
    line at the capsule's centre height.
    """

    contact_offset = 0.03 + 0.012 + 0.012  # capsule radius + finger half-width + margin
    clearance = 0.09  # above the capsule while moving over it (bin frame z)
    push_lead = 0.1

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.phase = "approach"

    def _act(self, env: InclinePushEnv) -> np.ndarray:
        obj = env.to_incline_frame(env.object_position)
        goal = env.to_incline_frame(env.goal_position)
        ee = env.to_incline_frame(env.ee_position)
        behind = np.array([obj[0], obj[1] + self.contact_offset, 0.03])
        if self.phase == "push" and ee[1] < obj[1] + 0.01:
            self.phase = "approach"  # the capsule slipped past the fingers
        if self.phase == "approach":
            target = behind + np.array([0.0, 0.0, self.clearance])
            if abs(ee[1] - behind[1]) < 0.02 and abs(ee[0] - behind[0]) < 0.03:
                self.phase = "descend"
        elif self.phase == "descend":
            target = behind - np.array([0.0, 0.0, 0.03])
            if ee[2] < 0.045:
                self.phase = "push"
        else:
            # drive the contact point past the goal so the capsule stays pressed on the top wall
            target_y = max(behind[1] - self.push_lead, goal[1] + self.contact_offset - 0.03)
            target = np.array([obj[0], target_y, 0.03])  # push at the centre: no spin
        return env.normalise(env.from_incline_frame(target))


class BinPickExpert(ScriptedExpert):
    """Align over the block across its short side, descend, close, lift to the goal and hold.

    Re-aligns if the block is dropped. The official BinPickPolicy uses the same stages.
    """

    hover_height = 0.98
    grasp_height = 0.862  # TCP 6 mm above the block centre, fingertips 1.5 cm above the floor
    close_steps = 4

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.phase = "align"
        self._closing = 0

    def _act(self, env: BinPickEnv) -> np.ndarray:
        obj, ee = env.object_position, env.ee_position
        # fingers close along the hand's y axis: align the hand's x with the block's long axis;
        # the flange yaw is the hand yaw + 45 deg, folded into [0, pi] (the hand is symmetric)
        yaw = wrap_angle(env.object_yaw + math.pi / 4)
        if yaw < 0.0:
            yaw += math.pi
        yaw_error = abs(wrap_angle(yaw - env.ee_yaw))
        xy_error = float(np.linalg.norm(ee[:2] - obj[:2]))
        if self.phase == "lift" and obj[2] < 0.87 and ee[2] > 0.95:
            self.phase = "align"  # dropped it: start over
        if self.phase == "align":
            target, gripper = np.array([obj[0], obj[1], self.hover_height]), 0.0
            if xy_error < 0.008 and yaw_error < 0.05 and ee[2] < self.hover_height + 0.03:
                self.phase = "descend"
        elif self.phase == "descend":
            target, gripper = np.array([obj[0], obj[1], self.grasp_height - 0.02]), 0.0
            if ee[2] < self.grasp_height + 0.006:
                self.phase, self._closing = "close", 0
        elif self.phase == "close":
            target, gripper = np.array([obj[0], obj[1], self.grasp_height]), 1.0
            self._closing += 1
            if self._closing >= self.close_steps:
                self.phase = "lift"
        else:
            target, gripper = env.goal_position, 1.0
        return env.normalise(target, yaw, gripper)


# Hand poses in the action's joint order (tf_adb, tf_mcp, tf_pip, tf_dip, ff_adb, ff_mcp, ff_pip,
# pf_adb, pf_mcp, pf_pip). The pinky stays curled out of the way; thumb and index pinch.
HAND_OPEN = np.array([0.0, -0.2, 0.0, 0.0, 0.0, -0.2, 0.0, 0.0, 1.0, 0.8])
HAND_PINCH = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.8])
# the official end pose (MCPs); thumb and index spread apart (abduction) so they pass each other
HAND_END = np.array([-0.6, 0.75, 0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.75, 0.3])


class InHandReorientExpert(ScriptedExpert):
    """Pinch the bottle's neck, lift it so it swings upright about the pinch, set it down, let go,
    lift clear and close into the end pose.

    Thumb and index close along the hand's y axis, so the hand's x axis is aligned with the bottle;
    the pinch (point contacts, little torsional friction) is a pivot about that y axis.
    """

    hover_height = 0.98
    # just high enough for the swinging bottle to clear the floor (pinch 14.5 cm above its bottom):
    # it swings upright close to where it is set down, with no long descent to shake it loose
    lift_height = 1.015
    finish_height = 1.075
    pinch_offset = 0.028  # thumb and index sit at hand x = 0.028: centre them on the neck
    pinch_steps = 6
    release_steps = 5
    # the ball fingertips' centres are 1 cm below the TCP: pinch with them at the neck's equator,
    # so only the balls touch (two points, a clean pivot), never the phalanges above them
    tip_below_tcp = 0.01

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.phase = "align"
        self._count = 0
        self._grasp_xy: np.ndarray | None = None
        self._yaw: float | None = None

    def _choose_yaw(self, heading: float, env: InHandReorientEnv) -> tuple[float, np.ndarray]:
        low, high = env.action_spec.yaw_range
        for hand_heading in (heading, heading + math.pi):
            yaw = hand_heading + math.pi / 4  # flange yaw = hand yaw - HAND_MOUNT_YAW
            yaw = low + (yaw - low) % (2 * math.pi)
            if yaw <= high:
                return yaw, np.array([math.cos(hand_heading), math.sin(hand_heading)])
        raise AssertionError("a pi-wide set of headings always fits the yaw range")

    def _act(self, env: InHandReorientEnv) -> np.ndarray:
        obj, ee, axis = env.object_position, env.ee_position, env.object_axis
        self._count += 1
        if self.phase in ("align", "descend"):
            heading = math.atan2(axis[1], axis[0])
            self._yaw, hand_x = self._choose_yaw(heading, env)
            neck = obj + axis * NECK_OFFSET
            self._grasp_xy = neck[:2] - self.pinch_offset * hand_x
            self._neck_z = float(neck[2])
        xy, yaw = self._grasp_xy, self._yaw
        if self.phase == "align":
            target, hand = np.array([*xy, self.hover_height]), HAND_OPEN
            yaw_error = abs(wrap_angle(yaw - env.ee_yaw))
            if np.linalg.norm(ee[:2] - xy) < 0.006 and yaw_error < 0.05 and ee[2] < self.hover_height + 0.03:
                self.phase = "descend"
        elif self.phase == "descend":
            target, hand = np.array([*xy, self._neck_z + self.tip_below_tcp - 0.015]), HAND_OPEN
            if ee[2] < self._neck_z + self.tip_below_tcp + 0.004:
                self.phase, self._count = "pinch", 0
        elif self.phase == "pinch":
            # close gradually: fingers that slam shut knock the lying bottle round before both touch
            closing = min(self._count / self.pinch_steps, 1.0)
            target = np.array([*xy, self._neck_z + self.tip_below_tcp])
            hand = HAND_OPEN + closing * (HAND_PINCH - HAND_OPEN)
            if self._count >= self.pinch_steps + 2:
                self.phase, self._count = "lift", 0
        elif self.phase == "lift":
            # lift and wait for the bottle to swing upright about the pinch
            target, hand = np.array([*xy, self.lift_height]), HAND_PINCH
            settled = axis[2] > 0.985 and np.linalg.norm(env.object_angular_velocity) < 0.5
            if ee[2] > self.lift_height - 0.02 and (settled or self._count >= 40):
                self.phase, self._count = "lower", 0
        elif self.phase == "lower":
            # bottle bottom = pinch - (neck offset + half body). From higher up, descend steadily to
            # 4 cm above the set-down height; wait there until the bottle hangs straight; then creep
            # down and stop 3 mm above the floor, so the released bottle drops flat onto its base
            set_down = 0.83 + NECK_OFFSET + BOTTOM_OFFSET + self.tip_below_tcp + 0.003
            hand = HAND_PINCH
            if ee[2] > set_down + 0.045:
                # steadily, not in one jump: a jerk sets the pinched bottle swinging
                target = np.array([*xy, max(set_down + 0.04, ee[2] - 0.05)])
            elif axis[2] < 0.99 and self._count < 40:
                target = np.array([*xy, set_down + 0.04])  # hold until it hangs straight again
            else:
                target = np.array([*xy, max(set_down, ee[2] - 0.02)])
                if abs(ee[2] - set_down) < 0.003 or self._count >= 60:
                    self.phase, self._count = "release", 0
        elif self.phase == "release":
            opening = min(self._count / self.release_steps, 1.0)  # gently: do not flick it over
            target, hand = np.array([*xy, ee[2]]), HAND_PINCH + opening * (HAND_OPEN - HAND_PINCH)
            if self._count >= self.release_steps + 2:
                self.phase, self._count = "retreat", 0
        elif self.phase == "retreat":
            target, hand = np.array([*xy, self.finish_height]), HAND_OPEN
            if ee[2] > self.finish_height - 0.012:
                self.phase = "finish"
        else:
            target, hand = np.array([*xy, self.finish_height]), HAND_END
        if self.phase in ("lift", "lower") and obj[2] < 0.87 and ee[2] > 1.0:
            self.phase = "align"  # dropped it: start over
        return env.normalise(target, yaw, hand=hand)


EXPERTS: dict[str, type[ScriptedExpert]] = {
    "planar_push": PlanarPushExpert,
    "incline_push": InclinePushExpert,
    "bin_pick": BinPickExpert,
    "in_hand_reorient": InHandReorientExpert,
}


def make_expert(task: str, noise_std: float = 0.02) -> ScriptedExpert:
    try:
        return EXPERTS[task](noise_std=noise_std)
    except KeyError:
        raise ValueError(f"no scripted expert for task '{task}', expected one of {sorted(EXPERTS)}") from None
