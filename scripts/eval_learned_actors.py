"""Each actor of a MoDem-V2 checkpoint acting alone, and what the critics think of it.

For a checkpoint (state or camera mode): the deterministic success of the BC actor pi_0 and of
every learned actor pi_i on the same seeded episodes, and, along the BC actor's own rollouts, the
BC critic's value of pi_0's action, the learned critics' value of pi_0's action and of their own
actors'.
This is the check behind README "The learning path" (learned actors that improve on the BC actor
early and collapse as alpha -> 1 while their critics' values of their own actions inflate):

    python scripts/eval_learned_actors.py <run>/checkpoints/000002000/pretrained_model \\
        --env.type modem_incline_push --episodes 10 --seed 90000

Also along those states: how far the learned actors act from the BC actor (mean |pi_i - pi_0|)
and how far pi_0's own weights act on the learned encoder's latent (the encoder's drift alone).
`--latent bc` runs the learned actors on the frozen BC encoder's latent instead (the latent they
were copied from the BC actor on): an actor that acts well there and badly on the learned latent
lost its success to the encoder's drift, one that acts badly on both to its own weights.

    python scripts/eval_learned_actors.py <run>/checkpoints/000004000/pretrained_model \
        --obs pixels --episodes 30 --seed 70000 --latent bc

Ends with key=value lines: success_actor_<i>, q_bc_of_pi0, q_learned_of_pi0, q_learned_of_own_actor,
action_gap_learned, action_gap_learned_dim<j> (per action dimension), action_gap_encoder_drift.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")


def main() -> None:
    from checkpoint_cli import checkpoint_parser, open_checkpoint  # scripts/, beside this file

    parser = checkpoint_parser(__doc__, env_type="modem_planar_push", obs="state", episodes=10, seed=90_000)
    parser.add_argument(
        "--latent", default="learned", choices=("learned", "bc"),
        help="the latent the learned actors act on: the learned encoder's (as in planning) or the BC encoder's",
    )  # fmt: skip
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes: expected an int >= 1, got {args.episodes}")

    import numpy as np
    import torch

    from lerobot_modem.online.engine import env_action, policy_observation
    from lerobot_modem.utils.bench import print_keys

    env, policy, pre, post = open_checkpoint(args)
    policy.eval()
    model, k = policy.model, policy.config.ensemble_size

    def actions(obs) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        batch = policy_observation(obs, pre)
        # the policy's own frame stacks and state layout (its queues, reset every episode)
        images = policy._stack_online(batch) if policy.config.uses_images else {}
        state = policy._state(batch, None)
        z_bc, z = model.encode(images, state, "bc"), model.encode(images, state, "learned")
        z_actors = z_bc if args.latent == "bc" else z
        return z_bc, z, model.pi_bc(z_bc), model.pi_learned(z_actors[None].expand(k - 1, -1, -1))

    success, values, gaps = {}, [], []
    with torch.no_grad():
        for actor in range(k):
            solved = []
            for episode in range(args.episodes):
                obs, _ = env.reset(seed=args.seed + episode)
                policy.reset()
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
                        gaps.append((a_learned - a0[None]).abs().mean((0, 1)))  # per action dim
                    act = a0 if actor == 0 else a_learned[actor - 1]
                    action = env_action(act, post)
                    obs, _, terminated, truncated, info = env.step(action)
                    done = terminated or truncated
                solved.append(bool(info["is_success"]))
            success[actor] = float(np.mean(solved))
            print(
                f"{'BC actor' if actor == 0 else f'learned actor {actor}'}: success {success[actor]:.2f}",
                flush=True,
            )
    q = np.asarray([[float(v) for v in row] for row in values]).mean(0)
    print(f"learned actors on the {args.latent} latent")
    print(f"along the BC actor's states: Q_0(pi_0) {q[0]:.2f}, Q_i(pi_0) {q[1]:.2f}, Q_i(pi_i) {q[2]:.2f}")
    print(f"mean |pi_i - pi_0| {q[3]:.3f} (normalised action units), of which encoder drift alone {q[4]:.3f}")
    gap = torch.stack(gaps).mean(0).tolist()
    print("per action dimension: " + " ".join(f"{g:.3f}" for g in gap))
    print_keys(
        {
            **{f"success_actor_{i}": s for i, s in success.items()},
            **{f"action_gap_learned_dim{j}": g for j, g in enumerate(gap)},
            "q_bc_of_pi0": q[0],
            "q_learned_of_pi0": q[1],
            "q_learned_of_own_actor": q[2],
            "action_gap_learned": q[3],
            "action_gap_encoder_drift": q[4],
        }
    )


if __name__ == "__main__":
    main()
