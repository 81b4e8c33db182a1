"""The base install (`pip install nacrelab`, no extra) is the light client, and is enough for it.

The wheel of this checkout is built (from a copy of its files, so the checkout gains no build
folder) and installed into a virtual environment of its own: the base dependencies from
requirements-client.lock (pinned, hashed: `pip install --require-hashes`; `make lock-client`
regenerates it), then the wheel with `--no-deps`, then `pip check` proves that the lock holds every
base requirement. The environment (one per lock content, under the test data directory, reused when
present; the wheel is reinstalled each run) has no Numba, SciPy, FastAPI or Celery; in it
`nacrelab.client` imports, the wheel's `py.typed` markers are installed, `nacrelab --version` works,
a command that needs an extra exits 2 with one line naming it, and a small job runs through `Client`
(and the job commands) against the real service: the API (uvicorn), one Celery worker and a private
redis-server, as in the other service tests.

Installing needs the package index (the first run only): when it cannot be reached the test fails
and says so (no skip).
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from harness import PY, ROOT, Service, bulk_spec, index_only_env, kept_data_dir, service_on_own_redis
from packaging.utils import canonicalize_name
from test_lock import CLIENT_LOCK, parse_lock

e2e = pytest.mark.e2e
SCRIPT = Path(__file__).resolve().parent / "light_client" / "run_job.py"
JOB_TIMEOUT_S = 300.0  # a 300-particle job: seconds once the Numba kernels are cached
#: importable only with an extra (the engine's and the service's libraries, and their kin)
ABSENT = ("numba", "scipy", "pyamg", "h5py", "pydantic", "meshio", "fastapi", "uvicorn", "celery", "redis",
          "sqlalchemy", "alembic", "psycopg", "plotly", "pydantic_settings")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel of the working tree (tracked files and new ones git does not ignore)."""
    files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                           capture_output=True, text=True, check=True, timeout=60).stdout.split("\0")
    src = tmp_path_factory.mktemp("wheel-src")
    for name in filter(None, files):
        if (ROOT / name).is_file():  # a file deleted but not yet staged is listed too
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([PY, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(out), str(src)],
                       capture_output=True, text=True, timeout=300, env=index_only_env())
    built = sorted(out.glob("nacrelab-*.whl"))
    assert r.returncode == 0 and len(built) == 1, r.stdout[-2000:] + r.stderr[-4000:]
    return built[0]


@pytest.fixture(scope="module")
def venv(wheel: Path) -> Path:
    """The environment: the lock's packages (made once per lock content), this run's wheel."""
    digest = hashlib.sha256(CLIENT_LOCK.read_bytes()).hexdigest()[:16]
    venv = kept_data_dir() / "light-client" / f"venv-{digest}"
    py = venv / "bin" / "python"
    if not (venv / ".installed").is_file():
        shutil.rmtree(venv, ignore_errors=True)  # a half-made one from an interrupted run
        subprocess.run([PY, "-m", "venv", str(venv)], check=True, timeout=120)
        pip = subprocess.run([str(py), "-m", "pip", "install", "-q", "--require-hashes", "-r", str(CLIENT_LOCK)],
                             capture_output=True, text=True, timeout=900, env=index_only_env())
        if pip.returncode != 0:
            pytest.fail(f"could not install {CLIENT_LOCK.name} into {venv} (is the package index reachable?):\n"
                        f"{pip.stdout[-2000:]}\n{pip.stderr[-4000:]}")
        (venv / ".installed").write_text(digest + "\n")
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", str(wheel)],
                       capture_output=True, text=True, timeout=300, env=index_only_env())
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    return venv


def run(venv: Path, *args: str, cwd: Path, **env: str) -> subprocess.CompletedProcess[str]:
    """A program of the environment, outside the checkout (nothing of it on the path)."""
    full = {**index_only_env(), **env}
    return subprocess.run([str(venv / "bin" / args[0]), *args[1:]], capture_output=True, text=True, timeout=600,
                          cwd=cwd, env=full)


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    with service_on_own_redis(tmp_path_factory.mktemp("light-client"), users=("alice",)) as svc:
        yield svc


