"""The locks (requirements.lock: runtime; requirements-dev.lock: runtime + dev) agree with pyproject.toml's
pins, hash every entry, and are what CI, `make env` and the Docker image install (`make lock` makes them).
Pure file parsing."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
LOCK = ROOT / "requirements.lock"
DEV_LOCK = ROOT / "requirements-dev.lock"
ENTRY = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+?)(?:\s*;[^\\]*)?\s*\\?$")
HASH = re.compile(r"--hash=sha256:[0-9a-f]{64}\b")


def parse_lock(path: Path) -> dict[str, tuple[str, int]]:
    """`canonical name -> (version, number of sha256 hashes)` of a pip-compile lock."""
    entries: dict[str, tuple[str, int]] = {}
    current = None
    for line in path.read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if not line[0].isspace():
            m = ENTRY.match(line)
            assert m, f"{path.name}: not a pinned entry: {line!r}"
            current = canonicalize_name(m.group(1))
            assert current not in entries, f"{path.name}: {current} twice"
            entries[current] = (m.group(2), 0)
        else:
            assert current is not None, f"{path.name}: an option before any entry: {line!r}"
            version, hashes = entries[current]
            entries[current] = (version, hashes + len(HASH.findall(line)))
    return entries


def pins(requirements: list[str]) -> dict[str, str]:
    out = {}
    for text in requirements:
        req = Requirement(text)
        spec = list(req.specifier)
        assert len(spec) == 1 and spec[0].operator == "==", f"pyproject.toml pins exactly: {text}"
        out[canonicalize_name(req.name)] = spec[0].version
    return out


RUNTIME = pins(PYPROJECT["project"]["dependencies"])
DEV = pins(PYPROJECT["project"]["optional-dependencies"]["dev"])
PEER = pins(PYPROJECT["project"]["optional-dependencies"]["peer"])


@pytest.mark.parametrize(("lock", "wanted"), [(LOCK, RUNTIME), (DEV_LOCK, {**RUNTIME, **DEV})],
                         ids=["requirements.lock", "requirements-dev.lock"])
def test_every_pyproject_pin_is_locked_at_its_version_with_a_hash(lock: Path, wanted: dict[str, str]) -> None:
    entries = parse_lock(lock)
    missing = sorted(n for n in wanted if n not in entries)
    differ = sorted(f"{n}: pyproject {v}, lock {entries[n][0]}" for n, v in wanted.items()
                    if n in entries and entries[n][0] != v)
    assert not missing and not differ, (f"{lock.name} disagrees with pyproject.toml (run `make lock`): "
                                        f"missing {missing}, other versions {differ}")


@pytest.mark.parametrize("lock", [LOCK, DEV_LOCK], ids=["requirements.lock", "requirements-dev.lock"])
def test_every_locked_package_has_a_hash_and_the_build_backend_is_locked(lock: Path) -> None:
    entries = parse_lock(lock)
    assert len(entries) > len(RUNTIME)  # the transitive dependencies too
    unhashed = sorted(n for n, (_, hashes) in entries.items() if hashes == 0)
    assert not unhashed, f"{lock.name}: no hash for {unhashed} (pip install --require-hashes refuses the file)"
    # `pip install --no-deps --no-build-isolation` builds the project with the locked setuptools
    for text in PYPROJECT["build-system"]["requires"]:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in entries and req.specifier.contains(entries[name][0]), f"{lock.name}: build {text}"


def test_the_peer_extra_stays_out_of_the_locks() -> None:
    for lock in (LOCK, DEV_LOCK):
        assert not set(PEER) & set(parse_lock(lock)), lock.name


def test_ci_make_and_docker_install_from_the_locks() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    make = (ROOT / "Makefile").read_text()
    docker = (ROOT / "Dockerfile").read_text()
    assert "pip install -q --require-hashes -r requirements-dev.lock" in ci
    assert "--no-deps --no-build-isolation -e ." in ci and "make audit" in ci
    assert ci.index("make audit") < ci.index("\nmake test")
    assert "--require-hashes -r $(DEV_LOCK)" in make and "--no-deps --no-build-isolation -e ." in make
    assert "pip install --require-hashes -r requirements.lock" in docker
    assert "pip install --no-deps --no-build-isolation ." in docker
    for text in (ci, make, docker):  # no unlocked install of the extras any more
        assert ".[dev]" not in text and "pip install -q --upgrade pip" not in text


def test_audit_allowlist_entries_have_an_id_and_a_reason() -> None:
    for line in (ROOT / ".ci" / "audit-allowlist.txt").read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            vid, _, reason = line.partition(" ")
            assert re.fullmatch(r"(PYSEC|GHSA|CVE|OSV)-[\w-]+", vid), line
            assert len(reason.strip()) >= 10, f"{vid}: say why it is accepted"
