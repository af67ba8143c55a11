"""Which part of a MoDem-V2 checkpoint acts well: the BC actor, the BC branch, the model branch.

Deterministic evaluation (the engine's `evaluate`) of one checkpoint in four modes on the same
seeded episodes:

* `bc_actor`     the BC actor pi_0 alone (what the seeding policy is without its noise);
* `bc_branch`    Algorithm 1 at alpha = 0: samples around pi_0 weighted by the BC critic Q_0;
* `model_branch` alpha = 1: policy-centred rollouts of the learned actors through the model;
* `as_trained`   the alpha the agency schedule gives at the checkpoint's env step.

The online engine writes a checkpoint right after the initial fit (`checkpoints/<seed_steps>`),
the point where "at alpha = 0 the agent starts no worse than its BC actor" is checked.

    python scripts/eval_branches.py outputs/run/checkpoints/000001000/pretrained_model \\
        --env.type modem_planar_push --obs state --episodes 50 --seed 70000

Use evaluation seeds the run never saw (its own eval seeds are 10000 + i). Ends with key=value
lines: success_<mode>, success_official_<mode>, violations_<mode>.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

MODES = ("bc_actor", "bc_branch", "model_branch", "as_trained")


def main() -> None:
    from checkpoint_cli import checkpoint_parser, open_checkpoint  # scripts/, beside this file

    parser = checkpoint_parser(__doc__, env_type="modem_planar_push", obs="pixels", episodes=50, seed=70_000)
    parser.add_argument("--modes", default=",".join(MODES))
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a planner field of the checkpoint's config, e.g. --set bc_branch_min_ess=0.5",
    )
    args = parser.parse_args()

    from lerobot_modem.online.engine import evaluate
    from lerobot_modem.utils.bench import print_keys

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = sorted(set(modes) - set(MODES))
    if unknown:
        parser.error(f"--modes: unknown {unknown}; expected some of {list(MODES)}")
    env, policy, pre, post = open_checkpoint(args)
    cfg = policy.config
    for item in args.set:
        name, _, value = item.partition("=")
        if not hasattr(cfg, name) or not value:
            parser.error(f"--set {item}: expected FIELD=VALUE with a field of ModemV2Config")
        current = getattr(cfg, name)
        setattr(
            cfg,
            name,
            None if value == "None" else type(current)(value) if current is not None else float(value),
        )
    print(f"checkpoint at env step {int(policy.env_step)}; {args.episodes} episodes from seed {args.seed}")
    keys = {}
    for mode in modes:
        cfg.use_planner, cfg.eval_agency_alpha = True, None
        if mode == "bc_actor":
            cfg.use_planner = False
        elif mode == "bc_branch":
            cfg.eval_agency_alpha = 0.0
        elif mode == "model_branch":
            cfg.eval_agency_alpha = 1.0
        result = evaluate(env, policy, pre, post, args.episodes, args.seed)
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
