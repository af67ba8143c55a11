"""Would the BC policy be better with other data? Retrain a comparison's BC phase and evaluate it.

MoDem-V2 starts from the BC policy of its demos and, through its trust regions, acts close to
it. This retrains that BC phase as a `lerobot-modem-compare` run of the same scale and seed does
(the same initial weights, the same batches, the same number of BC steps) on other data:

* `--num-demos N`: N scripted-expert demos (the run's own demos are the first ten of them:
  the same seeds);
* `--add-successes <dataset>`: the scale's demos plus the successful episodes of an online
  dataset (a run's `online_dataset` folder): BC filtered on the agent's own successes;
* `--train-seed S`: the same demos, other initial weights and batches (how much of BC's success
  is its training's luck);

and evaluates the BC actor deterministically on the scale's evaluation seeds and on held-out
ones (`--seed`, `--episodes`). At a scale with BC draws (`Scale.bc_draws`, e.g.
`cpu_state_bc_draws`, or `--bc-draws M`) it evaluates every draw the run trained, the very weights the run's
seeding episodes chose among (keys with a `_draw<i>` suffix), so the choice can be checked
against what each draw scores. Where the BC policy fails because the demos did not start
there (`scripts/eval_failures.py`), more demos measure how much of the gap is coverage.

    python scripts/bc_data_check.py --scale cpu_state --seed 1 --num-demos 20 --output-dir outputs/bc20
    python scripts/bc_data_check.py --scale cpu_state --seed 1 --output-dir outputs/bc_succ \\
        --add-successes outputs/compare/runs/modem_v2/seed1/online_dataset

Keys: demos, extra_episodes, train_seed, success_eval, success_official_eval, success_heldout,
success_official_heldout, violations_heldout and, with --explore-episodes, success_explore
(per draw: success_eval_draw<i>, ...).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scale", default="cpu_state", help="a lerobot-modem-compare scale")
    parser.add_argument("--seed", type=int, required=True, help="the run seed whose BC phase is retrained")
    parser.add_argument("--output-dir", type=Path, required=True, help="a new folder (demos, nothing else)")
    parser.add_argument("--num-demos", type=int, default=None, help="scripted demos (default: the scale's)")
    parser.add_argument("--add-successes", default=None, help="an online dataset folder")
    parser.add_argument(
        "--train-seed", type=int, default=None,
        help="seed of the BC training's initial weights and batches (default: --seed, the run's own); "
        "the demos stay the run's",
    )  # fmt: skip
    parser.add_argument(
        "--bc-draws", type=int, default=None,
        help="BC policies the run trains and chooses among (default: the scale's); each is evaluated",
    )  # fmt: skip
    parser.add_argument("--episodes", type=int, default=100, help="held-out evaluation episodes")
    parser.add_argument("--heldout-seed", type=int, default=71_000)
    parser.add_argument(
        "--explore-episodes", type=int, default=0,
        help="also act as the seeding policy does (the BC actor + the BC noise) on this many held-out episodes",
    )  # fmt: skip
    args = parser.parse_args()
    if args.num_demos is not None and args.num_demos < 1:
        parser.error(f"--num-demos: expected an int >= 1, got {args.num_demos}")
    if args.bc_draws is not None and args.bc_draws < 1:
        parser.error(f"--bc-draws: expected an int >= 1, got {args.bc_draws}")
    if args.episodes < 1:
        parser.error(f"--episodes: expected an int >= 1, got {args.episodes}")
    if args.explore_episodes < 0:
        parser.error(f"--explore-episodes: expected an int >= 0, got {args.explore_episodes}")
    if args.output_dir.exists() and any(args.output_dir.iterdir()):
        parser.error(f"--output-dir: {args.output_dir} exists and is not empty; pass a new folder")

    import random
    from unittest import mock

    import numpy as np
    import torch

    from lerobot_modem.online import compare, engine
    from lerobot_modem.online.bc_draws import load_bc_state
    from lerobot_modem.online.demos import open_episode_dataset, read_episodes
    from lerobot_modem.utils.bench import print_keys

    if args.scale not in compare.SCALES:
        parser.error(f"--scale: {args.scale!r} is not a scale; known: {sorted(compare.SCALES)}")
    scale = compare.SCALES[args.scale]
    cfg = compare.online_config(scale, "modem_v2", args.seed, args.output_dir, False)
    if args.num_demos is not None:
        cfg.demos.num_episodes = args.num_demos
    if args.bc_draws is not None:
        cfg.bc_draws = args.bc_draws
    cfg.validate()
    scale_demos = engine._demos
    extra = []

    def demos_and_successes(cfg_, source, image_keys):
        episodes, stats = scale_demos(cfg_, source, image_keys)
        if args.add_successes is not None:
            ds = open_episode_dataset("local/online", args.add_successes, image_keys)
            online = read_episodes(ds, image_keys, ds.meta.total_episodes)
            extra.extend(e for e in online if e.success)
            print(
                f"{args.add_successes}: {len(extra)} of {len(online)} episodes succeeded; BC on them and the demos"
            )
        return episodes + extra, stats  # the demos' normalisation, as the run's

    # the seeds engine.train sets, so the BC phase is the run's own (or, with --train-seed,
    # the same demos with other initial weights and batches)
    train_seed = cfg.seed if args.train_seed is None else args.train_seed
    random.seed(train_seed)
    torch.manual_seed(train_seed)
    rng = np.random.default_rng(train_seed)
    args.output_dir.mkdir(parents=True, exist_ok=True)
    source = engine.open_source(cfg)
    try:
        with mock.patch.object(engine, "_demos", demos_and_successes):
            run = engine.build_run(cfg, source, rng)
        engine.train_bc(run)
        keys: dict[str, float | int] = {
            "demos": cfg.demos.num_episodes, "extra_episodes": len(extra), "train_seed": train_seed,
        }  # fmt: skip
        evaluations = [
            ("eval", scale.eval_episodes, cfg.eval.seed),
            ("heldout", args.episodes, args.heldout_seed),
        ]
        if args.explore_episodes:
            evaluations.append(("explore", args.explore_episodes, args.heldout_seed))
        # one BC policy, or each of the run's draws (the engine's own, in its order)
        draws = [(None, "")] if run.draws is None else [
            (state, f"_draw{i}") for i, state in enumerate(run.draws.states)
        ]  # fmt: skip
        if run.draws is not None:
            keys["draws"] = len(draws)
        for state, suffix in draws:
            if state is not None:
                load_bc_state(run.policy.model, state)
            for name, episodes, seed in evaluations:
                torch.manual_seed(seed)  # the exploring episodes' noise (the global RNG), reproducible
                result = engine.evaluate(
                    run.source.eval_env,
                    run.policy,
                    run.pre,
                    run.post,
                    episodes,
                    seed,
                    explore=name == "explore",
                )
                keys[f"success_{name}{suffix}"] = result["success_rate"]
                keys[f"success_official_{name}{suffix}"] = result["success_rate_official"]
                keys[f"violations_{name}{suffix}"] = result["violations_total"]
                print(
                    f"BC actor{suffix.replace('_', ' ')}{' exploring' if name == 'explore' else ''} on {episodes} "
                    f"episodes from seed {seed}: success {result['success_rate']:.2f} "
                    f"(official {result['success_rate_official']:.2f}), {result['violations_total']} violations"
                )
    finally:
        source.close()
    print_keys(keys)


if __name__ == "__main__":
    main()
