"""Which part of a MoDem-V2 checkpoint acts well: the BC actor, the BC branch, the model branch.

Deterministic evaluation (the engine's `evaluate`) of one checkpoint in four modes on the same
seeded episodes:

* `bc_actor`     the BC actor pi_0 alone (what the seeding policy is without its noise);
* `bc_branch`    Algorithm 1 at alpha = 0: samples around pi_0 weighted by the BC critic Q_0;
* `model_branch` alpha = 1: policy-centred rollouts of the learned actors through the model;
* `as_trained`   the alpha the agency schedule gives at the checkpoint's env step (under the
                 success gate's cap, where the run had one);
* `alpha_<a>`    Algorithm 1 at a fixed alpha = a in [0, 1], e.g. `alpha_0.33`.

The online engine writes a checkpoint right after the initial fit (`checkpoints/<seed_steps>`),
the point where "at alpha = 0 the agent starts no worse than its BC actor" is checked.

    python scripts/eval_branches.py outputs/run/checkpoints/000001000/pretrained_model \\
        --env.type modem_planar_push --obs state --episodes 50 --seed 70000

Use evaluation seeds the run never saw (its own eval seeds are 10000 + i). `--explore` runs the
same modes as in training instead (exploration noise, sampled elites; `bc_actor` is then the
seeding policy): what the agent's own data can contain. Ends with key=value lines:
success_<mode>, success_official_<mode>, violations_<mode>.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")


def main() -> None:
    from checkpoint_cli import (  # scripts/
        MODES,
        act_in_mode,
        add_set_option,
        apply_sets,
        checkpoint_parser,
        fixed_alpha,
        open_checkpoint,
    )

    parser = checkpoint_parser(__doc__, env_type="modem_planar_push", obs="pixels", episodes=50, seed=70_000)
    parser.add_argument("--modes", default=",".join(MODES))
    add_set_option(parser)
    parser.add_argument(
        "--explore",
        action="store_true",
        help="act as in training (exploration noise) instead of the deterministic evaluation",
    )
    args = parser.parse_args()

    import torch

    from lerobot_modem.online.engine import evaluate
    from lerobot_modem.utils.bench import print_keys

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = sorted(m for m in modes if m not in MODES and fixed_alpha(m) is None)
    if unknown:
        parser.error(
            f"--modes: unknown {unknown}; expected some of {list(MODES)} or alpha_<a> with a in [0, 1]"
        )
    env, policy, pre, post = open_checkpoint(args)
    apply_sets(parser, policy.config, args.set)
    how = "exploring" if args.explore else "deterministic"
    print(
        f"checkpoint at env step {int(policy.env_step)}; {args.episodes} {how} episodes from seed {args.seed}"
    )
    keys = {}
    for mode in modes:
        act_in_mode(policy, mode)
        torch.manual_seed(args.seed)  # each mode explores from the same RNG state
        result = evaluate(env, policy, pre, post, args.episodes, args.seed, explore=args.explore)
        print(
            f"{mode:<14} success {result['success_rate']:.2f} (official {result['success_rate_official']:.2f})"
            f"  violations {result['violations_total']}  alpha {result['alpha']:.2f} ({result['planner']})",
            flush=True,
        )
        keys[f"success_{mode}"] = result["success_rate"]
        keys[f"success_official_{mode}"] = result["success_rate_official"]
        keys[f"violations_{mode}"] = result["violations_total"]
    print_keys(keys)


if __name__ == "__main__":
    main()
