"""`--robot.type=modem_franka`: a Franka arm (+ Franka Hand gripper) driven through franky-control."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots.config import RobotConfig

from lerobot_modem.control.franka_limits import (
    JOINT_POSITION_LOWER,
    JOINT_POSITION_UPPER,
    NUM_ARM_JOINTS,
    READY_JOINT_POSITIONS,
)
from lerobot_modem.control.task_spaces import TASK_ACTION_SPACES
from lerobot_modem.utils.config_errors import shows_config_errors

REALTIME_MODES = ("enforce", "ignore")


@RobotConfig.register_subclass("modem_franka")
@shows_config_errors
@dataclass
class ModemFrankaConfig(RobotConfig):
    """Franka arm with the simulated tasks' action space and proprioception.

    Attributes:
        task: task key whose normalised action space the robot takes (control.task_spaces).
        robot_ip: FCI address of the robot's control box (Desk: Settings > Network).
        realtime: "enforce" (hardware: libfranka refuses to run without a PREEMPT_RT kernel) or
            "ignore" (simulator and tests only: no real-time guarantees).
        connect_timeout_s: how long to wait for the FCI port to answer before giving up.
        relative_dynamics_factor: fraction (0, 1] of the Franka's velocity/acceleration/jerk limits
            that franky's motion planner may use; small values are gentle.
        collision_torque_thresholds: joint torque (N m, 7 values) above which the robot's reflex
            stops the motion (set explicitly at connect; libfranka uses lower = upper here).
        collision_force_thresholds: Cartesian force/torque (N, N m; 6 values) for the same reflex.
        max_consecutive_recoveries: automatic error recoveries allowed in a row before the robot
            gives up and raises SafetyStopError (a person must look at it).
        base_position: robot base origin in the task's world frame (m); sim: (0, 0, 0.823).
        ee_to_tcp_translation: our TCP in the EE frame that the robot reports (m). Zero when Desk's
            end effector is the Franka Hand; franka-sim reports link7, 0.2104 m above the TCP.
        ee_to_tcp_yaw: rotation (rad) of our TCP about the reported EE frame's z axis (Franka Hand
            in Desk: 0; franka-sim's link7: -pi/4).
        home_joint_positions: joint posture (rad, 7) of `home()`.
        home_on_connect: move to `home_joint_positions` when connecting (the arm will move!).
        gripper: connect the Franka Hand (off for an arm carrying another end effector).
        gripper_speed: finger speed (m/s).
        gripper_force: grasp force (N); the Franka Hand allows 70 N continuous.
        gripper_open_width: opening (m) commanded for "open".
        camera_timeout_ms: a camera frame older than this raises and stops the robot.
        cameras: LeRobot camera configs by name (e.g. left/right/top RealSense by serial number).
    """

    task: str = "bin_pick"
    robot_ip: str = "172.16.0.2"
    realtime: str = "enforce"
    connect_timeout_s: float = 3.0
    relative_dynamics_factor: float = 0.1
    collision_torque_thresholds: list[float] = field(
        default_factory=lambda: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0]
    )
    collision_force_thresholds: list[float] = field(
        default_factory=lambda: [20.0, 20.0, 20.0, 25.0, 25.0, 25.0]
    )
    max_consecutive_recoveries: int = 3
    base_position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.823])
    ee_to_tcp_translation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    ee_to_tcp_yaw: float = 0.0
    home_joint_positions: list[float] = field(default_factory=lambda: READY_JOINT_POSITIONS.tolist())
    home_on_connect: bool = False
    gripper: bool = True
    gripper_speed: float = 0.05
    gripper_force: float = 20.0
    gripper_open_width: float = 0.08
    camera_timeout_ms: float = 500.0
    cameras: dict[str, CameraConfig] = field(default_factory=dict)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.task not in TASK_ACTION_SPACES:
            raise ValueError(f"task must be one of {sorted(TASK_ACTION_SPACES)}, got {self.task!r}")
        if self.realtime not in REALTIME_MODES:
            raise ValueError(f"realtime must be one of {REALTIME_MODES}, got {self.realtime!r}")
        checks = [
            ("connect_timeout_s", self.connect_timeout_s > 0, "> 0 s"),
            ("relative_dynamics_factor", 0 < self.relative_dynamics_factor <= 1, "in (0, 1]"),
            ("max_consecutive_recoveries", self.max_consecutive_recoveries >= 0, ">= 0"),
            ("gripper_speed", 0 < self.gripper_speed <= 0.1, "in (0, 0.1] m/s"),
            ("gripper_force", 0 < self.gripper_force <= 70, "in (0, 70] N"),
            ("gripper_open_width", 0 < self.gripper_open_width <= 0.08, "in (0, 0.08] m"),
            ("camera_timeout_ms", self.camera_timeout_ms > 0, "> 0 ms"),
            ("ee_to_tcp_yaw", math.isfinite(self.ee_to_tcp_yaw), "finite"),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise ValueError(f"{name} must be {expected}, got {getattr(self, name)!r}")
        for name, values, n, low in (
            ("collision_torque_thresholds", self.collision_torque_thresholds, 7, 0.0),
            ("collision_force_thresholds", self.collision_force_thresholds, 6, 0.0),
        ):
            if len(values) != n or not all(math.isfinite(v) and v > low for v in values):
                raise ValueError(f"{name} must be {n} finite values > 0, got {values}")
        for name, values in (
            ("base_position", self.base_position),
            ("ee_to_tcp_translation", self.ee_to_tcp_translation),
        ):
            if len(values) != 3 or not all(math.isfinite(v) for v in values):
                raise ValueError(f"{name} must be 3 finite values (m), got {values}")
        home = self.home_joint_positions
        if len(home) != NUM_ARM_JOINTS or not all(
            lo <= q <= hi for q, lo, hi in zip(home, JOINT_POSITION_LOWER, JOINT_POSITION_UPPER, strict=True)
        ):
            raise ValueError(
                f"home_joint_positions must be {NUM_ARM_JOINTS} angles inside the Franka joint limits, got {home}"
            )
