import dataclasses

import draccus
import pytest
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature

from lerobot_modem.policy import METHOD_PRESETS, ModemV2Config
from lerobot_modem.policy.configuration_modem_v2 import PLANNER_DTYPES, PRESET_FLAGS
from tests.policy.conftest import features, tiny_config

# docs/algorithm.md's method table, written out independently of the code's preset table.
TABLE = {
    "modem_v1": ("gaussian", False, 2, (1.0, 0.0, 0.0), True),
    "centering": ("policy", False, 2, (1.0, 0.0, 0.0), True),
    "schedule": ("policy", True, 2, (1.0, 0.0, 0.0), True),
    "ensemble": ("policy", False, 6, (0.0, 1.0, -10.0), True),
    "modem_v2": ("policy", True, 6, (0.0, 1.0, -10.0), True),
    "bc": ("policy", False, 2, (1.0, 0.0, 0.0), False),
}


@pytest.mark.parametrize("method", sorted(TABLE))
def test_presets_match_the_algorithm_table(method):
    cfg = ModemV2Config(method=method)
    sampling, agency, k, weights, planner = TABLE[method]
    assert cfg.sampling == sampling
    assert cfg.agency_transfer is agency
    assert cfg.ensemble_size == k
    assert (cfg.value_min_weight, cfg.value_mean_weight, cfg.value_std_weight) == weights
    assert cfg.use_planner is planner


def test_presets_differ_only_in_the_table_flags():
    base = dataclasses.asdict(ModemV2Config(method="modem_v2"))
    for method in METHOD_PRESETS:
        other = dataclasses.asdict(ModemV2Config(method=method))
        differing = {k for k in base if base[k] != other[k]}
        assert differing <= set(PRESET_FLAGS) | {"method"}, (method, differing)


def test_torque_penalty_preset_is_modem_v1_plus_penalty():
    v1, tp = ModemV2Config(method="modem_v1"), ModemV2Config(method="modem_v1_torque_penalty")
    diff = {k for k, v in v1.preset_flags().items() if tp.preset_flags()[k] != v}
    assert diff == {"torque_penalty"} and tp.torque_penalty > 0


def test_explicit_flag_overrides_the_preset():
    cfg = ModemV2Config(method="modem_v1", ensemble_size=3)
    assert cfg.ensemble_size == 3 and cfg.sampling == "gaussian"


def test_paper_defaults():
    cfg = ModemV2Config()
    assert (cfg.num_samples, cfg.num_elites, cfg.horizon, cfg.latent_dim, cfg.mlp_dim) == (
        510,
        64,
        5,
        50,
        512,
    )
    assert (cfg.discount, cfg.rho, cfg.temperature, cfg.target_tau, cfg.target_update_every) == (
        0.95,
        0.5,
        0.5,
        0.01,
        2,
    )
    assert (cfg.consistency_coef, cfg.reward_coef, cfg.value_coef, cfg.optimizer_lr) == (2.0, 0.5, 0.1, 3e-4)
    assert cfg.num_learned == 5 and cfg.num_samples // cfg.num_learned == 102
    v1 = ModemV2Config(method="modem_v1")
    assert (v1.num_prior_samples, v1.num_policy_samples) == (484, 26)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(method="nope"), "method"),
        (dict(num_samples=511), "num_samples"),
        (dict(num_elites=0), "num_elites"),
        (dict(planner_dtype="float16"), "planner_dtype"),
        (dict(planner_rescore=-1), "planner_rescore"),
        (dict(training_objective="rl"), "training_objective"),
        (dict(ensemble_size=1), "ensemble_size"),
        (dict(eval_agency_alpha=1.5), "eval_agency_alpha"),
        (dict(horizon_start=9), "horizon_start"),
        (dict(reward_input="next_obs"), "reward_input"),
    ],
)
def test_bad_values_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ModemV2Config(**kwargs)


def test_planner_dtype_defaults_to_auto_and_accepts_each_dtype():
    assert ModemV2Config().planner_dtype == "auto"
    for dtype in PLANNER_DTYPES:
        assert ModemV2Config(planner_dtype=dtype).planner_dtype == dtype
    with pytest.raises(ValueError, match="auto"):  # the error lists the allowed values
        ModemV2Config(planner_dtype="bf16")


def test_delta_indices_follow_objective_and_frame_stack():
    cfg = ModemV2Config(frame_stack=2, horizon=5)
    assert cfg.observation_delta_indices == [-1, 0] and cfg.action_delta_indices == [0]
    assert cfg.reward_delta_indices is None
    cfg.training_objective = "world_model"
    assert cfg.observation_delta_indices == [-1, 0, 1, 2, 3, 4, 5]
    assert cfg.action_delta_indices == cfg.reward_delta_indices == [0, 1, 2, 3, 4]


def test_config_roundtrip_through_draccus(tmp_path):
    cfg = tiny_config(method="modem_v1", cameras=["left"])
    cfg._save_pretrained(tmp_path)
    loaded = PreTrainedConfig.from_pretrained(tmp_path)
    assert isinstance(loaded, ModemV2Config)
    assert draccus.encode(loaded) == draccus.encode(cfg)


# --- feature validation: clear errors naming what is missing -------------------------------


def test_missing_state_is_an_error():
    cfg = tiny_config()
    del cfg.input_features["observation.state"]
    with pytest.raises(ValueError, match="observation.state"):
        cfg.validate_features()


def test_no_camera_is_the_state_mode():
    cfg = tiny_config(features=dict(cameras=()))
    cfg.validate_features()
    assert cfg.camera_names == [] and not cfg.uses_images
    with pytest.raises(ValueError, match="no camera input"):
        _ = cfg.image_size


def test_cameras_requested_without_images_is_an_error():
    cfg = tiny_config(features=dict(cameras=()), cameras=["left"])
    with pytest.raises(ValueError, match="cameras: \\['left'\\] requested, but the dataset/env has no image"):
        cfg.validate_features()


def test_unknown_selected_camera_is_an_error():
    cfg = tiny_config(cameras=["top"])
    with pytest.raises(ValueError, match="cameras: 'top'"):
        cfg.validate_features()


def test_mismatched_image_sizes_are_an_error():
    cfg = tiny_config()
    cfg.input_features["observation.images.right"] = PolicyFeature(FeatureType.VISUAL, (3, 48, 48))
    with pytest.raises(ValueError, match="same height and width"):
        cfg.validate_features()


def test_depth_is_fused_with_its_camera():
    cfg = tiny_config(features=dict(depth=True))
    cfg.validate_features()
    assert cfg.camera_names == ["left", "right"]
    assert cfg.camera_keys("left") == ["observation.images.left", "observation.images.left_depth"]
    inputs, _ = features(depth=True)
    inputs["observation.images.left_depth"] = PolicyFeature(FeatureType.VISUAL, (3, 32, 32))
    cfg.input_features = inputs
    with pytest.raises(ValueError, match="left_depth.*1 channels"):
        cfg.validate_features()
