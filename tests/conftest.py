"""Shared fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "config"


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def cpm_yaml() -> str:
    return str(CONFIG / "cpm.yaml")


@pytest.fixture(scope="session")
def model(cpm_yaml):
    from cpmctl.model import load_model

    return load_model(cpm_yaml)


@pytest.fixture()
def clean_env(monkeypatch):
    """Environment without systemd variables leaking in from the developer's shell."""
    for var in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
        monkeypatch.delenv(var, raising=False)
    return os.environ


@pytest.fixture()
def no_leaked_links():
    """Fail a test that leaves a transport link open (as python-can's own test suite does for buses)."""
    from cpmctl.transport import Link

    before = set(map(id, Link.open_links()))
    yield
    leaked = [link for link in Link.open_links() if id(link) not in before]
    for link in leaked:
        link.close()
    assert not leaked, f"test left links open: {leaked}"
