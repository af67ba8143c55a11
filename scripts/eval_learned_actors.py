"""Each actor of a MoDem-V2 checkpoint acting alone, and what the critics think of it.

For a checkpoint (state mode): the deterministic success of the BC actor pi_0 and of every learned
actor pi_i on the same seeded episodes, and, along the BC actor's own rollouts, the BC critic's
value of pi_0's action, the learned critics' value of pi_0's action and of their own actors'.
This is the check behind README "The learning path" (learned actors that improve on the BC actor
early and collapse as alpha -> 1 while their critics' values of their own actions inflate):

    python scripts/eval_learned_actors.py <run>/checkpoints/000002000/pretrained_model \\
        --env.type modem_incline_push --episodes 10 --seed 90000

Also along those states: how far the learned actors act from the BC actor (mean |pi_i - pi_0|)
and how far pi_0's own weights act on the learned encoder's latent (the encoder's drift alone).

Ends with key=value lines: success_actor_<i>, q_bc_of_pi0, q_learned_of_pi0, q_learned_of_own_actor,
action_gap_learned, action_gap_encoder_drift.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("checkpoint", help="a pretrained_model folder of a state-mode run")
    parser.add_argument("--env.type", dest="env_type", default="modem_planar_push")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=90_000)
    args = parser.parse_args()

    import gymnasium as gym
    import numpy as np
    import torch
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.factory import make_pre_post_processors

    import lerobot_modem  # noqa: F401  (registers the env types and the policy)
    from lerobot_modem.policy import ModemV2Policy
    from lerobot_modem.utils.bench import print_keys

    env_cfg = EnvConfig.get_choice_class(args.env_type)(obs_type="state")
    env = gym.make(env_cfg.gym_id, **env_cfg.gym_kwargs)
    policy = ModemV2Policy.from_pretrained(args.checkpoint).eval()
    if policy.config.uses_images:
        parser.error("the checkpoint reads cameras; this check is for state-mode runs")
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=args.checkpoint)
    model, k = policy.model, policy.config.ensemble_size

    def actions(obs) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        batch = pre(preprocess_observation(obs))
        state = torch.cat([batch[key] for key in policy.config.state_keys], dim=-1)
        z_bc, z = model.encode({}, state, "bc"), model.encode({}, state, "learned")
        return z_bc, z, model.pi_bc(z_bc), model.pi_learned(z[None].expand(k - 1, -1, -1))

    success, values = {}, []
    with torch.no_grad():
        for actor in range(k):
            solved = []
            for episode in range(args.episodes):
                obs, _ = env.reset(seed=args.seed + episode)
                done = False
                while not done:
                    z_bc, z, a0, a_learned = actions(obs)
                    if actor == 0:  # the critics along the BC actor's own states
                        zz = z[None].expand(k - 1, -1, -1).repeat_interleave(2, 0)
                        a0s = a0[None].expand(k - 1, -1, -1).repeat_interleave(2, 0)
                        values.append(
                            [
                                model.q_bc(z_bc, a0).min(),
                                model.q_learned(zz, a0s).mean(),
                                model.q_learned(zz, a_learned.repeat_interleave(2, 0)).mean(),
                                # how far the learned actors act from the BC actor, and how much of
                                # that the learned encoder's drift alone makes (pi_0's weights on
                                # the learned latent)
                                (a_learned - a0[None]).abs().mean(),
                                (model.pi_bc(z) - a0).abs().mean(),
                            ]
                        )
                    act = a0 if actor == 0 else a_learned[actor - 1]
                    obs, _, terminated, truncated, info = env.step(act.squeeze(0).numpy())
                    done = terminated or truncated
                solved.append(bool(info["is_success"]))
            success[actor] = float(np.mean(solved))
            print(
                f"{'BC actor' if actor == 0 else f'learned actor {actor}'}: success {success[actor]:.2f}",
                flush=True,
            )
    q = np.asarray([[float(v) for v in row] for row in values]).mean(0)
    print(f"along the BC actor's states: Q_0(pi_0) {q[0]:.2f}, Q_i(pi_0) {q[1]:.2f}, Q_i(pi_i) {q[2]:.2f}")
    print(f"mean |pi_i - pi_0| {q[3]:.3f} (normalised action units), of which encoder drift alone {q[4]:.3f}")
    print_keys(
        {
            **{f"success_actor_{i}": s for i, s in success.items()},
            "q_bc_of_pi0": q[0],
            "q_learned_of_pi0": q[1],
            "q_learned_of_own_actor": q[2],
            "action_gap_learned": q[3],
            "action_gap_encoder_drift": q[4],
        }
    )


if __name__ == "__main__":
    main()
