"""Damped-least-squares IK for the Panda TCP (our own; no extra dependency).

Solved on a private MjData so the simulation state is never touched. Seeded with the previous
joint target, the solution moves continuously from step to step; a posture term in the Jacobian
null space keeps the redundant 7th DoF near the task's home posture instead of drifting.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from lerobot_modem.control.franka_limits import HAND_MOUNT_YAW


def hand_down_quat(yaw: float, roll: float = math.pi, pitch: float = 0.0) -> np.ndarray:
    """TCP quaternion (w, x, y, z) for a flange yaw: R = Rz(yaw + mount) Ry(pitch) Rx(roll).

    roll = pi points the hand down; `mount` is the hand's -45 deg mounting on the flange.
    """
    quat = np.zeros(4)
    mat = (_rot_z(yaw + HAND_MOUNT_YAW) @ _rot_y(pitch) @ _rot_x(roll)).reshape(-1)
    mujoco.mju_mat2Quat(quat, mat)
    return quat


def canonical_quat(quat: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """q or -q (the same rotation), whichever lies on the reference's side.

    With the hand pointing down the quaternion's w is ~0, so MuJoCo's own sign choice flips
    between q and -q as the yaw changes: a jump in the observation for the same pose. Choosing the
    side of a reference pose in the middle of the task's yaw range makes it continuous over that
    range.
    """
    return -quat if float(np.dot(quat, reference)) < 0.0 else quat


def yaw_of_hand(xmat: np.ndarray) -> float:
    """Flange yaw from the TCP rotation (valid while the hand points roughly down), in [-pi, pi)."""
    xmat = np.asarray(xmat).reshape(3, 3)
    yaw = math.atan2(xmat[1, 0], xmat[0, 0]) - HAND_MOUNT_YAW
    return (yaw + math.pi) % (2 * math.pi) - math.pi


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


class DampedLeastSquaresIK:
    """Position + orientation IK of one site over a set of hinge joints.

    Args:
        model: the MuJoCo model.
        site: name of the controlled site (the TCP).
        joint_names: the joints the IK may move (the 7 arm joints).
        rest_posture: posture the null-space term pulls towards (rad).
        damping: lambda of the damped pseudo-inverse; larger is steadier near singularities.
        posture_gain: weight of the null-space posture pull per iteration.
        max_iterations: iteration cap per solve.
        tolerance: stop when the position error (m) and rotation error (rad) are both below it.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        joint_names: tuple[str, ...],
        rest_posture: np.ndarray,
        damping: float = 0.05,
        posture_gain: float = 0.2,
        max_iterations: int = 30,
        tolerance: float = 1e-4,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_id = model.site(site).id
        joint_ids = [model.joint(name).id for name in joint_names]
        self.qpos_ids = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self.dof_ids = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self.lower = model.jnt_range[joint_ids, 0].copy()
        self.upper = model.jnt_range[joint_ids, 1].copy()
        self.rest_posture = np.asarray(rest_posture, dtype=np.float64).copy()
        self.damping = damping
        self.posture_gain = posture_gain
        self.max_iterations = max_iterations
        self.tolerance = tolerance
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._quat = np.zeros(4)
        self._quat_conj = np.zeros(4)
        self._quat_err = np.zeros(4)
        self._rot_err = np.zeros(3)
        self.last_iterations = 0
        self.last_error = (0.0, 0.0)

    def solve(self, seed: np.ndarray, target_pos: np.ndarray, target_quat: np.ndarray) -> np.ndarray:
        """Joint positions (len(joint_names),) that put the site at the target pose.

        Returns the best iterate if the tolerance is not reached (e.g. an unreachable target):
        the per-step joint clip and the workspace box keep that safe.
        """
        model, data = self.model, self.data
        q = np.clip(np.asarray(seed, dtype=np.float64), self.lower, self.upper)
        eye6 = np.eye(6) * self.damping**2
        n = len(q)
        for iteration in range(self.max_iterations):
            data.qpos[self.qpos_ids] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            pos_err = target_pos - data.site_xpos[self.site_id]
            mujoco.mju_mat2Quat(self._quat, data.site_xmat[self.site_id])
            mujoco.mju_negQuat(self._quat_conj, self._quat)
            mujoco.mju_mulQuat(self._quat_err, target_quat, self._quat_conj)
            if self._quat_err[0] < 0.0:  # same rotation, shorter way round
                self._quat_err *= -1.0
            mujoco.mju_quat2Vel(self._rot_err, self._quat_err, 1.0)  # world-frame rotation vector
            pos_norm, rot_norm = float(np.linalg.norm(pos_err)), float(np.linalg.norm(self._rot_err))
            self.last_iterations, self.last_error = iteration, (pos_norm, rot_norm)
            if pos_norm < self.tolerance and rot_norm < self.tolerance:
                break
            mujoco.mj_jacSite(model, data, self._jacp, self._jacr, self.site_id)
            jac = np.vstack((self._jacp[:, self.dof_ids], self._jacr[:, self.dof_ids]))
            err = np.concatenate((pos_err, self._rot_err))
            jac_pinv = jac.T @ np.linalg.inv(jac @ jac.T + eye6)
            dq = jac_pinv @ err
            # Exact null-space projector (undamped pinv), so the posture pull cannot leak into the
            # task error the way the damped one does.
            null = np.eye(n) - np.linalg.pinv(jac, rcond=1e-4) @ jac
            dq += null @ (self.posture_gain * (self.rest_posture - q))
            # Small steps keep the linearisation valid far from the target.
            scale = np.max(np.abs(dq)) / 0.2
            if scale > 1.0:
                dq /= scale
            q = np.clip(q + dq, self.lower, self.upper)
        return q
