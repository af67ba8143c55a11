"""Where a MoDem-V2 checkpoint's safety violations come from.

The same seeded episodes, acted two ways at one alpha:

* `explore`        as in training: the checkpoint's exploration rule (or `--exploration`), its noise;
* `deterministic`  as the engine evaluates: weighted elite means, no noise.

For each, the violating control steps per branch (BC / model / actor) and, at each violating step,
its kind (contact above the limit, else torque above a joint's limit) and the robot-world contact
pair that carries the most normal force. Used for README "Results": on the
incline push (seeds 2, 3) the deterministic policy does not violate while the exploring one does,
in both branches, with the fingers on the bin floor.

    python scripts/eval_violations.py <run>/checkpoints/000002000/pretrained_model \\
        --env.type modem_incline_push --obs state --episodes 6 --seed 93000 [--alpha 0.6]

`--alpha` pins the probability of the model branch (default: the checkpoint's own, schedule and
gate); `--exploration` / `--exploration-std` act the explore mode with another exploration rule.
Ends with key=value lines: violations_<mode>, steps_<mode>, violations_<mode>_<branch>.
"""

from __future__ import annotations

import os
from collections import Counter

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

MODES = ("explore", "deterministic")


def strongest_contact(base) -> str:
    """The robot-world contact with the largest normal force at the step's last substep, 'a/b'
    (the monitor's peak may have come at an earlier substep; the pair rarely changes within one)."""
    import mujoco
    import numpy as np

    model, data, robot = base.model, base.data, base.monitor.robot_geom
    force, best, name = np.zeros(6), 0.0, "none"
    for i in range(data.ncon):
        g1, g2 = (int(g) for g in data.contact.geom[i])
        if robot[g1] == robot[g2]:
            continue
        mujoco.mj_contactForce(model, data, i, force)
        if abs(force[0]) > best:
            best = abs(force[0])
            name = "/".join(model.geom(g).name or model.body(model.geom_bodyid[g]).name for g in (g1, g2))
    return name


def main() -> None:
    from checkpoint_cli import checkpoint_parser, open_checkpoint, pin_alpha  # scripts/, beside this file

    parser = checkpoint_parser(__doc__, env_type="modem_incline_push", obs="state", episodes=6, seed=93_000)
    parser.add_argument(
        "--alpha", type=float, default=None, help="pin alpha in [0, 1] (default: the checkpoint's)"
    )
    parser.add_argument(
        "--exploration",
        choices=("sampled_elite", "planned_mean"),
        default=None,
        help="how the explore mode explores (default: the checkpoint's --policy.exploration)",
    )
    parser.add_argument(
        "--exploration-std",
        type=float,
        default=None,
        help="the model branches' exploration_std (default: the checkpoint's)",
    )
    args = parser.parse_args()
    if args.exploration_std is not None and args.exploration_std < 0.0:
        parser.error(f"--exploration-std: expected a float >= 0, got {args.exploration_std}")
    if args.alpha is not None and not 0.0 <= args.alpha <= 1.0:
        parser.error(f"--alpha: expected a float in [0, 1], got {args.alpha}")
    if args.episodes < 1:
        parser.error(f"--episodes: expected an int >= 1, got {args.episodes}")

    import torch

    from lerobot_modem.online.engine import act
    from lerobot_modem.utils.bench import print_keys

    env, policy, pre, post = open_checkpoint(args)
    alpha = float(policy.alpha()) if args.alpha is None else args.alpha
    pin_alpha(policy, alpha)  # both modes at the same alpha for this comparison
    if args.exploration is not None:
        policy.config.exploration = args.exploration
    if args.exploration_std is not None:
        policy.config.exploration_std = args.exploration_std
    print(
        f"checkpoint at env step {int(policy.env_step)}; alpha {alpha:.2f}; {args.episodes} episodes from seed "
        f"{args.seed}; exploring by {policy.config.exploration}, exploration_std {policy.config.exploration_std}"
    )
    keys: dict[str, float | int] = {}
    for mode in MODES:
        torch.manual_seed(0)
        steps, by_branch, pairs = Counter(), Counter(), Counter()
        for episode in range(args.episodes):
            obs, _ = env.reset(seed=args.seed + episode)
            policy.reset()
            done = False
            while not done:
                action = act(policy, obs, pre, post, explore=mode == "explore")
                branch = policy.last_plan_info.branch()
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                steps[branch] += 1
                if info["safety_violation"]:
                    by_branch[branch] += 1
                    kind = "contact" if info["safety_contact_violation"] else "torque"
                    pairs[f"{kind} {strongest_contact(env.unwrapped)}"] += 1
        total = sum(by_branch.values())
        print(
            f"{mode:<13} violations {total} of {sum(steps.values())} steps; by branch {dict(by_branch)} "
            f"(steps {dict(steps)}); strongest contact: {pairs.most_common(4)}",
            flush=True,
        )
        keys[f"violations_{mode}"] = total
        keys[f"steps_{mode}"] = sum(steps.values())
        keys.update({f"violations_{mode}_{b}": by_branch[b] for b in sorted(steps)})
    print_keys(keys)


if __name__ == "__main__":
    main()
