"""Base gymnasium env for the MoDem-V2 Franka tasks (docs/tasks.md).

One control step (12.5 Hz) = action pipeline (lerobot_modem.control) -> damped-least-squares IK ->
per-step joint clip -> 40 physics substeps of 2 ms. Within the step the joint target is ramped
linearly from the previous target to the new one, as the Franka's own motion generator interpolates
commands; a target *jump* at the first substep would demand kp * 0.25 rad ~ 220 N m and make every
ordinary motion a torque violation. The safety monitor runs at every substep.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # mujoco reads it once, at import (docs/tasks.md#rendering)

import math
import time
from abc import abstractmethod
from fractions import Fraction
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from lerobot_modem.control import ActionPipeline, ActionSpaceSpec, EECommand, normalise_target
from lerobot_modem.control.depth import depth_to_uint8
from lerobot_modem.control.franka_limits import GRIPPER_FINGER_TRAVEL, READY_JOINT_POSITIONS
from lerobot_modem.envs.ik import DampedLeastSquaresIK, canonical_quat, hand_down_quat, yaw_of_hand
from lerobot_modem.envs.mjcf import load_model
from lerobot_modem.envs.safety import SafetyMonitor, StepSafety, safety_info
from lerobot_modem.tasks import CONTROL_HZ as TASK_CONTROL_HZ
from lerobot_modem.tasks import CONTROL_PERIOD_S
from lerobot_modem.tasks import task as task_spec

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
ARM_ACTUATORS = tuple(f"act_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_left", "finger_right")
CAMERAS = ("left", "right", "top", "wrist")
OBS_TYPES = ("pixels", "state", "pixels_state")
PHYSICS_TIMESTEP = 0.002
SUBSTEPS = round(CONTROL_PERIOD_S / PHYSICS_TIMESTEP)  # 40 x 2 ms = 80 ms = 12.5 Hz, as the official envs


class ControlRate(np.float64):
    """A rate that is a float everywhere and also a rational for PyAV.

    12.5 Hz is not an integer. LeRobot hands `metadata["render_fps"]` to PyAV for eval videos and
    recorded datasets, and PyAV needs `.numerator`/`.denominator` (a plain float raises inside
    lerobot-eval's video thread and the video is silently missing); JSON, numpy and gymnasium's
    checker need a float. This is both.
    """

    @property
    def numerator(self) -> int:
        return Fraction(float(self)).limit_denominator(1000).numerator

    @property
    def denominator(self) -> int:
        return Fraction(float(self)).limit_denominator(1000).denominator


CONTROL_HZ = ControlRate(1.0 / (PHYSICS_TIMESTEP * SUBSTEPS))
assert float(CONTROL_HZ) == TASK_CONTROL_HZ, "the physics substeps must make the registry's control rate"
# Fingers are driven 1 cm past closed so a grasped object is squeezed rather than just touched.
FINGER_SQUEEZE = 0.01


def validate_env_options(
    obs_type: str,
    cameras: tuple[str, ...],
    image_size: int,
    render_size: int = 224,
    render_mode: str | None = "rgb_array",
    torque_penalty: float = 0.0,
) -> None:
    """Raise ValueError naming the bad option (shared by the env and its LeRobot EnvConfig)."""
    if obs_type not in OBS_TYPES:
        raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
    unknown = [c for c in cameras if c not in CAMERAS]
    if unknown or not cameras or len(set(cameras)) != len(cameras):
        raise ValueError(
            f"cameras: got {list(cameras)}, expected a non-empty list of distinct names from {CAMERAS}"
        )
    for name, size in (("image_size", image_size), ("render_size", render_size)):
        if not isinstance(size, int | np.integer) or isinstance(size, bool) or not 0 < size <= 2048:
            raise ValueError(f"{name} must be an int in [1, 2048], got {size!r}")
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
    if not math.isfinite(torque_penalty) or torque_penalty < 0:
        raise ValueError(f"torque_penalty must be a finite value >= 0, got {torque_penalty}")


class ModemFrankaEnv(gym.Env):
    """A Franka task with the shared Cartesian action pipeline, IK, cameras and safety monitor.

    Subclasses set the class attributes and implement the task hooks (`_reset_task`,
    `_object_state`, `_is_solved`).

    Args:
        obs_type: "pixels" (camera images + proprioception, the paper), "state" (proprioception +
            privileged object state in `environment_state`, no rendering) or "pixels_state" (both).
        cameras: camera names for the pixel observation; default: the task's cameras.
        image_size: square image side in pixels (64 default for CPU, 224 for paper fidelity).
        depth: also render depth per camera: obs["depth"][cam] in metres (float32, (H, W, 1)), and
            obs["pixels"][f"{cam}_depth"] as uint8 (H, W, 1), linear in metres over
            control.depth.DEPTH_RANGE_M -- the form LeRobot carries to `observation.images.<cam>_depth`.
        render_mode: "rgb_array" (render() returns the first camera at `render_size`) or None.
        render_size: side of the render() frame.
        torque_penalty: weight of -||tau_arm|| in the reward (the paper's appendix baseline); 0 = off.
        fault_on_violation: end the episode (terminated=True) at the first safety violation, as a
            real Franka reflex would stop the robot.
        joint_step_limits: per-step joint target clip (rad/step, 7 values); default: the task's.
        action_spec: replaces the task's action space (e.g. a wider workspace for safety tests).
        orientation_noise_std: std (rad) of Gaussian noise added to the fixed roll and pitch at every
            step, unseen by the agent; the official BinPick adds ~0.31 rad, BinReorient ~0.16 rad
            (one-sided there). 0 = off.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    task_key: ClassVar[str]
    task_description: str
    action_spec: ClassVar[ActionSpaceSpec]
    xml_file: ClassVar[str]
    end_effector: ClassVar[str] = "gripper"
    home_hand_positions: ClassVar[tuple[float, ...]] = ()  # hand joints at reset (dmanus only)
    default_cameras: ClassVar[tuple[str, ...]]
    episode_length: ClassVar[int]
    object_state_dim: ClassVar[int]
    home_ee_position: ClassVar[tuple[float, float, float]]
    home_ee_yaw: ClassVar[float]
    default_joint_step_limits: ClassVar[tuple[float, ...]] = (0.15, 0.25, 0.1, 0.25, 0.1, 0.25, 0.2)
    settle_substeps: ClassVar[int] = 25  # physics run at reset so objects come to rest

    def __init_subclass__(cls, **kwargs) -> None:
        """A task's env class takes its episode length, default cameras and description from the
        task registry (lerobot_modem.tasks), which robots and the online engine read as well."""
        super().__init_subclass__(**kwargs)
        if "task_key" in cls.__dict__:
            spec = task_spec(cls.task_key)
            cls.episode_length, cls.default_cameras = spec.episode_length, spec.cameras
            cls.task_description = spec.description

    def __init__(
        self,
        obs_type: str = "pixels",
        cameras: tuple[str, ...] | list[str] | None = None,
        image_size: int = 64,
        depth: bool = False,
        render_mode: str | None = "rgb_array",
        render_size: int = 224,
        torque_penalty: float = 0.0,
        fault_on_violation: bool = False,
        joint_step_limits: tuple[float, ...] | list[float] | None = None,
        action_spec: ActionSpaceSpec | None = None,
        orientation_noise_std: float = 0.0,
    ) -> None:
        if not math.isfinite(orientation_noise_std) or orientation_noise_std < 0:
            raise ValueError(
                f"orientation_noise_std must be a finite value >= 0, got {orientation_noise_std}"
            )
        if action_spec is not None:
            if action_spec.dim != type(self).action_spec.dim:
                raise ValueError(
                    f"action_spec must keep the task's {type(self).action_spec.dim} action dims, "
                    f"got {action_spec.dim}"
                )
            self.action_spec = action_spec
        cameras = tuple(self.default_cameras if cameras is None else cameras)
        validate_env_options(obs_type, cameras, image_size, render_size, render_mode, torque_penalty)
        steps = self.default_joint_step_limits if joint_step_limits is None else tuple(joint_step_limits)
        if len(steps) != 7 or min(steps) <= 0:
            raise ValueError(f"joint_step_limits must be 7 positive values (rad/step), got {steps}")

        self.obs_type, self.cameras, self.image_size, self.depth = obs_type, cameras, int(image_size), depth
        self.render_mode, self.render_size = render_mode, int(render_size)
        self.torque_penalty, self.fault_on_violation = float(torque_penalty), bool(fault_on_violation)
        self.joint_step_limits = np.asarray(steps, dtype=np.float64)
        self.orientation_noise_std = float(orientation_noise_std)
        self.task = self.task_key  # LeRobot's async vector envs need both string attributes

        self.model = load_model(self.xml_file, self.end_effector)
        self.model.opt.timestep = PHYSICS_TIMESTEP
        self.model.vis.global_.offwidth = max(
            self.model.vis.global_.offwidth, self.image_size, self.render_size
        )
        self.model.vis.global_.offheight = max(
            self.model.vis.global_.offheight, self.image_size, self.render_size
        )
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._arm_qpos = m.jnt_qposadr[[m.joint(j).id for j in ARM_JOINTS]]
        self._arm_dof = m.jnt_dofadr[[m.joint(j).id for j in ARM_JOINTS]]
        ee_joints = FINGER_JOINTS if self.end_effector == "gripper" else self.action_spec.hand_joint_names
        ee_joint_ids = [m.joint(j).id for j in ee_joints]
        self._ee_qpos = m.jnt_qposadr[ee_joint_ids]
        self._ee_dof = m.jnt_dofadr[ee_joint_ids]
        self._ee_range = m.jnt_range[ee_joint_ids].copy()
        self._arm_act = np.array([m.actuator(a).id for a in ARM_ACTUATORS])
        self._ee_act = np.array([m.actuator(f"act_{j}").id for j in ee_joints])
        self._arm_ctrl_low = m.actuator_ctrlrange[self._arm_act, 0].copy()
        self._arm_ctrl_high = m.actuator_ctrlrange[self._arm_act, 1].copy()
        self._tcp = m.site("tcp").id

        self.home_joint_positions = self._solve_home_posture()
        spec = self.action_spec
        mid_yaw = 0.5 * sum(spec.yaw_range) if spec.yaw_range is not None else spec.fixed_yaw
        self._quat_reference = hand_down_quat(mid_yaw, spec.roll, spec.pitch)
        self.ik = DampedLeastSquaresIK(m, "tcp", ARM_JOINTS, rest_posture=self.home_joint_positions)
        self.pipeline = ActionPipeline(self.action_spec)
        self.monitor = SafetyMonitor(m, ARM_ACTUATORS)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.action_spec.dim,), dtype=np.float32)
        self.observation_space = self._make_observation_space()
        self._renderer: mujoco.Renderer | None = None
        self._video_renderer: mujoco.Renderer | None = None
        self._joint_target = self.home_joint_positions.copy()
        self._elapsed_steps = 0
        self._command: EECommand | None = None
        self._last_torque_norm = 0.0
        self.timings = {"ik": 0.0, "physics": 0.0, "render": 0.0}  # seconds, read by bench_envs.py
        self._timing = False

    # ----------------------------------------------------------------- task hooks
    @abstractmethod
    def _reset_task(self, rng: np.random.Generator) -> None:
        """Place objects (qpos) for a new episode; the robot is already at its home posture."""

    @abstractmethod
    def _object_state(self) -> np.ndarray:
        """Privileged object/goal state (object_state_dim,) for obs_type 'state'."""

    @abstractmethod
    def _is_solved(self) -> bool:
        """Task success right now (docs/tasks.md)."""

    # ----------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_qpos] = self.home_joint_positions
        home_hand = np.asarray(self.home_hand_positions, dtype=np.float64)
        ee_target = self._end_effector_target(self.action_spec.gripper_fixed_closure, home_hand)
        d.qpos[self._ee_qpos] = np.clip(ee_target, self._ee_range[:, 0], self._ee_range[:, 1])
        self._joint_target = self.home_joint_positions.copy()
        d.ctrl[self._arm_act] = self._joint_target
        d.ctrl[self._ee_act] = ee_target
        self._reset_task(self.np_random)
        mujoco.mj_forward(m, d)
        for _ in range(self.settle_substeps):  # not monitored: the robot holds still while objects settle
            mujoco.mj_step(m, d)
        self.pipeline.reset(self.ee_position, self.ee_yaw, hand=home_hand)
        self.monitor.reset()
        self._elapsed_steps = 0
        self._command = self.pipeline.previous
        # the same keys as step()'s info, so vector envs and recorders see one schema
        info = {
            "is_success": self._is_solved(),
            "ik_position_error": 0.0,
            "joint_torque_norm": 0.0,
            **safety_info(StepSafety.none(), self.monitor.episode),
        }
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        # The pipeline validates shape and finiteness before anything reaches the simulator.
        command = self.pipeline.step(action, self.ee_position, self.ee_yaw)
        self._command = command
        joint_target = self._joint_targets_for(command)
        safety = self._run_substeps(joint_target, self._end_effector_target(command.gripper, command.hand))
        self._elapsed_steps += 1
        solved = self._is_solved()
        reward = float(solved) - self.torque_penalty * self._last_torque_norm
        terminated = self.fault_on_violation and safety.any_fault
        info = {
            "is_success": solved,
            "ik_position_error": self.ik.last_error[0],
            "joint_torque_norm": self._last_torque_norm,
            **safety_info(safety, self.monitor.episode),
        }
        return self._observation(), reward, terminated, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._video_renderer is None:
            self._video_renderer = self._make_renderer(self.render_size)
        self._video_renderer.update_scene(self.data, camera=self.cameras[0])
        return self._video_renderer.render()

    def close(self) -> None:
        for renderer in (self._renderer, self._video_renderer):
            if renderer is not None:
                renderer.close()
        self._renderer = self._video_renderer = None

    # ----------------------------------------------------------------- robot state
    @property
    def ee_position(self) -> np.ndarray:
        return self.data.site_xpos[self._tcp].copy()

    @property
    def ee_yaw(self) -> float:
        return yaw_of_hand(self.data.site_xmat[self._tcp])

    @property
    def gripper_opening(self) -> float:
        """Distance between the fingers (m); gripper tasks only."""
        if self.end_effector != "gripper":
            raise AttributeError(f"{self.task_key} has no parallel gripper")
        return float(np.sum(self.data.qpos[self._ee_qpos]))

    @property
    def hand_positions(self) -> np.ndarray:
        """End-effector joint positions (the 2 finger slides, or the 10 hand joints)."""
        return self.data.qpos[self._ee_qpos].copy()

    @property
    def elapsed_steps(self) -> int:
        return self._elapsed_steps

    def normalise(
        self,
        position: np.ndarray,
        yaw: float | None = None,
        gripper: float | None = None,
        hand: np.ndarray | None = None,
    ) -> np.ndarray:
        """Normalised action for an absolute EE target (for experts and teleoperators)."""
        home_hand = np.asarray(self.home_hand_positions, dtype=np.float64)
        return normalise_target(self.action_spec, position, yaw, gripper, hand, default_hand=home_hand)

    # ----------------------------------------------------------------- internals
    def _solve_home_posture(self) -> np.ndarray:
        ik = DampedLeastSquaresIK(
            self.model, "tcp", ARM_JOINTS, READY_JOINT_POSITIONS, max_iterations=300, tolerance=1e-6
        )
        quat = hand_down_quat(self.home_ee_yaw, self.action_spec.roll, self.action_spec.pitch)
        q = ik.solve(READY_JOINT_POSITIONS, np.asarray(self.home_ee_position), quat)
        if ik.last_error[0] > 1e-3 or ik.last_error[1] > 1e-2:
            raise RuntimeError(f"{self.task_key}: home EE pose unreachable (IK error {ik.last_error})")
        return q

    def _joint_targets_for(self, command: EECommand) -> np.ndarray:
        t0 = self._clock()
        roll, pitch = self.action_spec.roll, self.action_spec.pitch
        if self.orientation_noise_std > 0.0:
            # hidden roll/pitch noise, as the official BinPick/BinReorient add to every action
            roll, pitch = np.array([roll, pitch]) + self.np_random.normal(0.0, self.orientation_noise_std, 2)
        quat = hand_down_quat(command.yaw, roll, pitch)
        q_ik = self.ik.solve(self._joint_target, command.position, quat)
        q_now = self.data.qpos[self._arm_qpos]
        # Per-step joint clip around the measured joints (official vel_limits['jnt']).
        q = np.clip(q_ik, q_now - self.joint_step_limits, q_now + self.joint_step_limits)
        q = np.clip(q, self._arm_ctrl_low, self._arm_ctrl_high)
        self._add_time("ik", t0)
        return q

    def _end_effector_target(self, closure: float, hand: np.ndarray) -> np.ndarray:
        """Servo targets of the end effector: both finger slides, or the hand joints."""
        if self.end_effector == "gripper":
            return np.full(2, (1.0 - closure) * GRIPPER_FINGER_TRAVEL - closure * FINGER_SQUEEZE)
        return np.clip(hand, self._ee_range[:, 0], self._ee_range[:, 1])

    def _run_substeps(self, joint_target: np.ndarray, ee_target: np.ndarray) -> StepSafety:
        t0 = self._clock()
        m, d, monitor = self.model, self.data, self.monitor
        start = self._joint_target
        torque_sum = np.zeros(7)
        # The end effector is not ramped (the official hand commands are not smoothed either).
        d.ctrl[self._ee_act] = ee_target
        for k in range(1, SUBSTEPS + 1):
            mujoco.mj_step1(m, d)
            d.ctrl[self._arm_act] = start + (k / SUBSTEPS) * (joint_target - start)
            monitor.check_before_actuation(d)
            mujoco.mj_step2(m, d)
            monitor.check_after_actuation(d)
            torque_sum += d.actuator_force[self._arm_act]
        self._joint_target = joint_target
        self._last_torque_norm = float(np.linalg.norm(torque_sum / SUBSTEPS))
        self._add_time("physics", t0)
        return monitor.end_step()

    def _make_observation_space(self) -> spaces.Dict:
        h = w = self.image_size
        obs: dict[str, spaces.Space] = {
            "agent_pos": spaces.Box(-np.inf, np.inf, shape=(self.agent_pos_dim(),), dtype=np.float32)
        }
        if self.obs_type in ("pixels", "pixels_state"):
            pixels = {c: spaces.Box(0, 255, shape=(h, w, 3), dtype=np.uint8) for c in self.cameras}
            if self.depth:
                pixels |= {
                    f"{c}_depth": spaces.Box(0, 255, shape=(h, w, 1), dtype=np.uint8) for c in self.cameras
                }
            obs["pixels"] = spaces.Dict(pixels)
            if self.depth:
                obs["depth"] = spaces.Dict(
                    {c: spaces.Box(0.0, np.inf, shape=(h, w, 1), dtype=np.float32) for c in self.cameras}
                )
        if self.obs_type in ("state", "pixels_state"):
            obs["environment_state"] = spaces.Box(
                -np.inf, np.inf, shape=(self.object_state_dim,), dtype=np.float32
            )
        return spaces.Dict(obs)

    @classmethod
    def agent_pos_dim(cls) -> int:
        """Proprioception size: arm q (7), end-effector q, arm qd (7), end-effector qd, TCP position (3),
        TCP quaternion w-x-y-z (4, sign chosen to be continuous over the task's yaw range). The gripper contributes its opening and opening rate (23-D in all,
        like the official state); the 10-DoF hand its joint positions and velocities (41-D, also official).
        """
        ee = 1 if cls.end_effector == "gripper" else len(cls.action_spec.hand_joint_names)
        return 2 * (7 + ee) + 7

    def _ee_proprio(self, values: np.ndarray) -> np.ndarray:
        # the two finger slides move together: their sum is the opening (and opening rate)
        return np.array([values.sum()]) if self.end_effector == "gripper" else values

    def _proprioception(self) -> np.ndarray:
        d = self.data
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self._tcp])
        quat = canonical_quat(quat, self._quat_reference)
        return np.concatenate(
            (
                d.qpos[self._arm_qpos],
                self._ee_proprio(d.qpos[self._ee_qpos]),
                d.qvel[self._arm_dof],
                self._ee_proprio(d.qvel[self._ee_dof]),
                d.site_xpos[self._tcp],
                quat,
            )
        ).astype(np.float32)

    def _observation(self) -> dict[str, Any]:
        obs: dict[str, Any] = {"agent_pos": self._proprioception()}
        if self.obs_type in ("pixels", "pixels_state"):
            t0 = self._clock()
            if self._renderer is None:
                self._renderer = self._make_renderer(self.image_size)
            renderer = self._renderer
            obs["pixels"] = {}
            for cam in self.cameras:
                renderer.update_scene(self.data, camera=cam)
                obs["pixels"][cam] = renderer.render().copy()
            if self.depth:
                obs["depth"] = {}
                renderer.enable_depth_rendering()
                for cam in self.cameras:
                    renderer.update_scene(self.data, camera=cam)
                    depth = renderer.render()[..., None].astype(np.float32)
                    obs["depth"][cam] = depth
                    obs["pixels"][f"{cam}_depth"] = depth_to_uint8(depth)
                renderer.disable_depth_rendering()
            self._add_time("render", t0)
        if self.obs_type in ("state", "pixels_state"):
            obs["environment_state"] = self._object_state().astype(np.float32)
        return obs

    def _make_renderer(self, size: int) -> mujoco.Renderer:
        try:
            return mujoco.Renderer(self.model, size, size)
        except mujoco.FatalError as e:
            raise RuntimeError(
                "cannot create an offscreen OpenGL context: mujoco reads MUJOCO_GL once, when it is "
                "first imported, so set MUJOCO_GL=egl (or osmesa) before anything imports mujoco "
                f"(now {os.environ.get('MUJOCO_GL')!r}, possibly set too late); obs_type='state' "
                "needs no rendering"
            ) from e

    # Timing hooks for scripts/bench_envs.py; off by default so env steps pay nothing.
    def enable_timing(self, enabled: bool = True) -> None:
        self._timing = enabled
        self.timings = {"ik": 0.0, "physics": 0.0, "render": 0.0}

    def _clock(self) -> float:
        return time.perf_counter() if self._timing else 0.0

    def _add_time(self, key: str, t0: float) -> None:
        if self._timing:
            self.timings[key] += time.perf_counter() - t0


