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
