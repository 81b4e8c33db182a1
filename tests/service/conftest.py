"""Fixtures shared by the service tests that run their own processes (tests/service/harness.py)."""

from __future__ import annotations

import pytest
from harness import RedisServer


@pytest.fixture(scope="module")
def redis_server(tmp_path_factory: pytest.TempPathFactory):
    """A private Redis per test module (its own port and data folder), stopped after the module."""
    server = RedisServer(tmp_path_factory.mktemp("redis")).start()
    yield server
    server.stop()
