"""`make demo`: the MoDem-V2 quickstart on the simulated planar push, sized for 2 CPU cores.

scripted demos -> BC -> seeding with the noisy BC policy -> initial model fit -> online MoDem-V2
-> deterministic evaluation, then a table of BC vs MoDem-V2 success and safety violations and the
plot. The same run from the command line:

    lerobot-modem-train --env.type=modem_planar_push --env.image_size=64 --policy.type=modem_v2 \
        --policy.seed_steps=500 --policy.ensemble_size=4 --policy.num_samples=255 --policy.num_elites=32 \
        --policy.bc_noise_std=0.03 --policy.model_branch_min_ess=0.9 --policy.actor_pull_target=bc_actor \
        --policy.actor_bc_floor=0.5 --policy.model_branch_first_action=bc_actor ... \
        --output_dir=outputs/quickstart

(the CPU_REALTIME planner and the SMALL_DATA learning settings of lerobot_modem.policy.presets).

Numbers come from the real run (a few hundred online steps are far fewer than the paper's 200k,
so expect small differences; the point is the whole pipeline, end to end).
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import lerobot_modem  # noqa: E402,F401
from lerobot_modem.envs import (  # noqa: E402
    ModemBinPickEnvConfig,
    ModemInclinePushEnvConfig,
    ModemPlanarPushEnvConfig,
)
from lerobot_modem.online.config import DemoConfig, EvalConfig, OnlineConfig, ReplayConfig  # noqa: E402
from lerobot_modem.online.engine import train  # noqa: E402
from lerobot_modem.policy import ModemV2Config  # noqa: E402
from lerobot_modem.policy.presets import CPU_REALTIME, SMALL_DATA  # noqa: E402
from lerobot_modem.utils.bench import print_keys  # noqa: E402
from lerobot_modem.utils.console import quiet_library_noise  # noqa: E402

TASKS = {
    "planar_push": ModemPlanarPushEnvConfig,
    "incline_push": ModemInclinePushEnvConfig,
    "bin_pick": ModemBinPickEnvConfig,
}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--output-dir", default="outputs/quickstart")
    parser.add_argument("--online-steps", type=int, default=600, help="env steps after seeding")
    parser.add_argument("--seed-steps", type=int, default=500)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--bc-steps", type=int, default=4000, help="BC gradient steps on the 10 demos")
    parser.add_argument(
        "--agency-ramp-steps",
        type=int,
        default=5000,
        help="online steps over which alpha goes 0 -> 1 (the demo ends early in the transfer, as a "
        "first hour on the robot would: the model is far from ready to take over)",
    )
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--task", default="planar_push", choices=sorted(TASKS), help="the simulated task")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    quiet_library_noise()

    start = time.time()
    out = Path(args.output_dir)
    shutil.rmtree(out, ignore_errors=True)  # the quickstart always starts fresh
    total = args.seed_steps + args.online_steps
    cfg = OnlineConfig(
        env=TASKS[args.task](image_size=args.image_size),
        policy=ModemV2Config(
            device="cpu",
            push_to_hub=False,
            seed_steps=args.seed_steps,
            agency_ramp_steps=args.agency_ramp_steps,
            horizon_ramp_steps=max(1, total),
            **CPU_REALTIME,
            **SMALL_DATA,
        ),
        demos=DemoConfig(num_episodes=10, fraction_steps=total),
        eval=EvalConfig(freq=total, episodes=args.eval_episodes),
        replay=ReplayConfig(),
        output_dir=out,
        total_steps=total,
        bc_steps=args.bc_steps,
        initial_fit_updates=args.seed_steps // 4,
        batch_size=args.batch_size,
        save_freq=total,
    )
    result = train(cfg)
    evals = result["state"].evals
    bc, final = evals[0], evals[-1]
    minutes = (time.time() - start) / 60
    print(
        f"\nMoDem-V2 quickstart: {args.task.replace('_', ' ')} at {args.image_size} px, deterministic evaluation "
        f"({args.eval_episodes} episodes, success = solved at the last step)"
    )
    print(f"{'':<24}{'success':>10}{'safety violations':>20}")
    print(f"{'BC (after phase 1)':<24}{bc['success_rate']:>10.2f}{bc['violations_total']:>20}")
    print(f"{f'MoDem-V2 ({total} steps)':<24}{final['success_rate']:>10.2f}{final['violations_total']:>20}")
    print(
        f"training episodes: {result['state'].train_violations} safety violations in {result['state'].episodes} episodes"
    )
    print(f"plot: {result['plot']}\ncheckpoint: {out / 'checkpoints' / 'last' / 'pretrained_model'}\n")
    print_keys(
        {
            "demo_minutes": minutes,
            "success_bc": bc["success_rate"],
            "success_modem_v2": final["success_rate"],
            "violations_bc": bc["violations_total"],
            "violations_modem_v2": final["violations_total"],
        }
    )


if __name__ == "__main__":
    main()
