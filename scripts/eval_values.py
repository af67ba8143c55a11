"""How far back a checkpoint's critics carry the reward: their values along seeded episodes
against the discounted return those episodes collected.

The checkpoint acts in `--mode` (default the BC actor, whose value the BC critic Q_0 learns) on
seeded episodes. At every step t it records min(Q_0^1, Q_0^2)(z_bc, a_t) and the mean of the
learned critics' heads at (z, a_t), a_t the executed action, beside G_t = sum_k gamma^k r_{t+k}
to the episode's end. Printed per step (`--steps`), over the solved and the unsolved episodes
apart; where a critic reads ~0 on solved episodes with G_t > 0, the sparse reward has not
reached step t yet, and no branch can rank its actions there. `auc_q0_t<t>`: how well Q_0 at
step t alone tells a solved episode from an unsolved one (0.5: not at all).

    python scripts/eval_values.py outputs/run/checkpoints/000004000/pretrained_model \\
        --env.type modem_planar_push --obs state --episodes 40 --seed 71000

Use evaluation seeds the run never saw (its own are 10000 + i). Ends with key=value lines:
success, q0_t<t>_<solved|unsolved>, q_learned_t<t>_<...>, return_t<t>_<...>, auc_q0_t<t>.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")


def auc(positive: list[float], negative: list[float]) -> float:
    """P(a positive's score > a negative's), ties half (nan without both)."""
    if not positive or not negative:
        return float("nan")
    wins = sum((p > n) + 0.5 * (p == n) for p in positive for n in negative)
    return wins / (len(positive) * len(negative))


def main() -> None:
    from checkpoint_cli import MODES, act_in_mode, checkpoint_parser, open_checkpoint  # scripts/

    parser = checkpoint_parser(__doc__, env_type="modem_planar_push", obs="state", episodes=40, seed=71_000)
    parser.add_argument("--mode", default="bc_actor", choices=MODES)
    parser.add_argument("--steps", default="0,5,10,20,30,40", help="comma-separated episode steps to report")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes: expected an int >= 1, got {args.episodes}")
    try:
        steps = sorted({int(s) for s in args.steps.split(",") if s.strip()})
    except ValueError:
        parser.error(f"--steps: expected comma-separated ints >= 0, got {args.steps!r}")
    if not steps or steps[0] < 0:
        parser.error(f"--steps: expected comma-separated ints >= 0, got {args.steps!r}")

    import numpy as np
    import torch

    from lerobot_modem.online.engine import env_action, policy_observation
    from lerobot_modem.online.replay import discounted_returns  # the G_t the replay floors the targets with
    from lerobot_modem.utils.bench import print_keys

    env, policy, pre, post = open_checkpoint(args)
    act_in_mode(policy, args.mode)
    policy.eval()
    model, cfg = policy.model, policy.config
    episodes = []  # (solved, Q_0 per step, learned mean per step, G per step)
    for i in range(args.episodes):
        obs, info = env.reset(seed=args.seed + i)
        policy.reset()
        done, q0, ql, rewards = False, [], [], []
        while not done:
            with torch.no_grad():
                batch = policy_observation(obs, pre)
                a = policy.select_action(batch, explore=False)
                # the frame stack select_action just pushed, as the planner saw it
                images = {cam: torch.cat(list(policy._frames[cam]), dim=1) for cam in cfg.camera_names}
                state = policy._state(batch, None)
                z_bc, z = model.encode(images, state, "bc"), model.encode(images, state, "learned")
                action = a.to(z.dtype)
                q0.append(float(model.q_bc(z_bc, action).min(0).values[0]))
                n = 2 * (cfg.ensemble_size - 1)
                ql.append(
                    float(model.q_learned(z[None].expand(n, -1, -1), action[None].expand(n, -1, -1)).mean())
                )
            obs, reward, terminated, truncated, info = env.step(env_action(a, post))
            rewards.append(float(reward))
            done = terminated or truncated
        returns = discounted_returns(np.asarray(rewards, dtype=np.float32), cfg.discount).tolist()
        episodes.append((bool(info["is_success"]), q0, ql, returns))

    solved, unsolved = [e for e in episodes if e[0]], [e for e in episodes if not e[0]]
    keys: dict[str, float] = {"success": len(solved) / len(episodes)}
    print(f"{args.mode} on {args.episodes} episodes from seed {args.seed}: {len(solved)} solved")
    for t in steps:
        parts = []
        for name, group in (("solved", solved), ("unsolved", unsolved)):
            rows = [e for e in group if t < len(e[1])]
            if not rows:
                parts.append(f"{name}: -")
                continue
            for key, column in (("q0", 1), ("q_learned", 2), ("return", 3)):
                keys[f"{key}_t{t}_{name}"] = float(np.mean([e[column][t] for e in rows]))
            parts.append(
                f"{name}: Q_0 {keys[f'q0_t{t}_{name}']:.2f}, learned {keys[f'q_learned_t{t}_{name}']:.2f}, "
                f"G {keys[f'return_t{t}_{name}']:.2f}"
            )
        keys[f"auc_q0_t{t}"] = auc(
            [e[1][t] for e in solved if t < len(e[1])], [e[1][t] for e in unsolved if t < len(e[1])]
        )
        print(f"step {t:>3}  " + "  |  ".join(parts) + f"  |  AUC of Q_0 {keys[f'auc_q0_t{t}']:.2f}")
    print_keys(keys)


if __name__ == "__main__":
    main()
