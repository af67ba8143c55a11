"""`--wandb.enable=true` on the online engine logs as lerobot-train does (LeRobot's WandBLogger),
checked from the records of an offline run."""

import json

import pytest
from lerobot.configs.default import WandBConfig

from lerobot_modem.online.engine import train
from tests.online.test_engine import tiny

pytestmark = pytest.mark.slow


def offline_records(out) -> dict:
    """History rows, artifact names and the run record of the one offline run under `out`."""
    from wandb.proto import wandb_internal_pb2
    from wandb.sdk.internal import datastore

    (path,) = (out / "wandb").glob("offline-run-*/run-*.wandb")
    store = datastore.DataStore()
    store.open_for_scan(str(path))
    found = {"history": [], "artifacts": [], "run": None}
    while (data := store.scan_data()) is not None:
        record = wandb_internal_pb2.Record()
        record.ParseFromString(data)
        kind = record.WhichOneof("record_type")
        if kind == "history":
            found["history"].append(
                {(i.key or "/".join(i.nested_key)): json.loads(i.value_json) for i in record.history.item}
            )
        elif kind == "artifact":
            found["artifacts"].append(record.artifact.name)
        elif kind == "run":
            found["run"] = record.run
    return found


def test_an_offline_run_logs_train_and_eval_metrics_config_and_checkpoints(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_ERROR_REPORTING", "false")  # no error reports leave the machine
    out = tmp_path / "run"
    train(tiny(out, total=150, wandb=WandBConfig(enable=True, project="modem-test", mode="offline")))
    found = offline_records(out)
    run = found["run"]
    assert run.project == "modem-test" and run.display_name == "modem_v2_modem_planar_push"
    assert {"policy:modem_v2", "seed:1", "env:modem_planar_push"} <= set(run.tags)
    assert {"policy", "env", "demos", "replay"} <= {item.key for item in run.config.update}
    rows = found["history"]
    train_rows = [r for r in rows if "train/return" in r]
    eval_rows = [r for r in rows if "eval/success_rate" in r]
    assert len(train_rows) == 3 and [r["_step"] for r in train_rows] == [50, 100, 150]
    assert {"train/success", "train/violations", "train/violations_cumulative", "train/alpha"} <= set(
        train_rows[0]
    )
    assert "train/value_loss" in train_rows[-1]  # online updates ran after the initial fit
    assert [r["eval/env_step"] for r in eval_rows] == [0, 100, 150]
    assert {"eval/success_rate_official", "eval/violations_total", "eval/violations_torque"} <= set(
        eval_rows[0]
    )
    # one model artifact per checkpoint (save_freq=100: after the initial fit at 100 and at the end)
    assert [a.rsplit("-", 1)[1] for a in found["artifacts"]] == ["000000100", "000000150"]


def test_an_unknown_wandb_mode_is_refused(tmp_path):
    cfg = tiny(tmp_path / "run", wandb=WandBConfig(enable=True, mode="sometimes"))
    with pytest.raises(ValueError, match="wandb.mode: expected online, offline or disabled"):
        cfg.validate()


def test_wandb_settings_do_not_block_a_resume():
    """Turning logging on for a resumed run is allowed: wandb settings are not part of the run's
    config that a resume must match."""
    from lerobot_modem.online.engine import run_config_json

    a = tiny("/tmp/x")
    b = tiny("/tmp/x", wandb=WandBConfig(enable=True), job_name="again")
    assert run_config_json(a) == run_config_json(b)
