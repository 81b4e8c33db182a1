"""`nacrelab worker-token add | list | revoke` on a registry of its own (`--data`): a token printed
once and never listed, the names refused with the value and the rule, the exit codes of
nacrelab/cmd_worker_token.py."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent / "nacrelab"


def run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "NACRELAB_DATA_DIR")}
    return subprocess.run([str(BIN), "worker-token", *args, "--data", str(tmp_path)], capture_output=True,
                          text=True, env=env, timeout=120)


def test_add_list_revoke(tmp_path: Path) -> None:
    r = run(tmp_path, "add", "cluster-a")
    assert r.returncode == 0, r.stderr
    token = r.stdout.strip()
    assert token.startswith("nlw_") and len(token) > 40
    again = run(tmp_path, "add", "cluster-a")
    assert again.returncode == 1
    assert "worker token 'cluster-a' already exists (revoke it first to replace it)" in again.stderr
    listed = run(tmp_path, "list", "--json")
    assert listed.returncode == 0, listed.stderr
    rows = json.loads(listed.stdout)
    assert [r["name"] for r in rows] == ["cluster-a"] and rows[0]["last_used"] is None
    assert token not in listed.stdout and token not in run(tmp_path, "list").stdout
    assert run(tmp_path, "revoke", "cluster-a").returncode == 0
    gone = run(tmp_path, "revoke", "cluster-a")
    assert (gone.returncode, gone.stderr.strip()) == (1, "nacrelab worker-token revoke: no worker token 'cluster-a'")
    assert json.loads(run(tmp_path, "list", "--json").stdout) == []


def test_a_bad_name_is_refused_with_the_value(tmp_path: Path) -> None:
    r = run(tmp_path, "add", "two words")
    assert r.returncode == 2
    assert "NAME: worker token name 'two words' is not allowed (1 to 100 letters, digits, '_.@-'" in r.stderr
