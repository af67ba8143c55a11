"""Robot-side procedures around an episode (docs/hardware.md): scripted moves and the bin-pick check.

`move_to` streams the same normalised actions a policy would send, so every scripted motion goes
through the robot's safety layer (workspace clip, step limit, EMA, fault counting) at the control
rate. `bin_pick_drop_check` is the paper's post-episode success test for bin pick: with the block
(perhaps) in the closed gripper above the bin, image the drop zone with the arm out of view, open
the gripper over the drop point, move away again, image again; a block that was really held
changes the drop window (ImageDifferenceDetector). `in_hand_upright_check` is in-hand's: open the
hand and move it away, then count the near pixels of the top camera's depth over the bin
(UprightDepthDetector).
"""

from __future__ import annotations

import time

import numpy as np

from lerobot_modem.control import EECommand, normalise_command
from lerobot_modem.control.depth import uint8_to_depth
from lerobot_modem.rewards import ImageDifferenceDetector, UprightDepthDetector
from lerobot_modem.robots.franka.geometry import yaw_of_quat_wxyz
from lerobot_modem.tasks import CONTROL_PERIOD_S


def tcp_of(observation: dict) -> tuple[np.ndarray, float]:
    position = np.array([observation["tcp.x"], observation["tcp.y"], observation["tcp.z"]])
    quat = np.array([observation[k] for k in ("tcp.qw", "tcp.qx", "tcp.qy", "tcp.qz")])
    return position, yaw_of_quat_wxyz(quat)


def move_to(
    robot,
    position,
    yaw: float | None = None,
    gripper: float | None = None,
    tolerance_m: float = 0.005,
    timeout_s: float = 10.0,
) -> dict:
    """Stream the normalised target for (position, yaw, gripper) at the control rate until the TCP
    is within `tolerance_m` (then wait until still); returns the last observation.

    Raises TimeoutError naming the target and the remaining distance if it is not reached.
    """
    spec = robot.spec
    observation = robot.get_observation()
    _, measured_yaw = tcp_of(observation)
    command = EECommand(
        position=np.asarray(position, dtype=np.float64),
        yaw=measured_yaw if yaw is None else float(yaw),
        gripper=(spec.gripper_fixed_closure if gripper is None else float(gripper)),
        hand=np.zeros(len(spec.hand_joint_names)),
    )
    action = dict(zip(spec.names, normalise_command(command, spec).astype(float).tolist(), strict=True))
    deadline, tick = time.monotonic() + timeout_s, time.perf_counter()
    while True:
        robot.send_action(action)
        tick += CONTROL_PERIOD_S
        time.sleep(max(0.0, tick - time.perf_counter()))
        observation = robot.get_observation()
        distance = float(np.linalg.norm(tcp_of(observation)[0] - robot.last_command.position))
        if distance < tolerance_m and np.allclose(
            robot.last_command.position, command.position, atol=tolerance_m
        ):
            break
        if time.monotonic() > deadline:
            raise TimeoutError(
                f"move_to {np.round(command.position, 3).tolist()} not reached within {timeout_s} s "
                f"({distance * 100:.1f} cm to go); is it inside the task's workspace?"
            )
    robot.wait_until_still()
    return robot.get_observation()


def bin_pick_drop_check(
    robot,
    camera: str,
    mask: np.ndarray,
    drop_position,
    away_position,
    detector: ImageDifferenceDetector | None = None,
) -> bool:
    """The official bin-pick success test (see the module docstring); the gripper ends open."""
    detector = detector or ImageDifferenceDetector()
    if camera not in robot.cameras:
        raise ValueError(f"camera must be one of the robot's cameras {sorted(robot.cameras)}, got {camera!r}")
    before = move_to(robot, away_position, gripper=1.0)[camera]
    move_to(robot, drop_position, gripper=1.0)
    move_to(robot, drop_position, gripper=0.0)  # release over the drop point
    time.sleep(0.5)  # let the block land
    after = move_to(robot, away_position, gripper=0.0)[camera]
    return detector(before, after, mask)


def in_hand_upright_check(
    robot, camera: str, mask: np.ndarray, away_position, detector: UprightDepthDetector
) -> bool:
    """The in-hand success test (see the module docstring): `move_to` opens the hand (every hand
    joint to 0 rad) and takes it to `away_position`; then `<camera>_depth` decides."""
    key = f"{camera}_depth"
    if key not in robot.observation_features:
        raise ValueError(
            f"camera {camera!r} must deliver depth (use_depth=true) for the upright test; the robot has "
            f"{sorted(k for k, v in robot.observation_features.items() if isinstance(v, tuple))}"
        )
    observation = move_to(robot, away_position)
    return detector(uint8_to_depth(observation[key]), mask)
