"""LeRobot's single-camera convention: one image under `observation.image` (OBS_IMAGE), as many of
LeRobot's datasets and env wrappers have it. MoDem-V2 calls that camera `image`."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_modem.datasets import observation_images
from lerobot_modem.policy import ModemV2Policy
from tests.policy.conftest import tiny_config, training_batch

SIZE = 32


def single_camera_features(depth: bool = False, extra: dict | None = None):
    inputs = {
        "observation.image": PolicyFeature(FeatureType.VISUAL, (3, SIZE, SIZE)),
        "observation.state": PolicyFeature(FeatureType.STATE, (7,)),
    }
    if depth:
        inputs["observation.image_depth"] = PolicyFeature(FeatureType.VISUAL, (1, SIZE, SIZE))
    inputs.update(extra or {})
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (4,))}


def config(depth: bool = False, **kw):
    inputs, outputs = single_camera_features(depth)
    cfg = tiny_config(**kw)
    cfg.input_features, cfg.output_features = inputs, outputs
    cfg.validate_features()
    return cfg


def test_observation_image_is_the_camera_named_image():
    cfg = config()
    assert cfg.camera_names == ["image"] and cfg.camera_keys("image") == ["observation.image"]
    assert cfg.used_image_keys == ["observation.image"] and cfg.image_size == (SIZE, SIZE)


def test_its_depth_image_pairs_with_it():
    cfg = config(depth=True)
    assert cfg.camera_names == ["image"]
    assert cfg.camera_keys("image") == ["observation.image", "observation.image_depth"]


@pytest.mark.parametrize("name", ["image", "observation.image"])
def test_cameras_may_name_it_either_way(name):
    assert config(cameras=[name]).camera_names == ["image"]


def test_a_missing_camera_is_named_with_what_there_is():
    inputs, outputs = single_camera_features()
    cfg = tiny_config(cameras=["left"])
    cfg.input_features, cfg.output_features = inputs, outputs
    with pytest.raises(ValueError, match=r"cameras: 'left' is not an image feature .*available: \['image'\]"):
        cfg.validate_features()


def test_the_policy_trains_and_acts_on_it():
    torch.manual_seed(0)
    policy = ModemV2Policy(config())
    policy.train()
    loss, _ = policy.forward(training_batch(policy.config))
    loss.backward()
    assert torch.isfinite(loss)
    policy.eval()
    obs = {"observation.image": torch.rand(1, 3, SIZE, SIZE), "observation.state": torch.randn(1, 7)}
    assert policy.select_action(obs).shape == (1, 4)


class SingleCameraPlanarPush(gym.Wrapper):
    """The planar push as a LeRobot single-camera env: `pixels` is one HWC array."""

    def __init__(self, env):
        super().__init__(env)
        (self.camera,) = env.observation_space["pixels"].spaces
        spaces = dict(env.observation_space.spaces)
        spaces["pixels"] = env.observation_space["pixels"][self.camera]
        self.observation_space = gym.spaces.Dict(spaces)

    def _obs(self, obs):
        return {**obs, "pixels": obs["pixels"][self.camera]}

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        return self._obs(obs), info

    def step(self, action):
        obs, *rest = self.env.step(action)
        return (self._obs(obs), *rest)


def test_an_env_that_emits_it_is_evaluated_and_recorded():
    """LeRobot's preprocess_observation turns an array `pixels` into `observation.image`: the
    engine's evaluation (what lerobot-eval runs) and its episode recording accept it."""
    from lerobot_modem.envs import ModemPlanarPushEnvConfig
    from lerobot_modem.online.engine import evaluate
    from lerobot_modem.policy import make_modem_v2_pre_post_processors

    env_cfg = ModemPlanarPushEnvConfig(image_size=SIZE, episode_length=5)
    env = SingleCameraPlanarPush(gym.make(env_cfg.gym_id, **env_cfg.gym_kwargs))
    obs, _ = env.reset(seed=0)
    assert isinstance(obs["pixels"], np.ndarray)
    inputs, outputs = single_camera_features()
    inputs["observation.state"] = PolicyFeature(FeatureType.STATE, obs["agent_pos"].shape)
    outputs["action"] = PolicyFeature(FeatureType.ACTION, env.action_space.shape)
    cfg = tiny_config(input_features=inputs, output_features=outputs)
    torch.manual_seed(0)
    policy = ModemV2Policy(cfg)
    pre, post = make_modem_v2_pre_post_processors(cfg, dataset_stats=None)
    result = evaluate(env, policy, pre, post, episodes=1, seed=0)
    assert result["success_rate"] in (0.0, 1.0)
    frames = observation_images(obs, cfg.used_image_keys)
    assert list(frames) == ["observation.image"] and frames["observation.image"].shape == (SIZE, SIZE, 3)
    with pytest.raises(ValueError, match="the env gives one camera image"):
        observation_images(obs, ["observation.images.left", "observation.images.right"])


def test_the_environment_state_alone_is_a_state_input():
    """LeRobot's privileged `observation.environment_state` without proprioception: the state mode."""
    inputs = {"observation.environment_state": PolicyFeature(FeatureType.ENV, (5,))}
    cfg = tiny_config(input_features=inputs, output_features=single_camera_features()[1])
    cfg.validate_features()
    assert cfg.state_keys == ["observation.environment_state"] and cfg.camera_names == []
    torch.manual_seed(0)
    policy = ModemV2Policy(cfg)
    loss, _ = policy.forward(training_batch(cfg))
    assert torch.isfinite(loss)
    policy.eval()
    assert policy.select_action({"observation.environment_state": torch.randn(1, 5)}).shape == (1, 4)


def test_no_state_vector_is_an_error_naming_both_keys():
    inputs = {"observation.image": PolicyFeature(FeatureType.VISUAL, (3, SIZE, SIZE))}
    cfg = tiny_config(input_features=inputs, output_features=single_camera_features()[1])
    with pytest.raises(
        ValueError, match="needs a state vector, 'observation.state' .*'observation.environment_state'"
    ):
        cfg.validate_features()
