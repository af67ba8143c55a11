"""Model-update time: MoDem-V2 (modem_v2 and modem_v1 presets) vs LeRobot's TD-MPC, in one run.

One update = world-model forward over H=5 subtrajectories (+ actor losses), backward, grad-norm
clip, Adam step and the EMA `update()`, at batch 256, for 64 px and 224 px images. Setup shared
by all three (TD-MPC takes a single camera): one RGB camera, 23-D proprioception, 6-D action.
Ours stacks 2 frames (the paper's default) and runs the frozen BC encoder on the same
random-shifted frames as the learned encoder (the BC critic's input, as the official code), and
times the engine's own update (`Learner.update`). Ends with key=value lines.

    python scripts/bench_update.py                 # full run (several minutes at 224 px)
    python scripts/bench_update.py --sizes 64      # one size
    python scripts/bench_update.py --smoke         # tiny sizes: checks the script, not the numbers
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch  # noqa: E402
from lerobot.configs.types import FeatureType, PolicyFeature  # noqa: E402
from lerobot.policies.tdmpc.configuration_tdmpc import TDMPCConfig  # noqa: E402
from lerobot.policies.tdmpc.modeling_tdmpc import TDMPCPolicy  # noqa: E402

from lerobot_modem.policy.presets import visual_features  # noqa: E402
from lerobot_modem.utils.bench import (  # noqa: E402
    interleaved_best_ms,
    print_keys,
    update_step,
    world_model_policy,
)

STATE, ACTION_DIM, HORIZON = 23, 6, 5


def ours(method: str, size: int, batch: int, smoke: bool):
    inputs, outputs = visual_features(("top",), size, False, STATE, ACTION_DIM)
    policy = world_model_policy(inputs, outputs, method, smoke)
    cfg = policy.config
    t_obs = len(cfg.observation_delta_indices)
    data = {k: torch.rand(batch, t_obs, *f.shape) for k, f in inputs.items()}
    data["action"] = torch.rand(batch, HORIZON, ACTION_DIM) * 2 - 1
    data["next.reward"] = (torch.rand(batch, HORIZON) > 0.5).float()
    return policy, data


def lerobot_tdmpc(size: int, batch: int):
    cfg = TDMPCConfig(
        input_features={
            "observation.image": PolicyFeature(FeatureType.VISUAL, (3, size, size)),
            "observation.state": PolicyFeature(FeatureType.STATE, (STATE,)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
        device="cpu",
        push_to_hub=False,
    )
    policy = TDMPCPolicy(cfg)
    policy.train()
    h = cfg.horizon
    data = {
        "observation.image": torch.rand(batch, h + 1, 3, size, size),
        "observation.state": torch.rand(batch, h + 1, STATE),
        "action": torch.rand(batch, h, ACTION_DIM) * 2 - 1,
        "next.reward": torch.rand(batch, h),
        "action_is_pad": torch.zeros(batch, h, dtype=torch.bool),
        "observation.state_is_pad": torch.zeros(batch, h + 1, dtype=torch.bool),
        "observation.image_is_pad": torch.zeros(batch, h + 1, dtype=torch.bool),
        "next.reward_is_pad": torch.zeros(batch, h, dtype=torch.bool),
        "index": torch.arange(batch),
    }
    return policy, data


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 224])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=4, help="rounds; each update keeps its best")
    parser.add_argument("--smoke", action="store_true", help="tiny sizes, to test the script itself")
    args = parser.parse_args()
    sizes, batch, reps = ([32], 4, 1) if args.smoke else (args.sizes, args.batch, args.repeats)

    keys: dict[str, float] = {}
    print(
        f"batch {batch}, H={HORIZON}, one RGB camera, state {STATE}, action {ACTION_DIM}, threads {torch.get_num_threads()}"
    )
    print(
        f"{'px':>4} {'modem_v2 ms':>12} {'modem_v1 ms':>12} {'TD-MPC ms':>10} {'v1 speedup':>11} {'v2 / v1':>8}"
    )
    for size in sizes:
        # The three updates are timed in turns, `reps` rounds, and each keeps its best round:
        # a ratio of two runs measured minutes apart on a shared machine means little.
        runs = {m: ours(m, size, batch, args.smoke) for m in ("modem_v2", "modem_v1")}
        runs["tdmpc"] = lerobot_tdmpc(max(size, 64) if args.smoke else size, batch)
        steps = {name: update_step(policy, data) for name, (policy, data) in runs.items()}
        times = interleaved_best_ms({name: (step, 1) for name, step in steps.items()}, rounds=reps, warmup=0)
        del runs, steps
        speedup = times["tdmpc"] / times["modem_v1"]
        extra = times["modem_v2"] / times["modem_v1"]
        print(
            f"{size:>4} {times['modem_v2']:>12.0f} {times['modem_v1']:>12.0f} {times['tdmpc']:>10.0f} {speedup:>10.2f}x {extra:>7.2f}x"
        )
        keys[f"update_ms_modem_v2_{size}"] = times["modem_v2"]
        keys[f"update_ms_modem_v1_{size}"] = times["modem_v1"]
        keys[f"lerobot_tdmpc_update_ms_{size}"] = times["tdmpc"]
        keys[f"speedup_modem_v1_vs_lerobot_{size}"] = speedup
        keys[f"modem_v2_over_v1_{size}"] = extra
    print(
        "modem_v2's extra cost over modem_v1 is its four extra actor-critic pairs (10 more critic heads "
        "and 4 more actors in the TD targets and actor losses); the encoders and world model are shared.\n"
    )
    print_keys(keys)


if __name__ == "__main__":
    main()
