"""One task registry: the sim envs, modem_sim, the robot env and the engine read the same facts."""

import inspect

import gymnasium as gym
import pytest

from lerobot_modem.envs import gym_id
from lerobot_modem.envs.base import CONTROL_HZ, PHYSICS_TIMESTEP, SUBSTEPS
from lerobot_modem.online.config import ControlConfig
from lerobot_modem.robots.gym_env import RobotTaskEnv
from lerobot_modem.tasks import CONTROL_PERIOD_S, TASKS, task


@pytest.mark.parametrize("key", sorted(TASKS))
def test_the_sim_env_and_modem_sim_take_the_registrys_facts(key):
    from lerobot_modem.robots.sim.config_modem_sim import ModemSimConfig
    from lerobot_modem.robots.sim.modem_sim import ModemSim

    spec = task(key)
    env_class = gym.spec(gym_id(key)).entry_point
    assert (
        env_class == spec.env_entry_point and gym.spec(gym_id(key)).max_episode_steps == spec.episode_length
    )
    module, _, name = env_class.partition(":")
    cls = getattr(__import__(module, fromlist=[name]), name)
    assert (cls.episode_length, cls.default_cameras, cls.task_description) == (
        spec.episode_length,
        spec.cameras,
        spec.description,
    )
    assert cls.action_spec is spec.action_space
    assert ModemSim(ModemSimConfig(task=key)).camera_names == spec.cameras


def test_one_control_rate_everywhere():
    assert float(CONTROL_HZ) == 12.5 and pytest.approx(CONTROL_PERIOD_S) == PHYSICS_TIMESTEP * SUBSTEPS
    default = inspect.signature(RobotTaskEnv.__init__).parameters["control_period_s"].default
    assert default == CONTROL_PERIOD_S and ControlConfig().fps == 12.5


def test_an_unknown_task_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown task 'pick_up'.*bin_pick.*planar_push"):
        task("pick_up")
