import numpy as np
import pytest

from lerobot_modem.control.franka_limits import JOINT_POSITION_LOWER, JOINT_POSITION_UPPER
from lerobot_modem.envs.mjcf import load_model, robot_xml


@pytest.mark.parametrize("scene", ["planar_push.xml", "incline_push.xml", "bin_pick.xml"])
def test_scenes_compile_with_franka_limits_and_no_shadows(scene):
    model = load_model(scene)
    joints = [model.joint(f"joint{i}").id for i in range(1, 8)]
    np.testing.assert_allclose(model.jnt_range[joints, 0], JOINT_POSITION_LOWER)
    np.testing.assert_allclose(model.jnt_range[joints, 1], JOINT_POSITION_UPPER)
    assert model.vis.quality.shadowsize == 0 and model.vis.quality.offsamples == 0
    assert model.opt.timestep == 0.002
    assert {model.camera(i).name for i in range(model.ncam)} == {"left", "right", "top", "wrist"}
    # primitive geoms only: nothing to load, nothing slow to render
    assert model.nmesh == 0


@pytest.mark.parametrize("task", ["planar_push", "incline_push", "bin_pick"])
def test_robot_at_home_touches_nothing(task):
    import gymnasium as gym

    import lerobot_modem.envs  # noqa: F401

    env = gym.make(f"lerobot_modem/{task}-v0", obs_type="state", disable_env_checker=True).unwrapped
    env.reset(seed=0)
    data = env.data
    robot = env.monitor.robot_geom
    touching = [tuple(g) for g in data.contact.geom[: data.ncon] if robot[g[0]] or robot[g[1]]]
    assert touching == []
    env.close()


def test_unknown_end_effector():
    with pytest.raises(ValueError, match="end_effector"):
        robot_xml("suction_cup")


@pytest.mark.parametrize("task", ["planar_push", "bin_pick", "in_hand_reorient"])
def test_observed_tcp_quaternion_is_continuous_over_the_yaw_range(task):
    import mujoco
    import numpy as np

    from lerobot_modem.control import action_space_for
    from lerobot_modem.envs.ik import canonical_quat, hand_down_quat

    spec = action_space_for(task)
    reference = hand_down_quat(0.5 * sum(spec.yaw_range))
    previous = None
    for yaw in np.linspace(*spec.yaw_range, 200):
        # what the env does: MuJoCo's quaternion of the TCP rotation, then the canonical sign
        mat, quat = np.zeros(9), np.zeros(4)
        mujoco.mju_quat2Mat(mat, hand_down_quat(yaw))
        mujoco.mju_mat2Quat(quat, mat)
        quat = canonical_quat(quat, reference)
        if previous is not None:
            assert np.dot(quat, previous) > 0.99  # no sign flip between neighbouring yaws
        previous = quat
