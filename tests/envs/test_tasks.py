"""The three gripper tasks through their gym ids: checker, shapes, experts, safety of the experts."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lerobot_modem.envs  # noqa: F401  (registers the gym ids)
from lerobot_modem.envs.experts import make_expert, run_expert_episode

# task -> (action dim, default cameras, episode length)
TASKS = {
    "planar_push": (5, ("right",), 50),
    "incline_push": (3, ("top",), 50),
    "bin_pick": (6, ("left", "right"), 100),
    "in_hand_reorient": (15, ("left", "right"), 150),
}


@pytest.mark.filterwarnings("ignore:.*Box observation space.*")
@pytest.mark.parametrize("task", TASKS)
def test_env_checker_and_shapes(task):
    dim, cameras, length = TASKS[task]
    env = gym.make(f"lerobot_modem/{task}-v0", disable_env_checker=True)
    check_env(env.unwrapped)
    assert env.spec.max_episode_steps == length
    assert env.action_space.shape == (dim,)
    obs, _ = env.reset(seed=0)
    assert tuple(obs["pixels"]) == cameras
    assert all(img.shape == (64, 64, 3) and img.dtype == np.uint8 for img in obs["pixels"].values())
    assert obs["agent_pos"].shape == ((41,) if task == "in_hand_reorient" else (23,))
    assert isinstance(env.unwrapped.task_description, str) and env.unwrapped.task == task
    env.close()


@pytest.mark.parametrize(("task", "episodes"), [("incline_push", 6), ("bin_pick", 4)])
def test_expert_seeded_sample_succeeds_without_violations(task, episodes):
    env = gym.make(f"lerobot_modem/{task}-v0", obs_type="state", disable_env_checker=True)
    expert = make_expert(task)
    results = [run_expert_episode(env, expert, seed) for seed in range(episodes)]
    assert sum(r["success"] for r in results) >= episodes - 1
    assert all(r["violations"] == 0 for r in results)
    env.close()


def test_incline_capsule_is_reset_by_gravity_onto_the_tether():
    env = gym.make("lerobot_modem/incline_push-v0", obs_type="state", disable_env_checker=True)
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    # the capsule has rolled down to the tether's length (0.4 m) from the goal and is at rest
    distance = np.linalg.norm(base.object_position - base.goal_position)
    assert distance == pytest.approx(0.4, abs=0.01)
    assert not info["is_success"]
    env.close()


def _geom_corners_in_incline_frame(base, body_names):
    """The 8 corners of each box geom of the named bodies, in the bin frame (z normal to the floor)."""
    model, data = base.model, base.data
    corners = []
    for geom in range(model.ngeom):
        if model.body(model.geom_bodyid[geom]).name not in body_names:
            continue
        rot, size = data.geom_xmat[geom].reshape(3, 3), model.geom_size[geom]
        for signs in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
            corners.append(base.to_incline_frame(data.geom_xpos[geom] + rot @ (signs * size)))
    return np.array(corners)


def test_incline_walls_stay_below_the_palm_while_the_fingertips_are_above_the_floor():
    # The palm nearly fills the trough's width, so only its height keeps it off the side walls. With 6 cm
    # walls the scripted push cleared them by 2 mm: the BC policy's 1-2 cm of height error put the
    # palm on a wall at 250-350 N in most of its steps. Now the palm clears them with the
    # fingertips on the floor, so only pressing into the floor or the top wall can violate.
    env = gym.make("lerobot_modem/incline_push-v0", obs_type="state", disable_env_checker=True)
    base, expert = env.unwrapped, make_expert("incline_push", noise_std=0.0)
    expert.reset(0)
    env.reset(seed=0)
    while expert.phase != "push":
        env.step(expert.act(env))
    palm = _geom_corners_in_incline_frame(base, ("hand",))
    fingers = _geom_corners_in_incline_frame(base, ("left_finger", "right_finger"))
    trough = [base.model.geom(f"incline_wall_{side}") for side in ("left", "right")]
    wall_top = max(float(w.pos[2] + w.size[2]) for w in trough)
    inner_half_width = min(abs(float(w.pos[0])) - float(w.size[0]) for w in trough)
    assert 2 * inner_half_width - np.ptp(palm[:, 0]) < 0.02  # < 1 cm a side: why the height matters
    assert palm[:, 2].min() - fingers[:, 2].min() > wall_top  # palm above the walls, tips on the floor
    env.close()


def test_bin_pick_gripper_opens_and_closes():
    env = gym.make("lerobot_modem/bin_pick-v0", obs_type="state", disable_env_checker=True)
    env.reset(seed=0)
    base = env.unwrapped
    opened = base.gripper_opening
    close = base.normalise(base.ee_position, base.ee_yaw, gripper=1.0)
    for _ in range(3):
        env.step(close)
    assert opened > 0.075 and base.gripper_opening < 0.005
    env.close()


def test_unknown_expert_task():
    with pytest.raises(ValueError, match="bin_pick"):
        make_expert("in_hand_reorient_v2")


def test_in_hand_reorient_success_needs_upright_bottle_end_pose_and_lift():
    env = gym.make("lerobot_modem/in_hand_reorient-v0", obs_type="state", disable_env_checker=True)
    env.reset(seed=0)
    base = env.unwrapped
    assert base.object_axis[2] < 0.1  # reset lying on its side
    assert not base._is_solved()
    # stand the bottle up by hand: still not solved until the hand is in the end pose and lifted
    qpos = base.data.qpos
    adr = base._obj_qpos
    qpos[adr : adr + 7] = [0.5, 0.0, 0.88 + 0.001, 1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(base.model, base.data)
    assert base.object_axis[2] > 0.999 and not base._is_solved()
    env.close()


@pytest.mark.slow
def test_in_hand_reorient_expert_seeded_sample():
    env = gym.make("lerobot_modem/in_hand_reorient-v0", obs_type="state", disable_env_checker=True)
    expert = make_expert("in_hand_reorient")
    results = [run_expert_episode(env, expert, seed) for seed in range(6)]
    assert sum(r["success"] for r in results) >= 4
    assert all(r["violations"] == 0 for r in results)
    env.close()


def test_hidden_orientation_noise_tilts_the_hand_reproducibly():
    def tilt_after(noise, seed=0, steps=5):
        env = gym.make("lerobot_modem/bin_pick-v0", obs_type="state", orientation_noise_std=noise)
        env.reset(seed=seed)
        base = env.unwrapped
        hold = base.normalise(base.ee_position, base.ee_yaw, gripper=0.0)
        tilts = []
        for _ in range(steps):
            env.step(hold)
            hand_z = base.data.site_xmat[base.model.site("tcp").id].reshape(3, 3)[:, 2]
            tilts.append(float(np.degrees(np.arccos(-hand_z[2]))))
        env.close()
        return tilts

    assert max(tilt_after(0.0)) < 0.5
    noisy = tilt_after(0.2)
    assert max(noisy) > 2.0
    assert noisy == tilt_after(0.2)  # deterministic given the seed
    with pytest.raises(ValueError, match="orientation_noise_std"):
        gym.make("lerobot_modem/bin_pick-v0", obs_type="state", orientation_noise_std=-1.0)
