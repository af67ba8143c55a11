import numpy as np
import pytest
from lerobot.envs.configs import EnvConfig
from lerobot.envs.factory import make_env
from lerobot.envs.utils import env_to_policy_features, preprocess_observation

import lerobot_modem.envs  # noqa: F401  (registers env types and gym ids)


def test_env_type_registered_with_lerobot_features():
    cfg = EnvConfig.get_choice_class("modem_planar_push")()
    assert cfg.type == "modem_planar_push"
    assert cfg.gym_id == "lerobot_modem/planar_push-v0"
    assert cfg.features_map["pixels/right"] == "observation.images.right"
    assert cfg.features_map["agent_pos"] == "observation.state"
    policy_features = env_to_policy_features(cfg)
    assert policy_features["observation.images.right"].shape == (3, 64, 64)
    assert policy_features["observation.state"].shape == (23,)
    assert policy_features["action"].shape == (5,)


def test_make_env_runs_through_lerobot_preprocessing():
    cfg = EnvConfig.get_choice_class("modem_planar_push")(image_size=32, cameras=["right", "top"])
    vec = make_env(cfg, n_envs=2)["modem_planar_push"][0]
    obs, _ = vec.reset(seed=0)
    batch = preprocess_observation(obs)
    assert batch["observation.images.top"].shape == (2, 3, 32, 32)
    assert batch["observation.state"].shape == (2, 23)
    _, _, _, _, info = vec.step(np.zeros((2, 5), dtype=np.float32))
    assert "is_success" in info
    assert vec.call("_max_episode_steps") == (50, 50)
    assert all(isinstance(t, str) and t for t in vec.call("task_description"))
    vec.close()


def test_state_mode_features():
    cfg = EnvConfig.get_choice_class("modem_planar_push")(obs_type="state")
    assert not any(k.startswith("pixels") for k in cfg.features)
    assert cfg.features_map["environment_state"] == "observation.environment_state"
    assert cfg.features["environment_state"].shape == (10,)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"cameras": ["front"]}, "cameras"),
        ({"image_size": 0}, "image_size"),
        ({"obs_type": "rgbd"}, "obs_type"),
        ({"task": "bin_pick-v0"}, "task"),
        ({"episode_length": -5}, "episode_length"),
    ],
)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        EnvConfig.get_choice_class("modem_planar_push")(**kwargs)


@pytest.mark.parametrize(
    ("env_type", "gym_id", "action_dim", "images"),
    [
        ("modem_incline_push", "lerobot_modem/incline_push-v0", 3, ["observation.images.top"]),
        (
            "modem_bin_pick",
            "lerobot_modem/bin_pick-v0",
            6,
            ["observation.images.left", "observation.images.right"],
        ),
    ],
)
def test_other_task_types(env_type, gym_id, action_dim, images):
    cfg = EnvConfig.get_choice_class(env_type)()
    assert cfg.gym_id == gym_id
    features = env_to_policy_features(cfg)
    assert features["action"].shape == (action_dim,)
    assert sorted(k for k in features if k.startswith("observation.images")) == images


def test_depth_reaches_the_policy_key_the_modem_policy_fuses():
    cfg = EnvConfig.get_choice_class("modem_bin_pick")(image_size=32, depth=True)
    assert env_to_policy_features(cfg)["observation.images.left_depth"].shape == (1, 32, 32)
    vec = make_env(cfg, n_envs=1)["modem_bin_pick"][0]
    obs, _ = vec.reset(seed=0)
    batch = preprocess_observation(obs)
    depth = batch["observation.images.left_depth"]
    assert depth.shape == (1, 1, 32, 32) and 0.0 < float(depth.mean()) < 1.0
    vec.close()


@pytest.mark.slow
def test_async_vector_env_workers_have_what_lerobot_needs():
    # lerobot-eval uses AsyncVectorEnv (forkserver) for batch_size > 1; a missing attribute or an
    # unpicklable env would kill the workers
    cfg = EnvConfig.get_choice_class("modem_planar_push")(image_size=32)
    vec = make_env(cfg, n_envs=2, use_async_envs=True)["modem_planar_push"][0]
    try:
        obs, _ = vec.reset(seed=0)
        assert obs["pixels"]["right"].shape == (2, 32, 32, 3)
        assert vec.get_attr("task") == ("planar_push", "planar_push")
        _, _, _, _, info = vec.step(np.zeros((2, 5), dtype=np.float32))
        assert info["safety_episode_violations"].shape == (2,)
    finally:
        vec.close()
