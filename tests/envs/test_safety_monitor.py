import dataclasses

import numpy as np
import pytest

from lerobot_modem.control.franka_limits import JOINT_TORQUE_LIMITS
from lerobot_modem.control.task_spaces import PLANAR_PUSH
from lerobot_modem.envs.experts import PlanarPushExpert
from lerobot_modem.envs.planar_push import PlanarPushEnv

# A workspace that reaches 22 cm below the table top, so the hand can be driven into it.
THROUGH_TABLE = dataclasses.replace(PLANAR_PUSH, position_low=(0.3, -0.4, 0.6))
# No Cartesian step limit and no smoothing: one action becomes one large joint-target jump.
UNLIMITED = dataclasses.replace(PLANAR_PUSH, ema_new_weight=1.0, max_position_step=(1.0, 1.0, 1.0))
FAR_TARGET = np.array([0.75, -0.35, 0.9])


def drive_into_table(env, steps=8):
    env.reset(seed=0)
    infos = []
    for _ in range(steps):
        _, _, terminated, _, info = env.step(env.normalise(np.array([0.45, 0.0, 0.6]), 0.78))
        infos.append(info)
        if terminated:
            break
    return infos


def test_gentle_expert_episode_has_zero_violations():
    env = PlanarPushEnv(obs_type="state")
    expert = PlanarPushExpert()
    expert.reset(11)
    env.reset(seed=11)
    for _ in range(50):
        _, _, _, _, info = env.step(expert.act(env))
        assert not info["safety_violation"] and not info["safety_velocity_violation"]
        assert info["safety_max_contact_force"] < 100.0
        assert np.all(info["safety_peak_demanded_torque"] <= JOINT_TORQUE_LIMITS)
    assert info["safety_episode_violations"] == 0
    assert info["safety_episode_velocity_violations"] == 0


def test_hand_through_table_counts_contact_and_torque_violations():
    env = PlanarPushEnv(obs_type="state", action_spec=THROUGH_TABLE)
    infos = drive_into_table(env)
    last = infos[-1]
    assert last["safety_episode_contact_violations"] >= 1
    assert last["safety_episode_torque_violations"] >= 1
    flagged = [i for i in infos if i["safety_contact_violation"]]
    assert all(i["safety_max_contact_force"] > 100.0 for i in flagged)
    # counted once per control step, however many substeps exceeded
    assert last["safety_episode_violations"] == sum(i["safety_violation"] for i in infos)
    assert max(i["safety_max_torque_excess"] for i in infos) > 0.0


def test_force_clamped_actuator_cannot_hide_an_exceedance():
    env = PlanarPushEnv(obs_type="state", action_spec=THROUGH_TABLE)
    infos = drive_into_table(env)
    applied_limit = env.model.actuator_forcerange[:7, 1]
    np.testing.assert_array_equal(applied_limit, JOINT_TORQUE_LIMITS)
    # the simulator never applies more than the clamp ...
    assert np.all(np.abs(env.data.actuator_force[:7]) <= applied_limit + 1e-9)
    # ... yet the demanded torque shows the exceedance with its magnitude
    peak = np.max([i["safety_peak_demanded_torque"] for i in infos], axis=0)
    assert np.any(peak > JOINT_TORQUE_LIMITS)


def test_joint_target_jump_counts_torque_and_velocity_violations():
    gentle = PlanarPushEnv(obs_type="state")
    gentle.reset(seed=0)
    _, _, _, _, info = gentle.step(gentle.normalise(FAR_TARGET, 1.2))
    assert not info["safety_violation"]  # the default pipeline limits make the same command safe

    env = PlanarPushEnv(obs_type="state", action_spec=UNLIMITED, joint_step_limits=(10.0,) * 7)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(env.normalise(FAR_TARGET, 1.2))
    assert not terminated  # fault_on_violation is off by default
    assert info["safety_torque_violation"] and info["safety_velocity_violation"]
    assert info["safety_max_torque_excess"] > 0.0 and info["safety_max_velocity_ratio"] > 1.0
    assert info["safety_episode_torque_violations"] == 1 and info["safety_episode_velocity_violations"] == 1


def test_fault_on_violation_ends_the_episode():
    env = PlanarPushEnv(obs_type="state", action_spec=THROUGH_TABLE, fault_on_violation=True)
    infos = drive_into_table(env, steps=20)
    assert infos[-1]["safety_violation"] and len(infos) < 20
    assert all(not i["safety_violation"] and not i["safety_velocity_violation"] for i in infos[:-1])


def test_totals_reset_with_the_episode():
    env = PlanarPushEnv(obs_type="state", action_spec=THROUGH_TABLE)
    assert drive_into_table(env)[-1]["safety_episode_violations"] > 0
    _, info = env.reset(seed=0)
    assert info["safety_episode_violations"] == 0


@pytest.mark.parametrize("bad_dim", [4, 6])
def test_action_spec_override_must_keep_dims(bad_dim):
    from lerobot_modem.control.task_spaces import BIN_PICK, INCLINE_PUSH

    spec = BIN_PICK if bad_dim == 6 else dataclasses.replace(INCLINE_PUSH)
    with pytest.raises(ValueError, match="action_spec"):
        PlanarPushEnv(obs_type="state", action_spec=spec)
