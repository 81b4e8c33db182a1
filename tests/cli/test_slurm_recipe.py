"""deploy/slurm/nacrelab-worker.sbatch, run by bash as Slurm would run it (its #SBATCH lines are
comments to bash), with a stand-in for `nacrelab` (NACRELAB_COMMAND) that records what it was given:
the thread count comes from SLURM_CPUS_PER_TASK, the secrets from the env file and never from the
command line, the worker is in remote mode on a private scratch directory, SIGTERM reaches it, and an
env file that others can read is refused."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECIPE = ROOT / "deploy" / "slurm" / "nacrelab-worker.sbatch"
TOKEN = "nlw_" + "x" * 43

FAKE = """import json, os, signal, sys, time
out = os.environ["FAKE_OUT"]
def stop(*_):
    open(out + ".term", "w").write("term")
    sys.exit(0)
signal.signal(signal.SIGTERM, stop)
json.dump({"argv": sys.argv[1:], "threads": os.environ.get("NUMBA_NUM_THREADS"),
           "data": os.environ.get("NACRELAB_DATA_DIR"), "token": os.environ.get("NACRELAB_WORKER_TOKEN"),
           "api": os.environ.get("NACRELAB_API_URL")}, open(out, "w"))
while True:
    time.sleep(0.05)
"""


def setup(tmp_path: Path, mode: int) -> dict[str, str]:
    env_file = tmp_path / "worker.env"
    env_file.write_text(f"REDIS_URL=redis://:pw@broker:6379/0\nNACRELAB_API_URL=https://api.example\n"
                        f"NACRELAB_WORKER_TOKEN={TOKEN}\n")
    env_file.chmod(mode)
    fake = tmp_path / "fake_nacrelab"
    fake.write_text(f"#!{sys.executable}\n{FAKE}")
    fake.chmod(0o755)
    return dict(os.environ, NACRELAB_WORKER_ENV=str(env_file), NACRELAB_COMMAND=str(fake),
                FAKE_OUT=str(tmp_path / "seen.json"), SLURM_CPUS_PER_TASK="3", SLURM_JOB_ID="42",
                TMPDIR=str(tmp_path))


def test_the_recipe_starts_a_remote_worker_and_passes_sigterm_on(tmp_path: Path) -> None:
    env = setup(tmp_path, 0o600)
    proc = subprocess.Popen(["bash", str(RECIPE)], env=env, stderr=subprocess.PIPE, text=True)
    seen_path = tmp_path / "seen.json"
    deadline = time.monotonic() + 20  # bash and a Python start: well under a second on an idle machine
    while not (seen_path.exists() and seen_path.stat().st_size) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.2)  # the trap is installed right after the worker starts
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    seen = json.loads(seen_path.read_text())
    assert seen["argv"][:4] == ["worker", "--remote", "--threads", "3"]
    assert seen["threads"] == "3"
    assert TOKEN not in " ".join(seen["argv"]) and seen["token"] == TOKEN  # by environment only
    assert seen["api"] == "https://api.example"
    scratch = Path(seen["data"])
    assert scratch == tmp_path / "nacrelab-worker-42" and (scratch.stat().st_mode & 0o777) == 0o700
    assert (tmp_path / "seen.json.term").exists(), err  # the worker got SIGTERM
    assert "SIGTERM: stopping the worker" in err


def test_an_env_file_others_can_read_is_refused(tmp_path: Path) -> None:
    env = setup(tmp_path, 0o644)
    r = subprocess.run(["bash", str(RECIPE)], env=env, capture_output=True, text=True, timeout=20)
    assert r.returncode == 2
    assert f"{tmp_path / 'worker.env'} is mode 644: others can read the worker token; run chmod 600" in r.stderr
    assert not (tmp_path / "seen.json").exists()
