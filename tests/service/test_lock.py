"""The locks agree with pyproject.toml's pins, hash every entry, and are what CI, `make env` and the
Docker image install (`make lock` makes them): requirements.lock the server extra (engine + API +
workers), requirements-dev.lock the dev extra (server + test tools), requirements-client.lock the base
install alone (the client), at the server lock's versions. Pure file parsing."""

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
CLIENT_LOCK = ROOT / "requirements-client.lock"
LOCKS = [LOCK, DEV_LOCK, CLIENT_LOCK]
LOCK_IDS = [p.name for p in LOCKS]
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
    """Name -> pinned version; the project's own extras (`nacrelab[engine]`) are expanded."""
    out = {}
    for text in requirements:
        req = Requirement(text)
        if canonicalize_name(req.name) == canonicalize_name(PYPROJECT["project"]["name"]):
            assert not req.specifier, f"the project's own extra is not pinned: {text}"
            for extra in sorted(req.extras):
                out.update(pins(EXTRAS[extra]))
            continue
        spec = list(req.specifier)
        assert len(spec) == 1 and spec[0].operator == "==", f"pyproject.toml pins exactly: {text}"
        out[canonicalize_name(req.name)] = spec[0].version
    return out


EXTRAS = PYPROJECT["project"]["optional-dependencies"]
BASE = pins(PYPROJECT["project"]["dependencies"])
ENGINE = pins(EXTRAS["engine"])
SERVER = pins(EXTRAS["server"])
DEV = pins(EXTRAS["dev"])
PEER = pins(EXTRAS["peer"])
#: what only the extras bring: none of it may be in the base install (numpy is pandas' too)
HEAVY = {"numba", "scipy", "pyamg", "h5py", "pydantic", "meshio", "fastapi", "uvicorn", "celery", "redis",
         "sqlalchemy", "alembic", "psycopg", "plotly", "pydantic-settings"}


def test_the_extras_nest_and_the_base_is_the_client() -> None:
    assert set(ENGINE) <= set(SERVER) <= set(DEV)  # server = engine + the service, dev = server + tools
    assert set(BASE) == {"httpx", "pandas", "tqdm"}
    assert HEAVY <= set(ENGINE) | set(SERVER) and not HEAVY & set(BASE)


@pytest.mark.parametrize(("lock", "wanted"), [(LOCK, {**BASE, **SERVER}), (DEV_LOCK, {**BASE, **DEV}),
                                              (CLIENT_LOCK, BASE)], ids=LOCK_IDS)
def test_every_pyproject_pin_is_locked_at_its_version_with_a_hash(lock: Path, wanted: dict[str, str]) -> None:
    entries = parse_lock(lock)
    missing = sorted(n for n in wanted if n not in entries)
    differ = sorted(f"{n}: pyproject {v}, lock {entries[n][0]}" for n, v in wanted.items()
                    if n in entries and entries[n][0] != v)
    assert not missing and not differ, (f"{lock.name} disagrees with pyproject.toml (run `make lock`): "
                                        f"missing {missing}, other versions {differ}")


@pytest.mark.parametrize("lock", LOCKS, ids=LOCK_IDS)
def test_every_locked_package_has_a_hash_and_the_build_backend_is_locked(lock: Path) -> None:
    entries = parse_lock(lock)
    assert len(entries) > len(BASE)  # the transitive dependencies too
    unhashed = sorted(n for n, (_, hashes) in entries.items() if hashes == 0)
    assert not unhashed, f"{lock.name}: no hash for {unhashed} (pip install --require-hashes refuses the file)"
    # `pip install --no-deps --no-build-isolation` builds the project with the locked setuptools
    for text in PYPROJECT["build-system"]["requires"]:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in entries and req.specifier.contains(entries[name][0]), f"{lock.name}: build {text}"


def test_the_peer_extra_stays_out_of_the_locks() -> None:
    for lock in LOCKS:
        assert not set(PEER) & set(parse_lock(lock)), lock.name


def test_the_client_lock_is_light_and_at_the_servers_versions() -> None:
    client, server = parse_lock(CLIENT_LOCK), parse_lock(LOCK)
    assert not HEAVY & set(client), sorted(HEAVY & set(client))
    # `make lock` compiles it constrained by requirements.lock: a package both hold is one version
    differ = sorted(f"{n}: client {v}, server {server[n][0]}" for n, (v, _) in client.items()
                    if n in server and server[n][0] != v)
    assert not differ and set(client) <= set(server) | {"setuptools", "wheel"}, (differ, set(client) - set(server))
    # the project itself is never a line of a lock (pip-compile writes a self-referring extra as
    # `nacrelab @ file:///<checkout>`, which --require-hashes refuses): only its comment may remain
    for lock in LOCKS:
        assert "nacrelab" not in parse_lock(lock) and "file://" not in lock.read_text(), lock.name


def test_ci_make_and_docker_install_from_the_locks() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    make = (ROOT / "Makefile").read_text()
    docker = (ROOT / "Dockerfile").read_text()
    # which lock is which extra: `make lock` compiles them so
    assert "--extra server -o $(LOCK) pyproject.toml" in make and "--extra dev -o $(DEV_LOCK) pyproject.toml" in make
    assert "-c $(LOCK) -o $(CLIENT_LOCK) pyproject.toml" in make and "lock-client:" in make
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