class FreeObjectGoalEnv(ModemFrankaEnv):
    """A task with one free-floating rigid `object` (MJCF joint and body named "object") that is
    solved when the object's centre is within `success_distance` of the fixed `goal` (planar push,
    bin pick). Subclasses set `goal`, `success_distance` and `_reset_task`."""

    goal: ClassVar[np.ndarray]
    success_distance: ClassVar[float]
    object_state_dim = 10  # object position (3), object quaternion (4), goal position (3)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._obj_qpos = int(self.model.jnt_qposadr[self.model.joint("object").id])
        self._obj_body = self.model.body("object").id

    def _place_object(self, position: np.ndarray, yaw: float = 0.0) -> None:
        quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        self.data.qpos[self._obj_qpos : self._obj_qpos + 7] = np.concatenate((position, quat))

    @property
    def object_position(self) -> np.ndarray:
        return self.data.xpos[self._obj_body].copy()

    @property
    def object_yaw(self) -> float:
        w, x, y, z = self.data.xquat[self._obj_body]
        return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))

    @property
    def goal_position(self) -> np.ndarray:
        return self.goal.copy()

    def _object_state(self) -> np.ndarray:
        return np.concatenate((self.data.xpos[self._obj_body], self.data.xquat[self._obj_body], self.goal))

    def _is_solved(self) -> bool:
        return bool(np.linalg.norm(self.data.xpos[self._obj_body] - self.goal) < self.success_distance)
