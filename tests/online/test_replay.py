import numpy as np
import pytest

from lerobot_modem.online.replay import Episode, EpisodeReplay, discounted_returns

H, F = 3, 2


def episode(length: int, offset: float, success: bool = False) -> Episode:
    t = np.arange(length, dtype=np.float32) + offset
    return Episode(
        images={
            "observation.images.cam": np.full((length, 4, 4, 3), 0, np.uint8)
            + (t[:, None, None, None] % 250).astype(np.uint8)
        },
        state=np.stack([t, t], 1),
        action=np.stack([t, -t], 1),
        reward=(t % 2).astype(np.float32),
        success=success,
    )


def make(directory=None, capacity=100) -> EpisodeReplay:
    r = EpisodeReplay({"observation.images.cam": (4, 4, 3)}, 2, 2, capacity, H, F, directory=directory)
    r.add_episode(episode(10, 0))
    r.add_episode(episode(8, 100, success=True))
    r.add_episode(episode(12, 200))
    return r


def test_windows_never_cross_an_episode_boundary():
    r = make()
    arrays, starts, _ = r.sample(2000, np.random.default_rng(0))
    episode_of = r.episode_start[arrays["obs_rows"]]
    assert (episode_of == episode_of[:, :1]).all()
    # actions of a window belong to the start's episode and stay in it
    assert (np.floor(arrays["action"][:, :, 0] / 100) == np.floor(arrays["action"][:, :1, 0] / 100)).all()
    assert arrays["action"].shape == (2000, H, 2) and arrays["state"].shape == (2000, F - 1 + H + 1, 2)
    # the last H rows of every episode are never window starts
    assert not np.isin(starts, [7, 8, 9, 15, 16, 17, 27, 28, 29]).any()
    assert set(np.unique(starts)) == set(range(0, 7)) | set(range(10, 15)) | set(range(18, 27))


def test_windows_carry_their_episodes_success():
    r = make()
    arrays, starts, _ = r.sample(500, np.random.default_rng(0))
    assert arrays["success"].dtype == np.bool_ and arrays["success"].shape == (500,)
    assert np.array_equal(arrays["success"], (starts >= 10) & (starts < 18))  # the second episode


def test_windows_carry_each_steps_discounted_return_to_its_episode_end():
    r = make()
    rewards = (np.arange(8, dtype=np.float32) + 100) % 2  # the second episode's
    expected = [sum(0.95**k * rewards[t + k] for k in range(8 - t)) for t in range(8)]
    assert np.allclose(r.return_to_go[10:18], expected, atol=1e-5)
    window = r.window(np.array([10, 14]))
    assert window["return"].shape == (2, H)
    assert np.allclose(window["return"], [expected[0:3], expected[4:7]], atol=1e-5)
    # a replay of discount 1 sums the rewards to the end of the episode
    flat = EpisodeReplay({"observation.images.cam": (4, 4, 3)}, 2, 2, 30, H, F, discount=1.0)
    flat.add_episode(episode(10, 0))
    assert flat.return_to_go[:10].tolist() == [5, 5, 4, 4, 3, 3, 2, 2, 1, 1]
    with pytest.raises(ValueError, match="discount"):
        EpisodeReplay({"observation.images.cam": (4, 4, 3)}, 2, 2, 30, H, F, discount=0.0)
    # what scripts/eval_values.py reports beside the critics, too
    assert discounted_returns(np.array([0.0, 1.0, 1.0], np.float32), 0.5).tolist() == [0.75, 1.5, 1.0]


def test_frame_stack_repeats_the_episode_start():
    r = make()
    window = r.window(np.array([10, 11]))
    assert window["state"][0, :, 0].tolist() == [100, 100, 101, 102, 103]
    assert window["state"][1, :, 0].tolist() == [100, 101, 102, 103, 104]
    assert window["image:observation.images.cam"].shape == (2, 5, 4, 4, 3)


def test_bc_observations_cover_every_row_and_stack_inside_their_episode():
    r = make()
    arrays = r.sample_observations(3000, np.random.default_rng(0))
    rows = arrays["state"][:, -1, 0]  # state = t + episode offset
    assert set(rows.astype(int)) == set(range(10)) | set(range(100, 108)) | set(range(200, 212))
    assert arrays["state"].shape == (3000, F, 2) and arrays["action"].shape == (3000, 1, 2)
    assert arrays["image:observation.images.cam"].shape == (3000, F, 4, 4, 3)
    # frame stacks repeat the episode start instead of reaching into the previous episode
    first = arrays["state"][:, 0, 0]
    assert (np.floor(first / 100) == np.floor(rows / 100)).all() and (rows - first <= F - 1).all()
    np.testing.assert_array_equal(arrays["action"][:, 0, 0], rows)  # the action taken at that row