def test_the_base_install_is_the_lock_and_holds_no_engine_and_no_service(venv: Path, wheel: Path,
                                                                          tmp_path: Path) -> None:
    r = run(venv, "python", "-m", "pip", "check", cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr  # every requirement of the wheel's base is installed
    listed = json.loads(run(venv, "python", "-m", "pip", "list", "--format", "json", cwd=tmp_path).stdout)
    installed = {canonicalize_name(d["name"]) for d in listed} - {"pip", "nacrelab"}
    assert installed == set(parse_lock(CLIENT_LOCK)), installed ^ set(parse_lock(CLIENT_LOCK))

    code = ("import importlib.util, json, sys; import nacrelab.client, nacrelab.cli; "
            f"print(json.dumps({{'found': [m for m in {ABSENT!r} if importlib.util.find_spec(m)], "
            "'file': nacrelab.client.__file__, 'loaded': sorted({m.split('.')[0] for m in sys.modules})}))")
    r = run(venv, "python", "-c", code, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    got = json.loads(r.stdout)
    assert got["found"] == [], got["found"]  # numba, scipy, fastapi, celery, ... are not importable
    assert Path(got["file"]).is_relative_to(venv) and not Path(got["file"]).is_relative_to(ROOT / "nacrelab")
    assert not {"numpy", "pandas", "tqdm", "engine", "backend", "worker"} & set(got["loaded"]), got["loaded"]

    # PEP 561: the packages a client imports are marked typed, in the wheel and once installed
    names = zipfile.ZipFile(wheel).namelist()
    assert {"nacrelab/py.typed", "contract/py.typed"} <= set(names)
    site = Path(got["file"]).parents[1]
    assert (site / "nacrelab" / "py.typed").is_file() and (site / "contract" / "py.typed").is_file()
    size = sum(p.stat().st_size for p in site.rglob("*") if p.is_file())
    print(f"base install: {len(installed)} distributions, site-packages {size / 2**20:.0f} MiB")


def test_the_commands_of_the_base_install(venv: Path, tmp_path: Path) -> None:
    from engine import __version__, provenance

    data = {"NACRELAB_DATA_DIR": str(tmp_path / "data")}
    r = run(venv, "nacrelab", "--version", cwd=tmp_path, **data)
    # the wheel's engine sources are the checkout's: the same code key (no commit: not a checkout)
    assert (r.returncode, r.stdout, r.stderr) == (0, f"nacrelab {__version__} (code_version {provenance.code_key()})\n",
                                                  ""), r.stderr
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(bulk_spec(300)))
    cases = [(("simulate", str(spec), "-o", str(tmp_path / "r.h5")), "engine"), (("worker",), "server"),
             (("serve", "--port", "1"), "server"), (("user", "add", "x"), "server"), (("verify",), "server")]
    for args, extra in cases:
        r = run(venv, "nacrelab", *args, cwd=tmp_path, **data)
        assert (r.returncode, r.stdout) == (2, ""), (args, r.stdout, r.stderr)
        line = re.fullmatch(rf"nacrelab {args[0]}: needs the {extra} extra \(not installed: numba, scipy, pyamg, "
                            rf"h5py(?: and \d+ more)?\): pip install \"nacrelab\[{extra}\]\"\n", r.stderr)
        assert line is not None, (args, r.stderr)  # one line, no traceback
    assert not (tmp_path / "r.h5").exists()


@e2e
def test_a_small_job_through_the_client_of_the_base_install(venv: Path, service: Service, tmp_path: Path) -> None:
    spec = bulk_spec(300, seed=81, name="light client")
    r = run(venv, "python", str(SCRIPT), service.base, service.tokens["alice"], json.dumps(spec), str(tmp_path),
            str(JOB_TIMEOUT_S), cwd=tmp_path)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    assert r.returncode == 0 and lines, r.stdout[-3000:] + r.stderr[-4000:] + service.logs()
    out = json.loads(lines[-1].removeprefix("RESULT "))
    assert Path(out["client_file"]).is_relative_to(venv)
    assert out["status"] == "succeeded", (out, service.logs())
    assert out["sigma_max"] > 0 and out["particles"] > 250
    assert out["curves_type"] == "DataFrame" and out["curves_rows"] > 5
    assert out["curves_columns"][:2] == ["strain", "stress_xx"]
    assert out["download"] == str(tmp_path / f"{out['job_id']}.h5") and out["download_bytes"] > 10_000
    assert out["refused"] == [{"field": "discretization.particles", "value": 3}]
    assert out["loaded"] == [], out["loaded"]  # pandas and tqdm, never the engine's or the service's libraries
    assert "100%" in r.stderr  # the tqdm bar

    env = {"NACRELAB_URL": service.base, "NACRELAB_TOKEN": service.tokens["alice"]}
    r = run(venv, "nacrelab", "show", out["job_id"], cwd=tmp_path, **env)
    assert r.returncode == 0 and r.stdout.splitlines()[0] == f"job {out['job_id']}: succeeded", r.stderr
    r = run(venv, "nacrelab", "download", out["job_id"], "--format", "csv", "-o", str(tmp_path), cwd=tmp_path, **env)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / f"{out['job_id']}-curves.csv").read_text().startswith("direction,index,strain,stress_xx")


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v", "-s"]))
