"""The Franka arm as a LeRobot `Robot`, with the simulated tasks' action and observation layout.

One control step (`send_action`, 12.5 Hz): the normalised action goes through the shared action
pipeline (control.ActionPipeline: workspace clip, per-step displacement limit relative to the
*measured* TCP, EMA), becomes an absolute TCP pose (xyz + yaw, roll/pitch fixed), and is streamed
to franky as a preempting asynchronous `CartesianMotion`: franky's Ruckig planner and the robot's
own 1 kHz loop interpolate it within the configured dynamics. Nothing reaches the driver that did
not pass the pipeline.

Faults (reflexes, rejected commands, lost connection, stalled cameras) are safety violations:
each is counted in `safety`, the arm is recovered automatically at most
`max_consecutive_recoveries` times in a row, and `disconnect()` always stops motion first.
"""

from __future__ import annotations

import logging
import time
from functools import cached_property
from typing import Any

import numpy as np
from lerobot.cameras import make_cameras_from_configs
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_modem.control import ActionPipeline, EECommand, action_space_for, normalise_command
from lerobot_modem.robots import live
from lerobot_modem.robots.cameras import (
    CameraStalledError,
    camera_features,
    connect_cameras,
    read_frames,
)
from lerobot_modem.robots.franka.config_modem_franka import ModemFrankaConfig
from lerobot_modem.robots.franka.geometry import (
    FrameMap,
    quat_wxyz,
    tcp_rotation,
    xyzw_from_matrix,
    yaw_of_tcp,
)
from lerobot_modem.robots.network import probe_tcp
from lerobot_modem.robots.safety import SafetyLog, SafetyStopError

logger = logging.getLogger(__name__)

FCI_PORT = 1337  # libfranka's fixed command port

# Proprioception, in the order of the simulated tasks' `agent_pos` (envs/base.py, 23-D): arm q (7),
# gripper opening (1), arm qd (7), gripper opening rate (1), TCP position (3), TCP quat w-x-y-z (4).
PROPRIOCEPTION_NAMES: tuple[str, ...] = (
    *(f"joint{i}.pos" for i in range(1, 8)),
    "gripper.opening",
    *(f"joint{i}.vel" for i in range(1, 8)),
    "gripper.opening_vel",
    "tcp.x",
    "tcp.y",
    "tcp.z",
    "tcp.qw",
    "tcp.qx",
    "tcp.qy",
    "tcp.qz",
)


def _import_franky():
    try:
        import franky
    except ImportError as error:
        raise ImportError(
            "modem_franka needs franky-control: pip install 'lerobot_policy_modem_v2[hardware]' "
            "(a Panda/FER needs franky's server-5 build, see docs/hardware.md)"
        ) from error
    return franky


