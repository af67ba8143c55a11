"""Safety-violation monitor (docs/tasks.md#safety-violations; the official code has none,
docs/official_code.md#no-safety-monitor).

Evaluated at every physics substep, counted once per control step:
- joint torque: the torque the position controller *demands*, kp*(target - q) - kv*qd plus the
  gravity-compensation torque, computed from the model's own actuator gains *before* the actuator
  force clamp. The clamped `qfrc_actuator` saturates exactly at the limit and can never exceed it,
  which is why the official sim could not count torque violations.
- contact: total normal force between robot geoms and everything else (table, bin, object, ...).
- joint velocity: |qd| above the Franka datasheet limits (a separate counter).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from lerobot_modem.control.franka_limits import (
    CONTACT_FORCE_LIMIT,
    JOINT_TORQUE_LIMITS,
    JOINT_VELOCITY_LIMITS,
)


@dataclass
class StepSafety:
    """What the monitor saw during one control step (all substeps)."""

    torque_violation: bool
    contact_violation: bool
    velocity_violation: bool
    peak_demanded_torque: np.ndarray  # (7,) max |demanded torque| per joint over substeps, N m
    max_torque_excess: float  # N m above the limit, max over joints and substeps; 0 if none
    max_contact_force: float  # N, max over substeps of the summed robot-world normal force
    max_velocity_ratio: float  # max |qd| / limit over joints and substeps

    @classmethod
    def none(cls) -> StepSafety:
        """An all-clear record (e.g. for the info returned by reset)."""
        return cls(False, False, False, np.zeros(7), 0.0, 0.0, 0.0)

    @property
    def violation(self) -> bool:
        """The paper's safety violation: torque limit or contact force exceeded."""
        return self.torque_violation or self.contact_violation

    @property
    def any_fault(self) -> bool:
        """What would stop a real Franka (its reflexes also trip on velocity limits)."""
        return self.violation or self.velocity_violation


@dataclass
class EpisodeSafety:
    violations: int = 0
    torque_violations: int = 0
    contact_violations: int = 0
    velocity_violations: int = 0
    peak_demanded_torque: np.ndarray = field(default_factory=lambda: np.zeros(7))
    max_contact_force: float = 0.0


