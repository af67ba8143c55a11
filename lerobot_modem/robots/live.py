"""Connected robots of this process, by id, for teleoperators that script against the robot.

LeRobot's record loop hands a teleoperator no observation; a scripted expert on the real robot
must read the robot's latest measurements itself. Robots add themselves here on connect and
leave on disconnect; `live_robot(id)` finds one (lerobot-record connects the teleoperator first,
so look the robot up at the first `get_action`, not in `connect`).
"""

from __future__ import annotations

from lerobot.robots.robot import Robot

_LIVE: dict[str | None, Robot] = {}


def register(robot: Robot) -> None:
    _LIVE[robot.id] = robot


def unregister(robot: Robot) -> None:
    if _LIVE.get(robot.id) is robot:
        del _LIVE[robot.id]


def live_robot(robot_id: str | None = None) -> Robot:
    """The connected robot with that id, or the only connected one when `robot_id` is None."""
    if robot_id is not None:
        if robot_id not in _LIVE:
            raise LookupError(
                f"no connected modem robot with id {robot_id!r} in this process (connected: {sorted(map(str, _LIVE))})"
            )
        return _LIVE[robot_id]
    if len(_LIVE) != 1:
        raise LookupError(
            f"expected exactly one connected modem robot in this process, found {len(_LIVE)}; "
            "connect the robot first, or set the teleoperator's robot_id"
        )
    return next(iter(_LIVE.values()))