class ModemFranka(Robot):
    """Franka arm (+ Franka Hand) through franky-control; see the module docstring."""

    config_class = ModemFrankaConfig
    name = "modem_franka"

    def __init__(self, config: ModemFrankaConfig) -> None:
        super().__init__(config)
        self.config = config
        self.spec = action_space_for(config.task)
        self.pipeline = ActionPipeline(self.spec)
        self.frames = FrameMap(config.base_position, config.ee_to_tcp_translation, config.ee_to_tcp_yaw)
        self.cameras = make_cameras_from_configs(config.cameras)
        self.safety = SafetyLog()
        self.last_command: EECommand | None = None
        self.last_observation: dict[str, Any] | None = None
        self._franky = None
        self._arm = None
        self._gripper = None
        self._gripper_closed: bool | None = None
        self._gripper_future = None
        self._previous_width: tuple[float, float] | None = None  # (time, width)
        self._consecutive_recoveries = 0

    # ------------------------------------------------------------------ features
    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        return {**dict.fromkeys(PROPRIOCEPTION_NAMES, float), **camera_features(self.config.cameras)}

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self.spec.names, float)

    @property
    def is_connected(self) -> bool:
        return self._arm is not None

    @property
    def is_calibrated(self) -> bool:
        return True  # the arm's kinematics are factory-calibrated

    def calibrate(self) -> None:
        """Nothing to calibrate on the arm (the joint encoders are absolute)."""

    @property
    def safety_violations(self) -> int:
        return self.safety.safety_violations

    @property
    def in_reflex(self) -> bool:
        """Whether the robot is stopped by a reflex right now (it needs `recover_from_errors`)."""
        self._require_arm()
        return self._arm.state.robot_mode == self._franky.RobotMode.Reflex

    def set_dynamics(self, relative_dynamics_factor: float) -> None:
        """Change the planner's speed scaling at run time (e.g. slower scripted resets)."""
        self._require_arm()
        if not 0.0 < relative_dynamics_factor <= 1.0:
            raise ValueError(f"relative_dynamics_factor must be in (0, 1], got {relative_dynamics_factor}")
        self._arm.relative_dynamics_factor = relative_dynamics_factor

    # ------------------------------------------------------------------ connection
    def connect(self, calibrate: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        franky = self._franky = _import_franky()
        ip = self.config.robot_ip
        reason = probe_tcp(ip, FCI_PORT, self.config.connect_timeout_s)
        if reason is not None:
            raise ConnectionError(
                f"Franka at {ip} is unreachable on the FCI port {FCI_PORT} ({reason}). Check that the "
                "control box is on and its Ethernet cable is plugged into this PC, that this PC has an "
                f"address in the robot's subnet, that --robot.robot_ip={ip} is the FCI address, and that "
                "FCI is activated in Desk (joints unlocked)."
            )
        realtime = (
            franky.RealtimeConfig.Enforce
            if self.config.realtime == "enforce"
            else franky.RealtimeConfig.Ignore
        )
        try:
            self._arm = franky.Robot(ip, realtime_config=realtime)
        except franky.RealtimeException as error:
            raise RuntimeError(
                f"libfranka refuses to run without a real-time kernel ({error}). On the robot PC boot a "
                "PREEMPT_RT kernel (docs/hardware.md); --robot.realtime=ignore is for simulators only."
            ) from error
        except franky.IncompatibleVersionException as error:
            raise ConnectionError(
                f"the installed franky/libfranka speaks another robot-server version than the robot at {ip} "
                f"({error}). PyPI's franky-control is built for FR3 (server 10); a Panda/FER (server 5) "
                "needs franky's libfranka-0.9 build (docs/hardware.md, 'Panda vs FR3')."
            ) from error
        except franky.NetworkException as error:
            raise ConnectionError(
                f"Franka at {ip} accepted TCP but the FCI handshake failed ({error})"
            ) from error
        try:
            self.configure()
            if self.config.gripper:
                try:
                    self._gripper = franky.Gripper(ip)
                except Exception as error:
                    raise ConnectionError(
                        f"Franka Hand at {ip} did not answer ({error}); check that the hand is mounted, "
                        "initialised in Desk, or set --robot.gripper=false"
                    ) from error
            connect_cameras(self.cameras, self.config.cameras)
            if self.config.home_on_connect:
                self.home()
            else:
                self._reset_pipeline()
        except BaseException:
            self._release()
            raise
        live.register(self)
        logger.info("%s connected to %s", self, ip)

    def configure(self) -> None:
        """Clear old errors and set explicit reflex thresholds and dynamics (called by connect)."""
        # No local reference to the driver object anywhere in this class: a traceback that keeps a
        # frame alive must not keep the FCI connection open after disconnect().
        self._require_arm()
        cfg = self.config
        self._arm.recover_from_errors()
        torque, force = list(cfg.collision_torque_thresholds), list(cfg.collision_force_thresholds)
        self._arm.set_collision_behavior(torque, torque, force, force)
        self._arm.relative_dynamics_factor = cfg.relative_dynamics_factor

    def home(self) -> None:
        """Move (blocking) to the home posture, set the task's fixed gripper state, reset the filter."""
        self._require_arm()
        franky = self._franky
        self._stop_motion()  # a streamed Cartesian target may still be running
        home = list(self.config.home_joint_positions)
        while True:  # retried after each counted recovery, within the budget (_fault raises beyond it)
            try:
                self._arm.move(franky.JointWaypointMotion([franky.JointWaypoint(home)]))  # single-use
                break
            except (franky.ControlException, franky.CommandException) as error:
                self._fault("reflex", error)
        self._consecutive_recoveries = 0
        if self._gripper is not None and not self.spec.has_gripper:
            self._command_gripper(self.spec.gripper_fixed_closure > 0.5, wait=True)
        elif self._gripper is not None:
            self._command_gripper(False, wait=True)  # episodes start with the gripper open
        self._reset_pipeline()

    def disconnect(self) -> None:
        """Stop motion first, always; then release the gripper, cameras and the connection."""
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        self._release()
        logger.info("%s disconnected", self)

    # ------------------------------------------------------------------ control step
    def proprioception(self) -> dict[str, float]:
        """The 23 proprioceptive values alone (no camera read), e.g. after a camera fault."""
        self._require_arm()
        return self._proprioception()

    def get_observation(self) -> dict[str, Any]:
        self._require_arm()
        obs = self._proprioception()
        try:
            obs |= read_frames(self.cameras, self.config.cameras, self.config.camera_timeout_ms)
        except CameraStalledError as error:
            self._stop_motion()
            self.safety.record("camera", str(error), recovered=False)
            raise
        self.last_observation = obs
        return obs

    def send_action(self, action: dict[str, Any]) -> dict[str, float]:
        """Send one normalised action; returns the normalised command actually sent (after clip,
        step limit and EMA)."""
        self._require_arm()
        vector = self.spec.vector_from(action, self.name)  # bad keys or values raise before anything moves
        franky = self._franky
        faults_before = self.safety.safety_violations
        try:
            self._arm.poll_motion()  # surfaces a reflex of the previous asynchronous motion
        except (franky.ControlException, franky.CommandException) as error:
            self._fault("reflex", error)
        position, yaw = self._measured_tcp()
        command = self.pipeline.step(vector, position, yaw)
        target = self.frames.ee_base_target(
            command.position, tcp_rotation(command.yaw, self.spec.roll, self.spec.pitch)
        )
        motion = franky.CartesianMotion(
            franky.Affine(target[:3, 3], xyzw_from_matrix(target[:3, :3])), franky.ReferenceType.Absolute
        )
        try:
            self._arm.move(motion, asynchronous=True)
        except (franky.ControlException, franky.CommandException) as error:
            self._fault("reflex", error)
        if self.spec.has_gripper and self._gripper is not None:
            self._command_gripper(command.gripper > 0.5)
        if self.safety.safety_violations == faults_before:
            self._consecutive_recoveries = 0
        self.last_command = command
        return dict(zip(self.spec.names, normalise_command(command, self.spec).tolist(), strict=True))

    def wait_until_still(self, timeout_s: float = 5.0) -> bool:
        """Block until the last streamed target is reached (False on timeout); faults are counted."""
        self._require_arm()
        franky = self._franky
        try:
            return bool(self._arm.join_motion(timeout_s))
        except (franky.ControlException, franky.CommandException) as error:
            self._fault("reflex", error)
            return False

    # ------------------------------------------------------------------ internals
    def _require_arm(self) -> None:
        if self._arm is None:
            raise DeviceNotConnectedError(f"{self} is not connected; call connect() first")

    def _measured_tcp(self) -> tuple[np.ndarray, float]:
        tcp = self.frames.tcp_world(self._arm.state.O_T_EE.matrix)
        return tcp[:3, 3].copy(), yaw_of_tcp(tcp[:3, :3])

    def _proprioception(self) -> dict[str, float]:
        state = self._arm.state
        tcp = self.frames.tcp_world(state.O_T_EE.matrix)
        width, rate = self._gripper_width_and_rate()
        values = np.concatenate(
            (state.q, [width], state.dq, [rate], tcp[:3, 3], quat_wxyz(tcp[:3, :3]))
        ).astype(np.float32)
        return dict(zip(PROPRIOCEPTION_NAMES, values.tolist(), strict=True))

    def _gripper_width_and_rate(self) -> tuple[float, float]:
        if self._gripper is None:
            return 0.0, 0.0
        now, width = time.monotonic(), float(self._gripper.width)
        rate = 0.0
        if self._previous_width is not None and now > self._previous_width[0]:
            rate = (width - self._previous_width[1]) / (now - self._previous_width[0])
        self._previous_width = (now, width)
        return width, rate

    def _command_gripper(self, close: bool, wait: bool = False) -> None:
        """Grasp (any width, `gripper_force`) or open; only when the wanted state changes."""
        if close == self._gripper_closed:
            return
        cfg = self.config
        try:
            if self._gripper_future is not None and not self._gripper_future.wait(0.0):
                self._gripper.stop()  # a new command replaces the running one
            if close:
                future = self._gripper.grasp_async(0.0, cfg.gripper_speed, cfg.gripper_force, 0.08, 0.08)
            else:
                future = self._gripper.move_async(cfg.gripper_open_width, cfg.gripper_speed)
            if wait:
                future.wait(5.0)
        except self._franky.GripperException as error:
            self.safety.record("gripper", str(error), recovered=False)
            raise
        self._gripper_future, self._gripper_closed = future, close

    def _fault(self, kind: str, error: Exception) -> None:
        """Count a fault and recover automatically, within the budget; else SafetyStopError."""
        detail = str(error).splitlines()[0]
        self._consecutive_recoveries += 1
        budget = self.config.max_consecutive_recoveries
        if self._consecutive_recoveries > budget:
            self.safety.record(kind, detail, recovered=False)
            self._stop_motion()
            raise SafetyStopError(
                f"Franka fault ({detail}) after {budget} automatic recoveries in a row; the robot is stopped "
                "and needs a person: check for collisions or an unreachable target, then reconnect"
            ) from error
        recovered = bool(self._arm.recover_from_errors())
        self.safety.record(kind, detail, recovered=recovered)
        if not recovered:
            raise SafetyStopError(
                f"Franka fault ({detail}) and automatic error recovery was refused; check the robot's "
                "status light and Desk (user stop pressed? joints locked?)"
            ) from error
        self._wait_for_rest()
        self._reset_pipeline()

    def _wait_for_rest(self, timeout_s: float = 2.0, max_joint_speed: float = 0.01) -> None:
        """After a reflex the arm brakes; a new motion may only start from rest (else: new reflex)."""
        deadline = time.monotonic() + timeout_s
        while np.abs(np.asarray(self._arm.state.dq)).max() > max_joint_speed:
            if time.monotonic() > deadline:
                logger.warning("Franka still moving %.1f s after a recovery", timeout_s)
                return
            time.sleep(0.01)

    def _reset_pipeline(self) -> None:
        position, yaw = self._measured_tcp()
        self.pipeline.reset(position, yaw)

    def _stop_motion(self) -> None:
        """Decelerate the running Cartesian motion to rest (blocking); fall back to libfranka's stop."""
        if self._arm is None:
            return
        try:
            self._arm.move(self._franky.CartesianStopMotion())
        except Exception as error:  # in reflex, or a joint motion is running: stop it outright
            logger.info("Cartesian stop not possible (%s); stopping the Franka's motion outright", error)
            try:
                self._arm.stop()
            except Exception as stop_error:
                logger.warning("while stopping the Franka: %s", stop_error)
        try:
            self._arm.join_motion(2.0)
        except Exception as error:  # "preempted" by the stop itself; a reflex is already counted
            logger.info("after stopping the Franka: %s", error)

    def _release(self) -> None:
        live.unregister(self)
        self._stop_motion()
        errors: list[str] = []
        if self._gripper_future is not None:
            try:
                self._gripper_future.wait(2.0)
            except Exception as error:
                errors.append(f"gripper: {error}")
        for name, camera in self.cameras.items():
            if camera.is_connected:
                try:
                    camera.disconnect()
                except Exception as error:
                    errors.append(f"camera {name}: {error}")
        self._arm = self._gripper = self._gripper_future = None
        self._gripper_closed, self._previous_width = None, None
        if errors:
            logger.warning("%s released with errors: %s", self, "; ".join(errors))


__all__ = ["PROPRIOCEPTION_NAMES", "ModemFranka"]