class SafetyMonitor:
    """Checks one robot in one MuJoCo model against the Franka limits.

    Args:
        model: the MuJoCo model.
        arm_actuators: names of the 7 arm position actuators (general + affine bias).
        robot_root_body: the robot's base body; it and its descendants are "robot geoms".
        torque_limits / velocity_limits / contact_force_limit: thresholds (Franka by default).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        arm_actuators: tuple[str, ...],
        robot_root_body: str = "link0",
        torque_limits: np.ndarray = JOINT_TORQUE_LIMITS,
        velocity_limits: np.ndarray = JOINT_VELOCITY_LIMITS,
        contact_force_limit: float = CONTACT_FORCE_LIMIT,
    ) -> None:
        self.model = model
        act_ids = np.array([model.actuator(name).id for name in arm_actuators])
        joint_ids = model.actuator_trnid[act_ids, 0]
        self.act_ids = act_ids
        self.qpos_ids = model.jnt_qposadr[joint_ids]
        self.dof_ids = model.jnt_dofadr[joint_ids]
        # Contiguous index sets become slices: views instead of copies, at 40 calls per step.
        self._ctrl_index = _as_slice(act_ids)
        self._qpos_index = _as_slice(self.qpos_ids)
        self._dof_index = _as_slice(self.dof_ids)
        # Read the servo law back from the model, so monitor and actuators cannot disagree.
        self.kp = model.actuator_gainprm[act_ids, 0].copy()
        self.kv = -model.actuator_biasprm[act_ids, 2].copy()
        if not np.allclose(model.actuator_biasprm[act_ids, 1], -self.kp):
            raise ValueError("arm actuators must be position servos: biasprm[1] must equal -gainprm[0]")
        self.torque_limits = np.asarray(torque_limits, dtype=np.float64)
        self.velocity_limits = np.asarray(velocity_limits, dtype=np.float64)
        self.contact_force_limit = float(contact_force_limit)
        root = model.body(robot_root_body).id
        in_robot = np.zeros(model.nbody, dtype=bool)
        for body in range(model.nbody):
            b = body
            while b != 0 and b != root:
                b = model.body_parentid[b]
            in_robot[body] = b == root
        self.robot_geom = in_robot[model.geom_bodyid]
        self._force6 = np.zeros(6)
        self.episode = EpisodeSafety()
        self.begin_step()

    def reset(self) -> None:
        self.episode = EpisodeSafety()
        self.begin_step()

    def begin_step(self) -> None:
        # Per-joint peaks over the substeps; the max over substeps of (|x| - limit) is the max
        # over joints of (peak - limit), so exceedances are computed once, in end_step.
        self._peak_torque = np.zeros(len(self.act_ids))
        self._peak_velocity = np.zeros(len(self.act_ids))
        self._contact = 0.0

    def demanded_torque(self, data: mujoco.MjData) -> np.ndarray:
        """kp*(ctrl - q) - kv*qd + gravity compensation, i.e. the torque before the force clamp."""
        q, qd = data.qpos[self._qpos_index], data.qvel[self._dof_index]
        servo = self.kp * (data.ctrl[self._ctrl_index] - q) - self.kv * qd
        return servo + data.qfrc_gravcomp[self._dof_index]

    def check_before_actuation(self, data: mujoco.MjData) -> None:
        """Call after mj_step1 and after setting ctrl, before mj_step2 (state and ctrl of the substep)."""
        np.maximum(self._peak_torque, np.abs(self.demanded_torque(data)), out=self._peak_torque)

    def check_after_actuation(self, data: mujoco.MjData) -> None:
        """Call after mj_step2: contact forces of the substep and the resulting joint velocity."""
        np.maximum(self._peak_velocity, np.abs(data.qvel[self._dof_index]), out=self._peak_velocity)
        ncon = data.ncon
        if ncon == 0:
            return
        geoms = data.contact.geom[:ncon]
        robot = self.robot_geom[geoms]
        robot_world = np.flatnonzero(robot[:, 0] != robot[:, 1])
        total = 0.0
        for i in robot_world:
            mujoco.mj_contactForce(self.model, data, int(i), self._force6)
            total += abs(self._force6[0])
        self._contact = max(self._contact, total)

    def end_step(self) -> StepSafety:
        torque_excess = float(np.max(self._peak_torque - self.torque_limits))
        velocity_ratio = float(np.max(self._peak_velocity / self.velocity_limits))
        step = StepSafety(
            torque_violation=torque_excess > 0.0,
            contact_violation=self._contact > self.contact_force_limit,
            velocity_violation=velocity_ratio > 1.0,
            peak_demanded_torque=self._peak_torque.copy(),
            max_torque_excess=max(torque_excess, 0.0),
            max_contact_force=self._contact,
            max_velocity_ratio=velocity_ratio,
        )
        ep = self.episode
        ep.violations += int(step.violation)
        ep.torque_violations += int(step.torque_violation)
        ep.contact_violations += int(step.contact_violation)
        ep.velocity_violations += int(step.velocity_violation)
        np.maximum(ep.peak_demanded_torque, step.peak_demanded_torque, out=ep.peak_demanded_torque)
        ep.max_contact_force = max(ep.max_contact_force, step.max_contact_force)
        self.begin_step()
        return step


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    index = np.asarray(index)
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def safety_info(step: StepSafety, episode: EpisodeSafety) -> dict[str, object]:
    """Flat `info` entries (flat keys survive gymnasium's vector-env info merging and recorders)."""
    return {
        "safety_violation": step.violation,
        "safety_torque_violation": step.torque_violation,
        "safety_contact_violation": step.contact_violation,
        "safety_velocity_violation": step.velocity_violation,
        "safety_max_torque_excess": step.max_torque_excess,
        "safety_peak_demanded_torque": step.peak_demanded_torque.astype(np.float32),
        "safety_max_contact_force": step.max_contact_force,
        "safety_max_velocity_ratio": step.max_velocity_ratio,
        "safety_episode_violations": episode.violations,
        "safety_episode_torque_violations": episode.torque_violations,
        "safety_episode_contact_violations": episode.contact_violations,
        "safety_episode_velocity_violations": episode.velocity_violations,
    }
