"""Fixtures of the online tests."""

import pytest

from tests.online.fake_hub import FakeHub


@pytest.fixture
def fake_hub(tmp_path, monkeypatch):
    """huggingface_hub's HTTP client talks to an in-process fake of the hub (tests/online/fake_hub.py);
    everything above the transport, LeRobot's push_to_hub included, is the real code."""
    hub = FakeHub(tmp_path / "remote")
    with hub.serving(monkeypatch):
        yield hub
    assert hub.unexpected == [], "the push path made requests the fake hub does not serve"
