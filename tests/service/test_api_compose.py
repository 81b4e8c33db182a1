"""docker-compose.yml against the Compose specification schema (no Docker engine runs here), and the
lab-server properties the issue asks for."""

from __future__ import annotations

import re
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
    assert set(s) == {"proxy", "redis", "postgres", "api", "worker"}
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


def test_only_the_tls_proxy_is_published() -> None:
    """443 (and 80, which Caddy answers only with a redirect to https) on the proxy; the API, Redis and
    PostgreSQL publish nothing, so plain HTTP reaches the API from the compose network alone."""
    c = yaml.safe_load(COMPOSE.read_text())
    s = c["services"]
    published = {name: svc["ports"] for name, svc in s.items() if svc.get("ports")}
    assert published == {"proxy": ["443:443", "80:80"]}
    assert re.fullmatch(r"caddy:\d+\.\d+\.\d+(-alpine)?", s["proxy"]["image"])  # a pinned release
    assert "./deploy/Caddyfile:/etc/caddy/Caddyfile:ro" in s["proxy"]["volumes"]
    caddyfile = (ROOT / "deploy" / "Caddyfile").read_text()
    assert "reverse_proxy api:8000" in caddyfile and "tls {$NACRELAB_TLS:internal}" in caddyfile
    assert "--proxy-headers" in s["api"]["command"]


def test_passwords_come_from_compose_secrets() -> None:
    c = yaml.safe_load(COMPOSE.read_text())
    s, secrets = c["services"], c["secrets"]
    assert set(secrets) == {"postgres_password", "redis_password"}
    for name, secret in secrets.items():
        assert secret["file"].endswith(f"/{name}")  # file-based, in the git-ignored secrets/ folder
    for path in ("secrets/postgres_password", "secrets/redis_password", ".env"):
        ignored = subprocess.run(["git", "check-ignore", "-q", path], cwd=ROOT)
        assert ignored.returncode == 0, f"{path} must be ignored by git"
    assert (ROOT / ".env.example").is_file() and (ROOT / "secrets" / "README.md").is_file()

    pg = s["postgres"]
    assert "POSTGRES_PASSWORD" not in pg["environment"]
    assert pg["environment"]["POSTGRES_PASSWORD_FILE"] == "/run/secrets/postgres_password"
    assert pg["secrets"] == ["postgres_password"]
    redis = s["redis"]
    assert redis["secrets"] == ["redis_password"]
    assert "requirepass" in " ".join(redis["command"]) and "/run/secrets/redis_password" in " ".join(redis["command"])
    assert "REDISCLI_AUTH" in redis["healthcheck"]["test"][1]
    for name in ("api", "worker"):
        env = s[name]["environment"]
        assert env["REDIS_PASSWORD_FILE"] == "/run/secrets/redis_password" and "redis_password" in s[name]["secrets"]
        for var in ("REDIS_URL", "DATABASE_URL"):  # no password written into a URL
            userinfo = env.get(var, "//").split("//", 1)[1].split("/", 1)[0].rpartition("@")[0]
            assert ":" not in userinfo, (name, var)
    assert s["api"]["environment"]["DATABASE_PASSWORD_FILE"] == "/run/secrets/postgres_password"
    assert "postgres_password" in s["api"]["secrets"]
    assert "postgres_password" not in s["worker"]["secrets"]  # the workers do not use the database

