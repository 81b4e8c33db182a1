"""docker-compose.yml against the Compose specification schema (no Docker engine runs here), and the
lab-server properties the issue asks for."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = ROOT / "docker-compose.yml"


def test_compose_file_validates_against_the_compose_spec() -> None:
    exe = Path(sys.executable).with_name("check-jsonschema")
    out = subprocess.run([str(exe), "--builtin-schema", "vendor.compose-spec", str(COMPOSE)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "ok -- validation done" in out.stdout


def test_compose_services() -> None:
    c = yaml.safe_load(COMPOSE.read_text())
    s = c["services"]
    assert set(s) == {"redis", "postgres", "api", "worker"}
    cmd = " ".join(s["redis"]["command"])
    assert "--appendonly yes" in cmd and "--maxmemory-policy noeviction" in cmd
    for name in s:
        assert "healthcheck" in s[name], name
    w = s["worker"]
    assert "container_name" not in w and "ports" not in w  # --scale worker=N
    assert "data:/data" in w["volumes"] and "data:/data" in s["api"]["volumes"]
    assert s["api"]["environment"]["DATABASE_URL"].startswith("postgresql+psycopg://")
    assert w["environment"]["REDIS_URL"] == s["api"]["environment"]["REDIS_URL"]
    assert (ROOT / "Dockerfile").is_file()
