"""The D'Manus hand as a LeRobot `Robot` on one `DynamixelMotorsBus` (docs/hardware.md).

Positions travel as raw encoder counts (`normalize=False`) and are converted here to radians from
the calibration pose: LeRobot's half-turn homing puts that pose at count 2047, so
`rad = (count - 2047) * 2 pi / 4096`. Every target is clipped to the in-hand task's joint ranges,
to `max_relative_target` around the measured position and to the calibrated motor range before it
is written. Calibration is stored in LeRobot's format (`MotorCalibration` per joint, JSON under
`calibration_dir/<id>.json`), made by `lerobot-calibrate --robot.type=modem_dmanus`.
"""

from __future__ import annotations

import logging
import math
import os
from functools import cached_property
from typing import Any

import numpy as np
from lerobot.motors import Motor, MotorCalibration, MotorNormMode
from lerobot.motors.dynamixel import DynamixelMotorsBus, OperatingMode
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_modem.control import action_space_for
from lerobot_modem.robots.dmanus.config_modem_dmanus import DMANUS_MOTOR_IDS, ModemDManusConfig

logger = logging.getLogger(__name__)

COUNTS_PER_TURN = 4096
CALIBRATION_POSE_COUNT = 2047  # LeRobot's half-turn homing: Present_Position at the calibration pose
VELOCITY_UNIT_RAD_S = 0.229 * 2.0 * math.pi / 60.0  # X-series Present_Velocity unit: 0.229 rev/min
# A single corrupted or late status packet must not stop the hand; a motor that stays silent
# through the retries is reported lost (by name, after pinging every motor).
READ_RETRIES = 2


def counts_to_rad(counts: np.ndarray) -> np.ndarray:
    return (np.asarray(counts, dtype=np.float64) - CALIBRATION_POSE_COUNT) * (2.0 * math.pi / COUNTS_PER_TURN)


def rad_to_counts(rad: np.ndarray) -> np.ndarray:
    return np.round(CALIBRATION_POSE_COUNT + np.asarray(rad) * (COUNTS_PER_TURN / (2.0 * math.pi))).astype(
        int
    )


