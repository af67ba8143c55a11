"""`--checkpoints.push_to_hub`: the online policy goes to a model repo with its card, in the
background, and loads back from the hub as lerobot-eval loads it (through tests/online/fake_hub.py)."""

import httpx
import pytest
import torch
from lerobot.policies.factory import make_pre_post_processors

from lerobot_modem.online.config import CheckpointHubConfig
from lerobot_modem.online.engine import train
from lerobot_modem.policy import ModemV2Policy
from tests.online.conftest import fake_hub  # noqa: F401  (fixture)
from tests.online.test_engine import tiny

REPO = "user/modem_planar_push_online"


@pytest.mark.slow
def test_checkpoints_are_pushed_with_a_card_and_load_from_the_hub(tmp_path, fake_hub):  # noqa: F811
    fake_hub.fail("create_repo", httpx.ConnectError)  # the first push fails: retried, the run never waits
    out = tmp_path / "run"
    hub = CheckpointHubConfig(push_to_hub=True, repo_id=REPO, push_every=1)
    result = train(tiny(out, total=150, checkpoints=hub))
    sync = result["model_sync"]
    assert fake_hub.injected == 1 and sync.failures == 1 and sync.pushed == 2  # after the fit, the end
    files = fake_hub.files(REPO, "model")
    local = (out / "checkpoints" / "last" / "pretrained_model").resolve()
    assert {p.name for p in local.iterdir()} | {"README.md"} == set(files)
    assert all(files[p.name] == p.read_bytes() for p in local.iterdir())  # the final checkpoint
    card = files["README.md"].decode()
    assert card.startswith("---\nlibrary_name: lerobot\n")
    for fact in ("modem_planar_push", "`modem_v2`", "**150 env steps**", "last evaluation | success", REPO):
        assert fact in card, fact
    # what lerobot-eval --policy.path=<repo> does: the policy and its processors from the hub
    loaded = ModemV2Policy.from_pretrained(REPO)
    assert int(loaded.env_step) == 150
    for name, p in result["policy"].state_dict().items():
        assert torch.equal(p, loaded.state_dict()[name]), name
    pre, post = make_pre_post_processors(loaded.config, pretrained_path=REPO)
    assert pre is not None and post is not None


def test_pushing_checkpoints_needs_a_hub_repo_id(tmp_path):
    for repo_id in (None, "local/run", "noslash"):
        cfg = tiny(tmp_path / "run", checkpoints=CheckpointHubConfig(push_to_hub=True, repo_id=repo_id))
        with pytest.raises(ValueError, match="checkpoints.repo_id: --checkpoints.push_to_hub=true needs"):
            cfg.validate()


@pytest.mark.slow
def test_a_failed_checkpoint_push_never_stops_the_run(tmp_path, fake_hub):  # noqa: F811
    """The hub is down for good: the run finishes, with its checkpoints on disk."""
    fake_hub.fail("create_repo", httpx.ConnectError, times=10**6)
    out = tmp_path / "run"
    hub = CheckpointHubConfig(push_to_hub=True, repo_id=REPO, final_push_timeout_s=1.0)
    result = train(tiny(out, total=100, checkpoints=hub))
    assert result["model_sync"].pushed == 0 and (out / "checkpoints" / "last" / "pretrained_model").is_dir()
