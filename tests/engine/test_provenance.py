"""engine.provenance: the hash of what decides the numbers, the code version, the spec hash, and the
extra root attributes of a result file. Real files and a real git checkout; no mocks."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from engine import ENGINE_VERSION, provenance
from engine.results_io import REQUIRED_ATTRS, set_root_attrs, write_result

SPEC = {"name": "prov bulk", "geometry": {"type": "bulk", "box_aspect": [3, 1, 1]},
        "discretization": {"particles": 400, "seed": 4}}


def copy_engine(dest: Path) -> Path:
    """A copy of the engine package (sources and calibration table) at `dest/engine`."""
    target = dest / "engine"
    shutil.copytree(provenance.ENGINE_DIR, target, ignore=shutil.ignore_patterns("__pycache__"))
    return target


def fresh_hash(root: Path) -> str:
    provenance.numbers_hash.cache_clear()  # the hash is cached per process; a test edits files
    return provenance.numbers_hash(root)


def test_numbers_hash_follows_the_engine_sources_and_calibration_only(tmp_path: Path) -> None:
    root = copy_engine(tmp_path)
    base = fresh_hash(root)
    assert re.fullmatch(r"[0-9a-f]{64}", base)
    rel = {p.relative_to(root).as_posix() for p in provenance.numbers_files(root)}
    assert {"runner.py", "provenance.py", "data/calibration.json"} <= rel
    assert all(r.endswith(".py") or re.fullmatch(r"data/[^/]+\.json", r) for r in rel), rel
    assert any("/" in r and r.endswith(".py") for r in rel)  # subpackages (engine/routes/...) count

    # docs, a README beside or inside the package, bytecode: not what decides the numbers
    (tmp_path / "README.md").write_text("# docs only\n")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "spec.md").write_text("changed docs\n")
    (root / "NOTES.md").write_text("notes inside the package\n")
    (root / "__pycache__").mkdir(exist_ok=True)
    (root / "__pycache__" / "runner.cpython-311.pyc").write_bytes(b"\0bytecode")
    assert fresh_hash(root) == base

    # an engine source: a fresh hash; undone: the same hash again
    runner = root / "runner.py"
    original = runner.read_bytes()
    runner.write_bytes(original + b"\n# one more comment\n")
    changed = fresh_hash(root)
    assert changed != base
    runner.write_bytes(original)
    assert fresh_hash(root) == base

    # a new module, a module in a subpackage, the calibration table: each moves the hash
    (root / "new_kernel.py").write_text("X = 1\n")
    assert fresh_hash(root) not in (base, changed)
    (root / "new_kernel.py").unlink()
    assert fresh_hash(root) == base
    sub = next(p for p in sorted(root.rglob("*.py")) if p.parent != root)
    sub.write_bytes(sub.read_bytes() + b"\n")
    assert fresh_hash(root) != base
    provenance.numbers_hash.cache_clear()
    root2 = copy_engine(tmp_path / "second")
    table = root2 / "data" / "calibration.json"
    data = json.loads(table.read_text())
    base2 = fresh_hash(root2)
    data["generated"] = "another day"
    table.write_text(json.dumps(data))
    assert fresh_hash(root2) != base2


def test_the_hash_is_cached_until_cleared(tmp_path: Path) -> None:
    root = copy_engine(tmp_path)
    first = fresh_hash(root)
    (root / "runner.py").write_bytes((root / "runner.py").read_bytes() + b"\n")
    assert provenance.numbers_hash(root) == first  # a worker keys on the code it imported
    assert fresh_hash(root) != first


def test_code_key_and_code_version(tmp_path: Path) -> None:
    key = provenance.code_key()
    assert re.fullmatch(re.escape(ENGINE_VERSION) + r"\+[0-9a-f]{16}", key)
    assert len(key) <= 32  # the registry's engine_version column is String(32)
    cv = provenance.code_version()
    assert set(cv) == {"package", "numbers_hash", "key", "commit", "dirty"}
    assert cv["package"] == ENGINE_VERSION and cv["key"] == key and key.endswith(cv["numbers_hash"][:16])
    # this project is a git checkout: the commit is known
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=provenance.ENGINE_DIR.parent, capture_output=True,
                          text=True)
    if head.returncode == 0:
        assert cv["commit"] == head.stdout.strip() and isinstance(cv["dirty"], bool)
    # a copy outside any checkout: no commit, and no failure
    root = copy_engine(tmp_path / "plain")
    assert provenance.git_commit(root) == (None, None)
    assert provenance.code_version(root)["commit"] is None


def test_the_commit_is_that_of_the_checkout_the_engine_heads(tmp_path: Path) -> None:
    git = shutil.which("git")
    if git is None:
        pytest.skip("no git on this machine")

    def run(*args: str, cwd: Path) -> str:
        return subprocess.run([git, "-c", "user.name=t", "-c", "user.email=t@example.org", *args], cwd=cwd,
                              check=True, capture_output=True, text=True).stdout.strip()

    repo = tmp_path / "repo"
    repo.mkdir()
    run("init", "-q", cwd=repo)
    root = copy_engine(repo)
    (repo / "README.md").write_text("readme\n")
    run("add", "-A", cwd=repo)
    run("commit", "-q", "-m", "engine", cwd=repo)
    sha = run("rev-parse", "HEAD", cwd=repo)
    assert provenance.git_commit(root) == (sha, False)
    # a docs change leaves the engine clean; an engine change makes it dirty (fresh process cache)
    (repo / "README.md").write_text("changed\n")
    provenance._git_state.cache_clear()
    assert provenance.git_commit(root) == (sha, False)
    (root / "runner.py").write_bytes((root / "runner.py").read_bytes() + b"\n")
    provenance._git_state.cache_clear()
    assert provenance.git_commit(root) == (sha, True)
    # an engine that is not at the top of the repository around it (a virtualenv in a project):
    # that repository's commit is not the engine's
    nested = copy_engine(repo / "venv" / "site-packages")
    assert provenance.git_commit(nested) == (None, None)


def test_spec_hash_is_the_canonical_spec_without_name() -> None:
    h = provenance.spec_hash(SPEC)
    assert re.fullmatch(r"[0-9a-f]{64}", h)
    assert provenance.spec_hash({**SPEC, "name": "another name"}) == h
    assert provenance.spec_hash({**SPEC, "friction": 0.5}) == h  # the default, filled
    assert provenance.spec_hash({**SPEC, "friction": 0.4}) != h
    assert provenance.spec_hash({**SPEC, "discretization": {"particles": 400, "seed": 5}}) != h


def test_libraries_threads_and_the_provenance_keys() -> None:
    libs = provenance.libraries()
    assert set(provenance.LIBRARIES) <= set(libs)
    for name in ("numpy", "numba", "scipy", "pyamg", "h5py"):
        assert isinstance(libs[name], str) and libs[name][0].isdigit(), (name, libs[name])
    assert libs["numpy"] == np.__version__
    assert provenance.thread_count(3) == 3 and provenance.thread_count() >= 1
    prov = provenance.provenance(SPEC, threads=2)
    assert tuple(prov) == provenance.KEYS
    assert prov["threads"] == 2 and prov["host"] and prov["spec_hash"] == provenance.spec_hash(SPEC)
    summary = {"particles": 400}
    assert provenance.stamp(summary, SPEC, threads=2) is summary and summary["code_version"] == prov["code_version"]
    attrs = provenance.hdf5_attrs(prov)
    assert json.loads(attrs["code_version"]) == prov["code_version"] and json.loads(attrs["libraries"]) == libs
    assert attrs["threads"] == 2 and attrs["spec_hash"] == prov["spec_hash"]


def test_the_module_is_light_and_reads_the_thread_count_from_the_environment() -> None:
    code = ("import sys, json; from engine import provenance as p; "
            "d = p.provenance({'name': 'x', 'geometry': {'type': 'bulk'}}); "
            "print(json.dumps([d['threads'], 'numba' in sys.modules, 'numpy' in sys.modules, 'h5py' in sys.modules]))")
    env = dict(os.environ, NUMBA_NUM_THREADS="3")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=provenance.ENGINE_DIR.parent, env=env).stdout
    assert json.loads(out) == [3, False, False, False]


def _write(path: Path, **kw) -> Path:
    return write_result(path, spec=SPEC, summary={"x": 1}, curves={}, particles={}, bonds={},
                        status="succeeded", engine_version=ENGINE_VERSION, **kw)


def test_extra_root_attributes_never_replace_the_required_ones(tmp_path: Path) -> None:
    attrs = provenance.hdf5_attrs(provenance.provenance(SPEC))
    _write(tmp_path / "a.h5", attrs=attrs)
    _write(tmp_path / "b.h5")
    set_root_attrs(tmp_path / "b.h5", attrs)
    for name in ("a.h5", "b.h5"):
        with h5py.File(tmp_path / name, "r") as f:
            assert set(REQUIRED_ATTRS) | set(provenance.KEYS) <= set(f.attrs)
            assert json.loads(f.attrs["code_version"])["key"] == provenance.code_key()
            assert f.attrs["engine_version"] == ENGINE_VERSION and f.attrs["status"] == "succeeded"
    for bad in ({"status": "x"}, {"engine_version": "y"}):
        with pytest.raises(ValueError, match="required"):
            _write(tmp_path / "c.h5", attrs=bad)
        with pytest.raises(ValueError, match="required"):
            set_root_attrs(tmp_path / "b.h5", bad)
    assert not (tmp_path / "c.h5").exists()
