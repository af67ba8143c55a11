"""Helpers for the modem_franka tests against franka-sim: normalised targets, TCP readout, 12.5 Hz loop."""

from __future__ import annotations

import math
import time

import numpy as np

from lerobot_modem.control import action_space_for, normalise_target, wrap_angle
from lerobot_modem.robots import ModemFranka

SPEC = action_space_for("bin_pick")
PERIOD = 0.08  # 12.5 Hz

# franka-sim checks the FCI limits on finite differences of the commanded signal in real time; on
# a loaded 2-core machine a late cycle now and then reads as a jerk spike just above the limit and
# trips a reflex. The robot counts and recovers those like any fault, so a test of normal operation
# allows this many recovered faults; a systematic fault (every step) exhausts the recovery budget
# and raises SafetyStopError, which fails the test.
JITTER_FAULTS = 2


def normalised(position, yaw: float, gripper: float = -1.0) -> dict[str, float]:
    """The named action of an EE target through the package's own mapping (`gripper` normalised,
    -1 open / +1 closed). A target outside the workspace is clipped here, as the robot would."""
    action = normalise_target(SPEC, np.asarray(position), yaw, gripper=(gripper + 1.0) / 2.0)
    return dict(zip(SPEC.names, action.tolist(), strict=True))


def tcp(obs: dict) -> tuple[np.ndarray, np.ndarray]:
    position = np.array([obs["tcp.x"], obs["tcp.y"], obs["tcp.z"]])
    quat = np.array([obs["tcp.qw"], obs["tcp.qx"], obs["tcp.qy"], obs["tcp.qz"]])
    return position, quat


def yaw_of(quat_wxyz: np.ndarray) -> float:
    w, x, y, z = quat_wxyz  # hand pointing down: R = Rz(yaw - pi/4) Rx(pi)
    r00, r10 = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z)
    return wrap_angle(math.atan2(r10, r00) + math.pi / 4)


def run_at_12hz(robot: ModemFranka, actions) -> list[dict]:
    """One observation + one action per 80 ms tick, as lerobot-record and the online loop do."""
    observations, next_tick = [], time.perf_counter()
    for action in actions:
        observations.append(robot.get_observation())
        robot.send_action(action)
        next_tick += PERIOD
        time.sleep(max(0.0, next_tick - time.perf_counter()))
    return observations


def stream_until_still(robot: ModemFranka, actions: list) -> None:
    """Stream `actions` at 12.5 Hz and wait until the arm is at rest. A jitter fault (above) that
    aborts the motion is recovered by the robot and leaves it short of the target: stream again,
    at most JITTER_FAULTS times (the tests' fixtures check the faults are that few, all recovered)."""
    for _ in range(JITTER_FAULTS + 1):
        run_at_12hz(robot, actions)
        if robot.wait_until_still():
            return
    raise AssertionError(
        f"the arm did not come to rest after {JITTER_FAULTS + 1} tries: {robot.safety.faults}"
    )


def run_without_jitter_faults(robot: ModemFranka, actions: list) -> tuple[np.ndarray, list[dict]]:
    """Stream `actions` at 12.5 Hz from where the arm is and return its start TCP position and the
    observations. A jitter fault (above) aborts the motion mid-stream, and a trajectory the arm did
    not follow tests nothing: bring the arm back to where the stream started and stream again, at
    most JITTER_FAULTS times. Back to the start, not just to rest: the arm brakes wherever the
    fault caught it, and a stream of targets around the start run from there is offset by that
    (seen: a sine of +-4 cm read as +5.2 / -0.9 cm from a stop 2 cm off)."""
    start, quat = tcp(robot.get_observation())
    back = [normalised(start, yaw_of(quat), gripper=actions[0]["gripper"])] * 40  # EMA 0.25: > 99.99 %
    for _ in range(JITTER_FAULTS + 1):
        before = robot.safety_violations
        observations = run_at_12hz(robot, actions)
        if robot.safety_violations == before:
            return start, observations
        stream_until_still(robot, back)
    raise AssertionError(f"every stream of {JITTER_FAULTS + 1} faulted: {robot.safety.faults}")


def assert_back_filled(
    infos: list[dict], reward: float, solved: bool, heights: tuple[np.ndarray, float], still_low: int
) -> None:
    """A post-episode check's result on the last step: its verdict, and rewards that are 0 up to
    the last step the TCP was low and 1 on every step after it (`heights`: the TCP heights above
    the table seen at each step and the low-height threshold). The arm is commanded to stay low
    for the first `still_low` steps and then to lift; when it clears the threshold depends on how
    fast franka-sim runs on the machine, so the lift step is read from the heights, not assumed."""
    assert all("episode_rewards" not in i for i in infos[:-1])
    rewards = infos[-1]["episode_rewards"]
    assert infos[-1]["is_success"] is solved and reward == rewards[-1], (infos[-1]["is_success"], rewards)
    h, low = heights
    assert (h[:still_low] < low).all() and h[-1] >= low, ("the arm did not stay low, then lift", h.tolist())
    last_low = int(np.flatnonzero(h < low)[-1])
    expected = np.arange(len(rewards)) > last_low if solved else np.zeros(len(rewards), dtype=bool)
    assert rewards.tolist() == expected.astype(np.float32).tolist(), (rewards.tolist(), h.tolist())