def test_sampling_follows_priorities_and_weights_correct_for_it():
    r = make()
    starts = np.flatnonzero(r.priority[: r.size] > 0)
    r.update_priorities(starts, np.where(starts == 3, 100.0, 1.0))
    _, sampled, weights = r.sample(20_000, np.random.default_rng(1))
    share = np.mean(sampled == 3)
    expected = 100**0.6 / (100**0.6 + (len(starts) - 1))
    assert abs(share - expected) < 0.02
    assert np.allclose(weights[sampled == 3].max(), weights.min()) and weights.max() == 1.0


def test_new_episodes_get_the_max_priority():
    r = make()
    r.update_priorities(np.array([0, 1]), np.array([5.0, 2.0]))
    r.add_episode(episode(6, 300))
    assert r.priority[30:33].tolist() == [5.0, 5.0, 5.0] and r.priority[33:36].tolist() == [0, 0, 0]


def test_max_priority_is_the_current_max_not_a_running_one():
    """A TD-error spike that later shrinks must not keep giving new data its old priority
    (the official buffer takes the max of the priorities stored now)."""
    r = make()
    r.update_priorities(np.array([0]), np.array([50.0]))
    r.update_priorities(np.array([0, 1]), np.array([0.5, 2.0]))
    r.add_episode(episode(6, 300))
    assert r.priority[30:33].tolist() == [2.0, 2.0, 2.0]
    restored = make()
    restored.load_state_dict(r.state_dict())
    assert restored.max_priority == 2.0


def test_uniform_sampling_ignores_priorities():
    r = make()
    r.update_priorities(np.array([0]), np.array([1e6]))
    _, sampled, _ = r.sample(5000, np.random.default_rng(2), uniform=True)
    assert np.mean(sampled == 0) < 0.1


def test_bad_input_is_rejected():
    r = make(capacity=35)
    with pytest.raises(ValueError, match="capacity"):
        r.add_episode(episode(10, 400))
    with pytest.raises(ValueError, match="horizon"):
        r.add_episode(episode(3, 0))
    with pytest.raises(ValueError, match="finite"):
        r.update_priorities(np.array([0]), np.array([np.nan]))
    empty = EpisodeReplay({"observation.images.cam": (4, 4, 3)}, 2, 2, 10, H, F)
    with pytest.raises(ValueError, match="no complete window"):
        empty.sample(1, np.random.default_rng(0))


def test_disk_backed_replay_resumes_from_its_state(tmp_path):
    r = make(tmp_path)
    assert (tmp_path / "images_0.bin").exists()
    r.update_priorities(np.array([2]), np.array([7.0]))
    saved = r.state_dict()
    r.add_episode(episode(9, 500))  # appended after the checkpoint: dropped on resume
    reopened = EpisodeReplay({"observation.images.cam": (4, 4, 3)}, 2, 2, 100, H, F, directory=tmp_path)
    reopened.load_state_dict(saved)
    assert len(reopened) == 30 and reopened.num_episodes == 3 and reopened.priority[2] == 7.0
    assert np.array_equal(reopened.state[:30], r.state[:30])
    assert np.array_equal(reopened.success[:30], r.success[:30]) and reopened.success[10:18].all()
    assert (
        np.array_equal(reopened.return_to_go[:30], r.return_to_go[:30]) and reopened.return_to_go[:30].any()
    )
    assert not reopened.return_to_go[30:].any()  # recomputed from the stored rewards, up to the checkpoint
    assert np.array_equal(
        reopened.images["observation.images.cam"][:30], r.images["observation.images.cam"][:30]
    )


def test_a_resumed_run_extended_to_more_steps_keeps_its_stored_rows(tmp_path):
    """A larger capacity on resume (--total_steps raised) grows the files, never clears them."""
    r = make(tmp_path)
    r.flush()
    saved = r.state_dict()
    bigger = EpisodeReplay({"observation.images.cam": (4, 4, 3)}, 2, 2, 300, H, F, directory=tmp_path)
    bigger.load_state_dict(saved)
    assert np.array_equal(bigger.state[:30], r.state[:30])
    assert np.array_equal(
        bigger.images["observation.images.cam"][:30], r.images["observation.images.cam"][:30]
    )
    bigger.add_episode(episode(10, 250))
    assert len(bigger) == 40


