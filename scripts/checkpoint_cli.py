"""The command line, the loading and the acting modes shared by the checkpoint diagnostics in
scripts/ (`eval_branches.py`, `eval_violations.py`, `eval_failures.py`): a pretrained_model
folder, the env it was trained on, seeded episodes. It imports nothing heavy until a checkpoint is opened, so `--help` and argument
errors stay fast (importing lerobot_modem alone takes seconds)."""

from __future__ import annotations

import argparse

# A checkpoint's acting modes: the BC actor alone, the BC branch (alpha 0), the model branch
# (alpha 1), the alpha its schedule and gate give; `alpha_<a>` modes pin another alpha.
MODES = ("bc_actor", "bc_branch", "model_branch", "as_trained")


def fixed_alpha(mode: str) -> float | None:
    """The alpha of an `alpha_<a>` mode (None: not one, or a outside [0, 1])."""
    prefix, _, value = mode.partition("_")
    try:
        alpha = float(value)
    except ValueError:
        return None
    return alpha if prefix == "alpha" and 0.0 <= alpha <= 1.0 else None


def checkpoint_parser(
    doc: str, *, env_type: str, obs: str, episodes: int, seed: int
) -> argparse.ArgumentParser:
    """checkpoint, --env.type, --obs, --image-size, --episodes, --seed (with this script's defaults)."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint", help="a pretrained_model folder")
    parser.add_argument("--env.type", dest="env_type", default=env_type)
    parser.add_argument("--obs", default=obs, help="the env's obs_type the checkpoint was trained on")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--episodes", type=int, default=episodes)
    parser.add_argument("--seed", type=int, default=seed)
    return parser


def open_checkpoint(args: argparse.Namespace):
    """The env of `--env.type` / `--obs` / `--image-size`, and the checkpoint's policy (in eval mode)
    with its pre- and postprocessor: (env, policy, preprocessor, postprocessor)."""
    import gymnasium as gym
    from lerobot.envs.configs import EnvConfig
    from lerobot.policies.factory import make_pre_post_processors

    import lerobot_modem  # noqa: F401  (registers the env types and the policy)
    from lerobot_modem.policy import ModemV2Policy

    env_cfg = EnvConfig.get_choice_class(args.env_type)(obs_type=args.obs, image_size=args.image_size)
    env = gym.make(env_cfg.gym_id, **env_cfg.gym_kwargs)
    policy = ModemV2Policy.from_pretrained(args.checkpoint)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=args.checkpoint)
    return env, policy, pre, post


def pin_alpha(policy, alpha: float | None) -> None:
    """Make the checkpoint's policy act at `alpha` deterministic and exploring alike (None: the
    alpha its schedule and gate give). `eval_agency_alpha` pins only the deterministic mode;
    exploring, the planner acts at `policy.acting_alpha`, so that is pinned too."""
    policy.config.eval_agency_alpha = alpha
    policy.acting_alpha = alpha


def act_in_mode(policy, mode: str) -> None:
    """Make the checkpoint's policy act in `mode` (one of MODES or `alpha_<a>`): the planner off
    for the BC actor alone, the alpha pinned for the branches and `alpha_<a>`, the checkpoint's
    schedule for `as_trained`."""
    policy.config.use_planner = mode != "bc_actor"
    # None (bc_actor, as_trained): the checkpoint's schedule
    pin_alpha(policy, {"bc_branch": 0.0, "model_branch": 1.0}.get(mode, fixed_alpha(mode)))


def field_value(current, value: str):
    """`value` parsed as the type of the field's `current` value ('None' clears it; a field that
    is None takes a float). Booleans take true/false (bool('False') would be True)."""
    if value == "None":
        return None
    if isinstance(current, bool):
        words = {"true": True, "1": True, "false": False, "0": False}
        if value.lower() not in words:
            raise ValueError(f"expected true or false, got {value!r}")
        return words[value.lower()]
    return float(value) if current is None else type(current)(value)


def add_set_option(parser: argparse.ArgumentParser) -> None:
    """`--set FIELD=VALUE` (repeatable): override a field of the checkpoint's policy config."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a planner field of the checkpoint's config, e.g. --set bc_branch_min_ess=0.5",
    )


def apply_sets(parser: argparse.ArgumentParser, cfg, items: list[str]) -> None:
    """Apply `--set` items to the policy config `cfg`, printing each; a bad item is a usage error."""
    for item in items:
        name, _, value = item.partition("=")
        if not hasattr(cfg, name) or not value:
            parser.error(f"--set {item}: expected FIELD=VALUE with a field of ModemV2Config")
        try:
            setattr(cfg, name, field_value(getattr(cfg, name), value))
        except ValueError as error:
            parser.error(f"--set {item}: {error}")
        print(f"set {name}={getattr(cfg, name)!r}")
