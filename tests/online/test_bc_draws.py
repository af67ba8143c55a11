"""BC draws (online/bc_draws.py): the choice of pi_0 among BC policies from other seeds."""

import json

import numpy as np
import pytest
import torch

from lerobot_modem.online import bc_draws as draws_module
from lerobot_modem.online.bc_draws import BCDraws, bc_state, best_draw, load_bc_state, thompson_draw
from lerobot_modem.online.engine import train
from lerobot_modem.policy import ModemV2Policy
from lerobot_modem.policy.world_model import WorldModel
from tests.online.helpers import tiny_online_policy
from tests.online.test_engine import read_log, tiny


def tiny_model(seed: int) -> WorldModel:
    cfg = tiny_online_policy()
    cfg.input_features, cfg.output_features = _features()
    torch.manual_seed(seed)
    return WorldModel(cfg)


def _features():
    from lerobot_modem.policy.presets import visual_features

    return visual_features(cameras=("top",), image_size=32, depth=False, state_dim=5, action_dim=2)


def test_best_draw_is_the_best_posterior_mean_and_keeps_draw_0_without_evidence():
    assert best_draw([0, 0, 0], [0, 0, 0]) == 0
    # 1 of 1 (mean 2/3) beats 3 of 5 (4/7); 0 of 0 (1/2) loses to both
    assert best_draw([3, 1, 0], [5, 1, 0]) == 1
    assert best_draw([0, 4, 4], [6, 6, 6]) == 1  # a tie goes to the lower index


def test_thompson_sampling_mostly_plays_the_draw_with_the_better_record():
    rng = np.random.default_rng(0)
    picks = [thompson_draw([9, 1], [10, 10], rng) for _ in range(200)]
    assert 0.95 < np.mean(np.asarray(picks) == 0) <= 1.0
    picks = [thompson_draw([0, 0], [0, 0], rng) for _ in range(400)]  # no evidence: both
    assert 0.4 < np.mean(picks) < 0.6


def test_a_draws_bc_policy_is_loaded_and_the_rest_of_the_model_kept():
    model, other = tiny_model(0), tiny_model(1)
    learned_actor = model.pi1.weight[1:].clone()
    dynamics = model.dynamics[0].weight.clone()
    load_bc_state(model, bc_state(other))
    for name, value in bc_state(model).items():
        assert torch.equal(value, bc_state(other)[name]), name
    assert torch.equal(model.pi1.weight[1:], learned_actor)
    assert torch.equal(model.dynamics[0].weight, dynamics)
    assert not torch.equal(model.dynamics[0].weight, other.dynamics[0].weight)


def test_a_draw_of_another_configuration_is_refused():
    state = bc_state(tiny_model(0))
    with pytest.raises(ValueError, match="differ from the model's BC policy"):
        load_bc_state(tiny_model(0), {k: v for k, v in state.items() if not k.startswith("pi3.")})
    state["pi1.weight"] = state["pi1.weight"][..., :3]
    with pytest.raises(ValueError, match=r"pi1.weight has shape"):
        load_bc_state(tiny_model(0), state)


def test_draws_round_trip_and_refuse_a_foreign_checkpoint():
    model = tiny_model(0)
    draws = BCDraws(seeds=[1, 2], states=[bc_state(model), bc_state(tiny_model(1))])
    draws.start_episode(model, np.random.default_rng(0))
    draws.record(True, 3.0)
    again = BCDraws.from_state_dict(draws.state_dict())
    assert again.summary() == draws.summary() and again.acting == draws.acting
    with pytest.raises(ValueError, match="not a BC-draws checkpoint"):
        BCDraws.from_state_dict({"seeds": [1]})
    with pytest.raises(ValueError, match="3 entries for 2 draws"):
        BCDraws(seeds=[1, 2], states=draws.states, episodes=[0, 0, 0])


@pytest.mark.slow
def test_seeding_chooses_pi_0_among_the_draws_and_the_run_keeps_it(tmp_path, monkeypatch):
    seen = {}
    choose = BCDraws.choose

    def spy(self, model):
        seen["states"], seen["record"] = list(self.states), (list(self.successes), list(self.episodes))
        return choose(self, model)

    monkeypatch.setattr(BCDraws, "choose", spy)
    monkeypatch.setattr(draws_module, "best_draw", lambda successes, episodes: 2)
    one = train(tiny(tmp_path / "one", total=150))
    three = train(tiny(tmp_path / "three", total=150, bc_draws=3))
    # draw 0 is the run's own BC policy: the first evaluation is the same as with one draw
    evals = [json.loads((tmp_path / name / "eval_log.json").read_text())[0] for name in ("one", "three")]
    assert evals[0]["success_rate"] == evals[1]["success_rate"]
    assert evals[0]["violations_total"] == evals[1]["violations_total"]
    assert one["state"].updates + 2 * 5 == three["state"].updates  # two more BC phases of 5 steps
    states = seen["states"]
    assert len(states) == 3 and not torch.equal(states[0]["pi3.weight"], states[1]["pi3.weight"])
    # every seeding episode acted with a draw and was counted for it
    rows = read_log(tmp_path / "three")
    seeding = rows[:2]  # (the second is logged after the switch to online)
    record = json.loads((tmp_path / "three" / "bc_draws.json").read_text())
    assert sum(record["episodes"]) == 2 == len(seeding) and record["chosen"] == 2
    assert sorted(int(r["bc_draw"]) for r in seeding) == sorted(
        i for i, n in enumerate(record["episodes"]) for _ in range(n)
    )
    assert all(r["bc_draw"] == "" for r in rows[2:])
    # the chosen draw is pi_0 for the rest of the run: the final checkpoint's BC policy is it
    final = ModemV2Policy.from_pretrained(tmp_path / "three" / "checkpoints" / "last" / "pretrained_model")
    for name, value in bc_state(final.model).items():
        assert torch.allclose(value, states[2][name]), name
    # and the learned actors started from it (they moved only by the online updates since)
    assert not torch.equal(final.model.pi3.weight[1:2], states[0]["pi3.weight"])


@pytest.mark.slow
def test_a_run_stopped_while_seeding_resumes_the_draws_tally(tmp_path):
    out = tmp_path / "run"
    train(tiny(out, total=50, bc_draws=2))  # one seeding episode, then a checkpoint
    assert not (out / "bc_draws.json").exists()
    train(tiny(out, total=150, bc_draws=2, resume=True))
    record = json.loads((out / "bc_draws.json").read_text())
    assert sum(record["episodes"]) == 2


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (dict(bc_draws=0), "bc_draws: expected an int >= 1"),
        (dict(bc_draws=True), "bc_draws: expected an int >= 1"),
    ],
)
def test_bad_bc_draws_are_refused(tmp_path, overrides, match):
    with pytest.raises(ValueError, match=match):
        train(tiny(tmp_path / "run", **overrides))


def test_draws_without_seeding_episodes_are_refused(tmp_path):
    cfg = tiny(tmp_path / "run", bc_draws=2)
    cfg.policy.seed_steps = 0
    with pytest.raises(ValueError, match="seed_steps is 0"):
        train(cfg)