def test_a_replay_batch_gives_the_policy_its_frame_stacks_without_a_copy():
    """`engine.replay_batch` turns (B, T, H, W, C) uint8 windows into contiguous (B, T, C, H, W)
    frames in [0, 1], so every step's frame stack is a view of them (channels-last frames made
    the frame stacks copy twice the window at each update)."""
    import torch

    from lerobot_modem.online.engine import replay_batch
    from lerobot_modem.policy import ModemV2Policy
    from tests.policy.conftest import all_window_stacks, tiny_config

    cfg = tiny_config(training_objective="world_model")
    policy = ModemV2Policy(cfg)
    steps, rng = cfg.horizon + 1, np.random.default_rng(0)
    arrays = {"state": np.zeros((5, 1, 1)), "action": np.zeros((5, 1, 1)), "reward": np.zeros((5, 1))}
    for key in cfg.used_image_keys:
        c, h, w = cfg.input_features[key].shape
        arrays[f"image:{key}"] = rng.integers(0, 256, (5, cfg.frame_stack - 1 + steps, h, w, c), np.uint8)
    batch = replay_batch(arrays, cfg.used_image_keys)
    stacks = all_window_stacks(policy, batch, steps)
    for cam in cfg.camera_names:
        (key,) = cfg.camera_keys(cam)
        images = batch[key]
        assert images.is_contiguous() and images.dtype == torch.float32
        assert torch.equal(
            images, torch.from_numpy(arrays[f"image:{key}"]).permute(0, 1, 4, 2, 3).float() / 255
        )
        assert stacks[cam].data_ptr() == images.data_ptr()
        for t in range(steps):
            assert torch.equal(stacks[cam][t], images[:, t : t + cfg.frame_stack].flatten(1, 2))


@pytest.mark.parametrize("bf16", [False, True])
def test_an_update_on_the_replays_uint8_frames_equals_one_on_float_frames(bf16):
    """`replay_batch(..., keep_uint8=True)` hands the stored frames on as a view, no copy; the
    policy reads them as x / 255 and crops them straight from there: the same update (loss
    terms, priorities and every parameter after the step) as on the float32 frames."""
    import torch

    from lerobot_modem.online.engine import replay_batch
    from lerobot_modem.online.learner import Learner
    from lerobot_modem.policy import ModemV2Policy
    from tests.policy.conftest import tiny_config

    cfg = tiny_config(training_objective="world_model", update_dtype="bfloat16" if bf16 else "float32")
    steps, rng = cfg.horizon + 1, np.random.default_rng(0)
    b, t = 6, cfg.frame_stack - 1 + steps
    arrays = {
        "state": rng.normal(size=(b, t, cfg.input_features["observation.state"].shape[0])).astype(np.float32),
        "action": rng.uniform(-1, 1, (b, cfg.horizon, cfg.output_features["action"].shape[0])).astype(
            np.float32
        ),
        "reward": rng.uniform(0, 1, (b, cfg.horizon)).astype(np.float32),
    }
    for key in cfg.used_image_keys:
        c, h, w = cfg.input_features[key].shape
        arrays[f"image:{key}"] = rng.integers(0, 256, (b, t, h, w, c), np.uint8)
    raw = replay_batch(arrays, cfg.used_image_keys, keep_uint8=True)
    for key in cfg.used_image_keys:
        assert raw[key].dtype == torch.uint8 and raw[key].data_ptr() == arrays[f"image:{key}"].ctypes.data
    results = []
    for keep in (True, False):
        torch.manual_seed(0)
        policy = ModemV2Policy(cfg)
        policy.initialize_learned_from_bc()
        learner = Learner(policy, phase="online")
        torch.manual_seed(1)
        out = learner.update(replay_batch(arrays, cfg.used_image_keys, keep_uint8=keep))
        results.append((out, [p.detach().clone() for p in policy.parameters()]))
    (out, params), (ref, ref_params) = results
    assert out.info == ref.info and np.array_equal(out.priorities, ref.priorities)
    assert all(torch.equal(p, q) for p, q in zip(params, ref_params, strict=True))