class ModemDManus(Robot):
    """10-DoF D'Manus; observation `<joint>.pos` (rad) and `<joint>.vel` (rad/s), action `<joint>.pos`."""

    config_class = ModemDManusConfig
    name = "modem_dmanus"

    def __init__(self, config: ModemDManusConfig) -> None:
        super().__init__(config)  # loads <calibration_dir>/<id>.json when present
        self.config = config
        spec = action_space_for("in_hand_reorient")
        self.joints: tuple[str, ...] = spec.hand_joint_names
        if set(self.joints) != set(DMANUS_MOTOR_IDS):
            raise RuntimeError(
                f"in-hand joints {self.joints} do not match the D'Manus motors {list(DMANUS_MOTOR_IDS)}"
            )
        self.joint_low = np.asarray(spec.hand_joint_low, dtype=np.float64)
        self.joint_high = np.asarray(spec.hand_joint_high, dtype=np.float64)
        self.bus = DynamixelMotorsBus(
            port=config.port,
            motors={
                j: Motor(DMANUS_MOTOR_IDS[j], config.motor_model, MotorNormMode.DEGREES) for j in self.joints
            },
            calibration=self.calibration,
        )
        self.cameras: dict = {}  # lerobot-record expects the attribute

    # ------------------------------------------------------------------ features
    @cached_property
    def observation_features(self) -> dict[str, type]:
        return {**{f"{j}.pos": float for j in self.joints}, **{f"{j}.vel": float for j in self.joints}}

    @cached_property
    def action_features(self) -> dict[str, type]:
        return {f"{j}.pos": float for j in self.joints}

    @property
    def is_connected(self) -> bool:
        return self.bus.is_connected

    @property
    def is_calibrated(self) -> bool:
        return bool(self.calibration) and self.bus.is_calibrated

    # ------------------------------------------------------------------ connection
    def connect(self, calibrate: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        port = self.config.port
        if not os.path.exists(port):
            raise ConnectionError(
                f"D'Manus: no serial port {port}. Is the U2D2 plugged in and powered? "
                "List ports with `lerobot-find-port` (or ls /dev/ttyUSB*) and pass --robot.port=..."
            )
        error = None
        for _ in range(1 + READ_RETRIES):  # the handshake pings each motor once: allow a lost reply
            try:
                self.bus.connect()
                error = None
                break
            except (ConnectionError, RuntimeError) as failure:
                error = failure
                if self.bus.is_connected:
                    self.bus.port_handler.closePort()
        if error is not None:
            raise ConnectionError(
                f"D'Manus on {port}: {error}\nCheck the hand's 12 V supply, the daisy-chain cables, and "
                f"the motor IDs {DMANUS_MOTOR_IDS} (set them with `lerobot-setup-motors`)."
            ) from error
        try:
            if not self.is_calibrated:
                if self.calibration:
                    logger.info(
                        "writing the calibration of %s from %s to the motors", self, self.calibration_fpath
                    )
                    self._write_calibration(self.calibration)
                elif calibrate:
                    self.calibrate()
                else:  # lerobot-calibrate connects this way, then calls calibrate()
                    logger.warning("%s has no calibration at %s yet", self, self.calibration_fpath)
            self.configure()
        except BaseException:
            self.bus.disconnect(disable_torque=True)
            raise

    def calibrate(self) -> None:
        """Interactive: zero at the calibration pose, then record every joint's range of motion."""
        bus = self.bus
        bus.disable_torque()
        for joint in self.joints:
            bus.write("Operating_Mode", joint, OperatingMode.POSITION.value)
        input(f"Put {self} in its calibration pose (fingers straight, spreads centred) and press ENTER...")
        homing_offsets = bus.set_half_turn_homings()
        print("Move every joint through its whole range of motion; press ENTER when done.")
        mins, maxes = bus.record_ranges_of_motion(list(self.joints))
        calibration = {
            joint: MotorCalibration(
                id=DMANUS_MOTOR_IDS[joint],
                drive_mode=int(joint in self.config.inverted_joints),
                homing_offset=int(homing_offsets[joint]),
                range_min=int(mins[joint]),
                range_max=int(maxes[joint]),
            )
            for joint in self.joints
        }
        self._write_calibration(calibration)
        self.calibration = calibration
        self._save_calibration()
        logger.info("calibration saved to %s", self.calibration_fpath)

    def setup_motors(self) -> None:
        """`lerobot-setup-motors`: give each servo its D'Manus ID and the bus baud rate, one by one."""
        for joint in reversed(self.joints):
            input(
                f"Connect the U2D2 to the '{joint}' motor only (ID {DMANUS_MOTOR_IDS[joint]}) and press ENTER."
            )
            self.bus.setup_motor(joint)
            print(f"'{joint}' motor id set to {self.bus.motors[joint].id}")

    def configure(self) -> None:
        """Return delay 0, position mode (the motors then enforce their position limits too)."""
        with self.bus.torque_disabled():
            self.bus.configure_motors()
            for joint in self.joints:
                self.bus.write("Operating_Mode", joint, OperatingMode.POSITION.value)

    def disconnect(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected")
        try:
            self.bus.disconnect(disable_torque=self.config.disable_torque_on_disconnect)
        except ConnectionError as error:  # a lost motor cannot take "torque off"; still close the port
            lost = self._lost_motors_error(error)
            self.bus.port_handler.closePort()
            raise lost from error

    # ------------------------------------------------------------------ control step
    def get_observation(self) -> dict[str, float]:
        self._require_connected()
        self._require_calibrated()
        try:
            counts = self.bus.sync_read("Present_Position", normalize=False, num_retry=READ_RETRIES)
            velocity = self.bus.sync_read("Present_Velocity", normalize=False, num_retry=READ_RETRIES)
        except ConnectionError as error:
            raise self._lost_motors_error(error) from error
        position = counts_to_rad([counts[j] for j in self.joints])
        speed = np.array([velocity[j] for j in self.joints], dtype=np.float64) * VELOCITY_UNIT_RAD_S
        return {
            **{f"{j}.pos": float(v) for j, v in zip(self.joints, position, strict=True)},
            **{f"{j}.vel": float(v) for j, v in zip(self.joints, speed, strict=True)},
        }

    def send_action(self, action: dict[str, Any]) -> dict[str, float]:
        """Write joint targets (rad), clipped to the joint ranges, the per-step cap and the calibrated
        motor range; returns the targets actually written (rad)."""
        self._require_connected()
        self._require_calibrated()
        target = self._targets(action)
        target = np.clip(target, self.joint_low, self.joint_high)
        try:
            if self.config.max_relative_target is not None:
                present = self.bus.sync_read("Present_Position", normalize=False, num_retry=READ_RETRIES)
                now = counts_to_rad([present[j] for j in self.joints])
                cap = self.config.max_relative_target
                target = np.clip(target, now - cap, now + cap)
            counts = rad_to_counts(target)
            low = np.array([self.calibration[j].range_min for j in self.joints])
            high = np.array([self.calibration[j].range_max for j in self.joints])
            counts = np.clip(counts, low, high)
            self.bus.sync_write(
                "Goal_Position",
                {j: int(c) for j, c in zip(self.joints, counts, strict=True)},
                normalize=False,
            )
        except ConnectionError as error:
            raise self._lost_motors_error(error) from error
        sent = counts_to_rad(counts)
        return {f"{j}.pos": float(v) for j, v in zip(self.joints, sent, strict=True)}

    # ------------------------------------------------------------------ internals
    def _require_connected(self) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected; call connect() first")

    def _require_calibrated(self) -> None:
        if not self.calibration:
            raise RuntimeError(
                f"{self} is not calibrated (no {self.calibration_fpath}); run "
                f"`lerobot-calibrate --robot.type=modem_dmanus --robot.port={self.config.port} --robot.id={self.id}`"
            )

    def _targets(self, action: dict[str, Any]) -> np.ndarray:
        keys = [f"{j}.pos" for j in self.joints]
        missing = [k for k in keys if k not in action]
        unknown = [k for k in action if k not in keys]
        if missing or unknown:
            raise ValueError(
                f"D'Manus action must have exactly the keys {keys}; missing {missing}, unknown {unknown}"
            )
        target = np.array([float(action[k]) for k in keys])
        bad = [k for k, v in zip(keys, target, strict=True) if not math.isfinite(v)]
        if bad:
            raise ValueError(f"D'Manus action has non-finite targets for {bad}")
        return target

    def _write_calibration(self, calibration: dict[str, MotorCalibration]) -> None:
        with self.bus.torque_disabled():
            for joint, cal in calibration.items():
                self.bus.write("Drive_Mode", joint, cal.drive_mode)
            self.bus.write_calibration(calibration)

    def _lost_motors_error(self, error: Exception) -> ConnectionError:
        lost = [j for j in self.joints if self.bus.ping(j) is None]
        if not lost:
            return ConnectionError(f"D'Manus on {self.config.port}: bus communication failed ({error})")
        names = ", ".join(f"{j} (ID {DMANUS_MOTOR_IDS[j]})" for j in lost)
        return ConnectionError(
            f"D'Manus motor(s) {names} stopped answering on {self.config.port}: check their power and "
            f"daisy-chain cable, then reconnect ({error})"
        )
