import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lerobot_modem.envs  # noqa: F401  (registers the gym ids)
from lerobot_modem.control.depth import DEPTH_RANGE_M, uint8_to_depth
from lerobot_modem.envs.experts import PlanarPushExpert, run_expert_episode
from lerobot_modem.envs.planar_push import GOAL, PlanarPushEnv


@pytest.fixture(scope="module")
def state_env():
    env = PlanarPushEnv(obs_type="state")
    yield env
    env.close()


@pytest.mark.filterwarnings("ignore:.*Box observation space.*")
@pytest.mark.parametrize("kwargs", [{}, {"obs_type": "state"}, {"obs_type": "pixels_state", "depth": True}])
def test_gymnasium_env_checker(kwargs):
    env = gym.make("lerobot_modem/planar_push-v0", disable_env_checker=True, **kwargs)
    check_env(env.unwrapped)
    env.close()


def test_registered_id_and_time_limit():
    env = gym.make("lerobot_modem/planar_push-v0", obs_type="state")
    env.reset(seed=0)
    assert env.spec.max_episode_steps == 50
    hold = env.unwrapped.normalise(env.unwrapped.ee_position, 0.78)
    for t in range(50):
        _, _, terminated, truncated, _ = env.step(hold)
        assert not terminated
        assert truncated == (t == 49)
    env.close()


def test_pixel_observation_keys_shapes_and_depth():
    env = PlanarPushEnv(cameras=("right", "top", "wrist"), image_size=96, depth=True)
    obs, info = env.reset(seed=1)
    assert set(obs) == {"agent_pos", "pixels", "depth"}
    assert obs["agent_pos"].shape == (23,) and obs["agent_pos"].dtype == np.float32
    for cam in ("right", "top", "wrist"):
        img = obs["pixels"][cam]
        assert img.shape == (96, 96, 3) and img.dtype == np.uint8 and img.std() > 1.0
        depth = obs["depth"][cam]
        assert depth.shape == (96, 96, 1) and np.isfinite(depth).all()
    # the right camera is about 1 m from the table: metric depth, not a z-buffer in [0, 1]
    assert 0.5 < float(np.median(obs["depth"]["right"])) < 3.0
    # the uint8 copy LeRobot carries decodes back to the same metres (1 cm steps)
    encoded = obs["pixels"]["right_depth"]
    assert encoded.shape == (96, 96, 1) and encoded.dtype == np.uint8
    near = obs["depth"]["right"] < DEPTH_RANGE_M
    np.testing.assert_allclose(uint8_to_depth(encoded)[near], obs["depth"]["right"][near], atol=0.006)
    assert info["is_success"] is False
    assert env.render().shape == (224, 224, 3)
    env.close()


def test_state_observation_has_object_and_goal(state_env):
    obs, _ = state_env.reset(seed=3)
    assert "pixels" not in obs
    env_state = obs["environment_state"]
    assert env_state.shape == (10,)
    np.testing.assert_allclose(env_state[7:], GOAL, atol=1e-6)
    # official reset distribution: x in [0.44, 0.52], y in [0.25, 0.31]
    assert 0.43 < env_state[0] < 0.53 and 0.24 < env_state[1] < 0.32


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"cameras": ("front",)}, "cameras"),
        ({"cameras": ()}, "cameras"),
        ({"image_size": 0}, "image_size"),
        ({"image_size": 64.0}, "image_size"),
        ({"obs_type": "rgb"}, "obs_type"),
        ({"torque_penalty": -1.0}, "torque_penalty"),
        ({"joint_step_limits": (0.1,) * 6}, "joint_step_limits"),
    ],
)
def test_bad_configuration_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PlanarPushEnv(**kwargs)


@pytest.mark.parametrize(
    ("action", "match"),
    [(np.zeros(4), r"shape \(5,\)"), (np.zeros(6), r"shape \(5,\)"), (np.array([0, np.nan, 0, 1, 0]), "y")],
)
def test_bad_action_never_reaches_the_simulator(state_env, action, match):
    state_env.reset(seed=0)
    qpos, time = state_env.data.qpos.copy(), state_env.data.time
    with pytest.raises(ValueError, match=match):
        state_env.step(action)
    assert state_env.data.time == time
    np.testing.assert_array_equal(state_env.data.qpos, qpos)


def test_reset_is_deterministic_given_seed(state_env):
    a, _ = state_env.reset(seed=7)
    b, _ = state_env.reset(seed=7)
    c, _ = state_env.reset(seed=8)
    np.testing.assert_array_equal(a["environment_state"], b["environment_state"])
    assert not np.array_equal(a["environment_state"], c["environment_state"])


def test_expert_solves_seeded_sample_with_sparse_reward(state_env):
    expert = PlanarPushExpert()
    results = [run_expert_episode(state_env, expert, seed) for seed in range(8)]
    assert sum(r["success"] for r in results) >= 7
    # a gentle expert episode never violates the safety limits
    assert all(r["violations"] == 0 for r in results)


def test_reward_is_plus_one_per_solved_step_and_torque_penalty_lowers_it():
    rewards = {}
    for penalty in (0.0, 0.01):
        env = PlanarPushEnv(obs_type="state", torque_penalty=penalty)
        expert = PlanarPushExpert()
        expert.reset(0)
        env.reset(seed=0)
        total, solved_steps = 0.0, 0
        for _ in range(50):
            _, reward, _, _, info = env.step(expert.act(env))
            total += reward
            solved_steps += int(info["is_success"])
            if penalty == 0.0:
                assert reward == float(info["is_success"])
        rewards[penalty] = (total, solved_steps)
    assert rewards[0.0][1] > 0 and rewards[0.0][0] == rewards[0.0][1]
    assert rewards[0.01][0] < rewards[0.01][1]


def test_expert_is_deterministic_given_seed(state_env):
    def rollout():
        expert = PlanarPushExpert()
        expert.reset(5)
        state_env.reset(seed=5)
        actions = []
        for _ in range(10):
            actions.append(expert.act(state_env))
            state_env.step(actions[-1])
        return np.stack(actions), state_env.data.qpos.copy()

    (actions_a, qpos_a), (actions_b, qpos_b) = rollout(), rollout()
    np.testing.assert_array_equal(actions_a, actions_b)
    np.testing.assert_array_equal(qpos_a, qpos_b)


def test_reset_and_step_info_share_one_schema(state_env):
    _, reset_info = state_env.reset(seed=0)
    _, _, _, _, step_info = state_env.step(state_env.normalise(state_env.ee_position, 0.78))
    assert set(reset_info) == set(step_info)


def test_render_fps_is_the_control_rate_and_rational_for_video_writers():
    import json

    from lerobot_modem.envs.base import CONTROL_HZ

    assert CONTROL_HZ == 12.5 and (CONTROL_HZ.numerator, CONTROL_HZ.denominator) == (25, 2)
    assert PlanarPushEnv.metadata["render_fps"] is CONTROL_HZ
    assert json.loads(json.dumps({"fps": CONTROL_HZ})) == {"fps": 12.5}
