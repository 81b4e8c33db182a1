"""Schema migrations of the registry (backend/migrations), on a real SQLite file and a real PostgreSQL.

- A registry written by the last release before migrations (its models, frozen in
  previous_release_models.py, and its `create_all`) is stamped and upgraded by every startup path
  (the API's lifespan, `nacrelab user add`, `nacrelab serve`'s admin token): every user, token, job,
  study and point is still there, row for row, and the API finds them.
- A fresh registry is created at head; a second upgrade does nothing.
- The baseline revision's schema is the last release's, and head's is the models' (so a model change
  without a migration fails here).
- Concurrent starts migrate once: a second process waits for the first one's lock; a failed
  migration leaves the registry as it was.
"""

from __future__ import annotations

import hashlib
import logging
import subprocess
import sys
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import previous_release_models as old
import pytest
from harness import wait_for
from sqlalchemy import Engine, inspect, select, text
from sqlalchemy.orm import Session
from test_api_support import ROOT, bulk, make_settings

from backend import migrations
from backend.core.config import Settings
from backend.db import Database, make_engine
from backend.models import Base

pytest_plugins = ["test_api_support"]  # the shared fixtures (db_url: SQLite file or PostgreSQL schema)

PREVIOUS_RELEASE_COMMIT = "f5effb0"
T0 = datetime(2026, 12, 1, 9, 0, tzinfo=UTC)


def token_of(name: str, n: int = 0) -> str:
    return f"nl_{name}_{n}_" + "x" * 20


# ---- a registry of the last release -----------------------------------------------------------------
def write_previous_release_registry(settings: Settings) -> dict[str, Any]:
    """What the last release left: its `create_all` (Database.create_all of f5effb0), filled with its ORM.

    Users alice (two tokens), bob and the admin root; jobs in every state, one running with progress;
    a study of alice whose points use two jobs of its own and one job it shares with alice's single run.
    """
    engine = make_engine(settings)  # the same engine setup (SQLite pragmas) as that release
    try:
        old.Base.metadata.create_all(engine)
        with Session(engine) as s:
            users = {name: old.User(name=name, is_admin=name == "root", created=T0)
                     for name in ("alice", "bob", "root")}
            users["bob"].max_particles = 50_000
            s.add_all(users.values())
            s.flush()
            for name, u in users.items():
                for n in range(2 if name == "alice" else 1):
                    s.add(old.Token(user_id=u.id, token_hash=hashlib.sha256(token_of(name, n).encode()).hexdigest(),
                                    created=T0))

            def job(owner: str, i: int, status: str, **kw: Any) -> old.Job:
                spec = bulk(seed=i, name=f"{owner} {i}")
                j = old.Job(owner_id=users[owner].id, name=spec["name"], status=status, spec=spec,
                            spec_hash=f"{i:064x}", engine_version="0.1.0+abc", particles=500,
                            dedupe_key=f"{users[owner].id}:0.1.0+abc:{i:064x}" if status != "failed" else None,
                            wall_time_limit_s=3600.0, created=T0 + timedelta(minutes=i), **kw)
                s.add(j)
                return j

            done = dict(started=T0, finished=T0 + timedelta(hours=1), wall_time_s=3600.0, attempts=1)
            jobs = [
                job("alice", 1, "succeeded", summary={"E": 3.1e11, "nu": 0.21, "regime": None}, **done),
                job("alice", 2, "queued"),
                job("alice", 3, "failed", error="engine: non-finite force", **done),
                job("bob", 4, "cancelled", cancel_requested=True, error="cancelled"),
                job("bob", 5, "running", attempts=2, started=T0, heartbeat_seen=T0, broker_epoch="e1",
                    task_id="t5", dispatched=T0, progress={"direction": "axial", "fraction": 0.4}),
                job("alice", 6, "succeeded", summary={"E": 3.0e11, "nu": 0.2, "regime": None}, **done),
                job("alice", 7, "queued"),
            ]
            s.flush()
            study = old.Study(owner_id=users["alice"].id, name="seeds", spec=bulk(), created=T0,
                              sweep={"discretization.seed": [1, 6, 7]})
            s.add(study)
            s.flush()
            for index, j in enumerate((jobs[0], jobs[5], jobs[6])):  # jobs[0] is alice's single run too
                s.add(old.StudyPoint(study_id=study.id, index=index, job_id=j.id,
                                     params={"discretization.seed": j.spec["discretization"]["seed"]}))
            s.commit()
            return {"users": {n: u.id for n, u in users.items()}, "study": study.id,
                    "jobs": {j.id: (j.owner.name, j.status) for j in jobs},
                    "points": [jobs[0].id, jobs[5].id, jobs[6].id]}
    finally:
        engine.dispose()


def rows(engine: Engine) -> dict[str, list[dict[str, Any]]]:
    """Every row of the last release's tables, in primary-key order."""
    with engine.connect() as c:
        return {t.name: [dict(r._mapping) for r in c.execute(select(t).order_by(*t.primary_key.columns))]
                for t in old.Base.metadata.sorted_tables}


def revision_of(engine: Engine) -> list[str]:
    """The rows of alembic_version (exactly one, the head, once migrated)."""
    with engine.connect() as c:
        if not inspect(c).has_table(migrations.VERSION_TABLE):
            return []
        return [r[0] for r in c.execute(text(f"SELECT version_num FROM {migrations.VERSION_TABLE}"))]


def schema_diff(engine: Engine, metadata) -> list[Any]:  # noqa: ANN001
    from alembic.autogenerate import compare_metadata
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as c:
        return compare_metadata(MigrationContext.configure(c, opts={"compare_type": True}), metadata)


def test_the_frozen_models_are_the_previous_release() -> None:
    """previous_release_models.py is f5effb0's backend/models.py, byte for byte below its header."""
    got = subprocess.run(["git", "show", f"{PREVIOUS_RELEASE_COMMIT}:backend/models.py"], cwd=ROOT,
                         capture_output=True, text=True)
    if got.returncode != 0:
        pytest.skip(f"no git history here ({got.stderr.strip()[:80]})")
    frozen = (Path(__file__).parent / "previous_release_models.py").read_text().split("\n\n", 1)[1]
    assert frozen == got.stdout


# ---- (a) the last release's registry, through every startup path ----------------------------------
def test_api_start_upgrades_the_previous_release_registry_and_finds_everything(
        tmp_path: Path, db_url: str | None, flushed_redis) -> None:  # noqa: ANN001
    from fastapi.testclient import TestClient

    from backend.main import create_app

    settings = make_settings(tmp_path, db_url)
    before = write_previous_release_registry(settings)
    engine = make_engine(settings)
    try:
        rows_before = rows(engine)
        assert revision_of(engine) == [] and len(rows_before["jobs"]) == 7 and len(rows_before["tokens"]) == 4
        with TestClient(create_app(settings), raise_server_exceptions=False) as client:  # the lifespan migrates
            assert revision_of(engine) == [migrations.head_revision()]
            assert rows(engine) == rows_before  # row for row, before any request touches them

            def get(path: str, user: str, n: int = 0) -> Any:
                r = client.get(f"/api/v1{path}", headers={"Authorization": f"Bearer {token_of(user, n)}"})
                assert r.status_code == 200, (path, user, r.text)
                return r.json()

            for user in ("alice", "bob", "root"):
                me = get("/me", user)
                assert (me["name"], me["is_admin"]) == (user, user == "root")
            assert get("/me", "alice", 1)["name"] == "alice"  # alice's second token too
            mine = {name: {j["id"]: (j["owner"], j["status"]) for j in get("/jobs", name)["data"]}
                    for name in ("alice", "bob", "root")}
            assert mine["root"] == before["jobs"]  # the admin sees every job
            for name in ("alice", "bob"):
                assert mine[name] == {i: v for i, v in before["jobs"].items() if v[0] == name}
            first = get(f"/jobs/{before['points'][0]}", "alice")
            assert first["summary"] == {"E": 3.1e11, "nu": 0.21, "regime": None} and first["wall_time_s"] == 3600.0
            assert first["spec"] == bulk(seed=1, name="alice 1")
            study = get(f"/studies/{before['study']}", "alice")
            assert [p["job_id"] for p in study["jobs"]] == before["points"]
            assert study["sweep"] == {"discretization.seed": [1, 6, 7]}
            assert [s["id"] for s in get("/studies", "root")["data"]] == [before["study"]]
            # and the upgraded registry takes new work
            r = client.post("/api/v1/jobs", json=bulk(seed=99), headers={"Authorization": f"Bearer {token_of('bob')}"})
            assert r.status_code == 202 and r.json()["deduplicated"] is False, r.text
            assert get("/jobs", "bob")["count"] == 3
    finally:
        engine.dispose()


def test_user_add_and_serve_upgrade_the_previous_release_registry(
        tmp_path: Path, db_url: str | None) -> None:
    from nacrelab.cmd_serve import admin_token

    settings = make_settings(tmp_path, db_url)
    write_previous_release_registry(settings)
    env = {"NACRELAB_DATA_DIR": str(settings.data), "REDIS_URL": str(settings.redis_url), "PATH": "/usr/bin:/bin"}
    if db_url:
        env["DATABASE_URL"] = db_url
    engine = make_engine(settings)
    try:
        rows_before = rows(engine)
        out = subprocess.run([sys.executable, "-m", "nacrelab.cli", "user", "add", "dave"], cwd=ROOT, env=env,
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        token = out.stdout.strip()
        assert token.startswith("nl_") and "\n" not in token  # nothing of the migration on stdout
        assert revision_of(engine) == [migrations.head_revision()]
        after = rows(engine)
        assert [u["name"] for u in after["users"]] == ["alice", "bob", "root", "dave"]
        assert {k: v for k, v in after.items() if k not in ("users", "tokens")} == \
               {k: v for k, v in rows_before.items() if k not in ("users", "tokens")}
        assert after["users"][:3] == rows_before["users"] and after["tokens"][:4] == rows_before["tokens"]
        # nacrelab serve's login token: the existing admin (root), on the now-migrated registry
        serve_token = admin_token(env)
        from backend.crud import authenticate

        with Session(engine) as s:
            assert authenticate(s, serve_token).name == "root" and authenticate(s, token).name == "dave"
            assert authenticate(s, token_of("alice", 1)).name == "alice"
        assert revision_of(engine) == [migrations.head_revision()]
    finally:
        engine.dispose()


def test_a_half_made_previous_registry_gets_its_missing_tables(tmp_path: Path, db_url: str | None) -> None:
    """That release's create_all, interrupted after two tables: the baseline adds the other three."""
    settings = make_settings(tmp_path, db_url)
    engine = make_engine(settings)
    try:
        old.Base.metadata.create_all(engine, tables=[old.User.__table__, old.Token.__table__])
        with Session(engine) as s:
            s.add(old.User(name="alice", created=T0))
            s.commit()
        Database(settings).migrate()
        assert revision_of(engine) == [migrations.head_revision()]
        assert schema_diff(engine, Base.metadata) == []
        assert [u["name"] for u in rows(engine)["users"]] == ["alice"]
    finally:
        engine.dispose()


# ---- (b), (c): a fresh registry; upgrading twice -------------------------------------------------
def test_fresh_registry_is_created_at_head_and_a_second_upgrade_does_nothing(
        tmp_path: Path, db_url: str | None, caplog: pytest.LogCaptureFixture) -> None:
    settings = make_settings(tmp_path, db_url)
    db = Database(settings)
    try:
        with caplog.at_level(logging.INFO, logger="alembic"):
            db.migrate()
        assert revision_of(db.engine) == [migrations.head_revision()]
        # the baseline's tables, the version table, and those of later revisions (0005: worker tokens)
        assert set(inspect(db.engine).get_table_names()) == migrations.BASELINE_TABLES | {"alembic_version",
                                                                                           "worker_tokens"}
        assert any("Running upgrade  -> 0001_baseline" in r.getMessage() for r in caplog.records)
        with db.session() as s:
            from backend.crud import create_user

            create_user(s, "alice")
        before = rows(db.engine)
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="alembic"):
            db.migrate()
            db.migrate()
        assert not [r.getMessage() for r in caplog.records if "Running" in r.getMessage()]
        assert revision_of(db.engine) == [migrations.head_revision()] and rows(db.engine) == before
    finally:
        db.dispose()


# ---- the schema: baseline = the last release's, head = the models' ------------------------------
def test_baseline_is_the_previous_release_schema_and_head_is_the_models(tmp_path: Path, db_url: str | None) -> None:
    settings = make_settings(tmp_path, db_url)
    engine = make_engine(settings)
    try:
        migrations.upgrade(engine, migrations.BASELINE)
        assert revision_of(engine) == [migrations.BASELINE]
        assert schema_diff(engine, old.Base.metadata) == []
        migrations.upgrade(engine)
        # a model change without a revision fails here: `python -m backend.migrations revision "..."`
        assert schema_diff(engine, Base.metadata) == [], "backend/models.py differs from the migrations' head"
    finally:
        engine.dispose()


ACCOUNTS = "0002_accounts"


def test_a_0001_registry_upgrades_to_0002_with_its_users_and_tokens(tmp_path: Path, db_url: str | None) -> None:
    """Revision 0002 (accounts: users.disabled, users.last_used, tokens.expires, tokens.label) on a
    registry at 0001 full of the last release's rows: every row stays, every user is enabled and
    never seen, every token is unexpired and unlabelled (so it still works), and its downgrade gives
    back the 0001 schema with the same rows."""
    from alembic import command

    from backend.crud import authenticate

    settings = make_settings(tmp_path, db_url)
    engine = make_engine(settings)
    try:
        migrations.upgrade(engine, migrations.BASELINE)
        write_previous_release_registry(settings)  # its create_all finds the tables there: rows only
        before = rows(engine)
        migrations.upgrade(engine, ACCOUNTS)
        assert revision_of(engine) == [ACCOUNTS] and rows(engine) == before
        with engine.connect() as c:
            assert [tuple(r) for r in c.execute(text("SELECT name, disabled, last_used FROM users ORDER BY id"))] == \
                [("alice", False, None), ("bob", False, None), ("root", False, None)]
            assert [tuple(r) for r in c.execute(text("SELECT expires, label FROM tokens"))] == [(None, None)] * 4
        migrations.upgrade(engine)
        assert schema_diff(engine, Base.metadata) == []  # head is the models, on both databases
        with Session(engine) as s:
            for name, n in (("alice", 0), ("alice", 1), ("bob", 0), ("root", 0)):
                assert authenticate(s, token_of(name, n)).name == name
        with migrations.migration_transaction(engine) as conn:
            command.downgrade(migrations.alembic_config(conn), migrations.BASELINE)
        assert revision_of(engine) == [migrations.BASELINE]
        assert schema_diff(engine, old.Base.metadata) == [] and rows(engine) == before
    finally:
        engine.dispose()


def test_0003_adds_the_result_hash_and_keeps_every_job(tmp_path: Path, db_url: str | None) -> None:
    """Revision 0003 (jobs.result_sha256) on a registry at 0002 with the last release's rows: every
    job stays, with no recorded hash (`nacrelab verify` calls those results unrecorded); down again."""
    from alembic import command

    settings = make_settings(tmp_path, db_url)
    engine = make_engine(settings)
    try:
        migrations.upgrade(engine, ACCOUNTS)
        write_previous_release_registry(settings)
        before = rows(engine)
        migrations.upgrade(engine, "0003_result_sha256")
        assert rows(engine) == before
        with engine.connect() as c:
            assert [r[0] for r in c.execute(text("SELECT result_sha256 FROM jobs"))] == [None] * 7
        with migrations.migration_transaction(engine) as conn:
            command.downgrade(migrations.alembic_config(conn), ACCOUNTS)
        assert revision_of(engine) == [ACCOUNTS] and rows(engine) == before
        assert "result_sha256" not in {col["name"] for col in inspect(engine).get_columns("jobs")}
    finally:
        engine.dispose()


def test_the_models_differ_from_a_registry_missing_a_column(tmp_path: Path) -> None:
    """The check above can fail: a column the migrations do not make is reported."""
    engine = make_engine(make_settings(tmp_path))
    try:
        migrations.upgrade(engine)
        with engine.begin() as c:
            c.execute(text("ALTER TABLE users DROP COLUMN max_sweep_size"))
        (diff,) = schema_diff(engine, Base.metadata)
        assert diff[0] == "add_column" and diff[2] == "users" and diff[3].name == "max_sweep_size"
    finally:
        engine.dispose()


# ---- concurrency and failure ----------------------------------------------------------------------
_MIGRATE = """
import sys, time
from pathlib import Path
from backend.core.config import Settings
from backend.db import Database
db = Database(Settings(data_dir=sys.argv[1], database_url=sys.argv[2] or None))
go = Path(sys.argv[3])
if sys.argv[3]:  # start together: say ready once imported, wait for the go
    Path(sys.argv[3] + f".ready.{sys.argv[4]}").touch()
while sys.argv[3] and not go.exists():
    time.sleep(0.01)
db.migrate()
db.dispose()
"""


def _migrate_process(settings: Settings, db_url: str | None, go: Path | None = None,
                     n: int = 0) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", _MIGRATE, str(settings.data), db_url or "", str(go or ""), str(n)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.parametrize("start", ["fresh", "previous_release"])
def test_concurrent_starts_migrate_once(tmp_path: Path, db_url: str | None, start: str) -> None:
    settings = make_settings(tmp_path, db_url)
    if start == "previous_release":
        write_previous_release_registry(settings)
    engine = make_engine(settings)
    try:
        before = rows(engine) if start == "previous_release" else None
        go = tmp_path / "go"
        procs = [_migrate_process(settings, db_url, go, n) for n in range(4)]
        wait_for(lambda: len(list(tmp_path.glob("go.ready.*"))) == 4 or any(p.poll() is not None for p in procs),
                 timeout_s=120, what="four processes ready")
        go.touch()  # then they all migrate at once
        for p in procs:
            out, _ = p.communicate(timeout=120)
            assert p.returncode == 0, out
        assert revision_of(engine) == [migrations.head_revision()]  # one row: migrated (or stamped) once
        assert schema_diff(engine, Base.metadata) == []
        if before is not None:
            assert rows(engine) == before
    finally:
        engine.dispose()


def test_a_second_process_waits_for_the_first_ones_migration(tmp_path: Path, db_url: str | None) -> None:
    settings = make_settings(tmp_path, db_url)
    engine = make_engine(settings)
    try:
        with migrations.migration_transaction(engine) as conn:  # this test is the first process, mid-migration
            migrations.upgrade_connection(conn, migrations.BASELINE)
            other = _migrate_process(settings, db_url)
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:  # it must not get past the lock while we hold it
                assert other.poll() is None, other.communicate()[0]
                time.sleep(0.05)
        out, _ = other.communicate(timeout=120)
        assert other.returncode == 0, out
        assert revision_of(engine) == [migrations.head_revision()]
        assert schema_diff(engine, Base.metadata) == []
    finally:
        engine.dispose()


@pytest.mark.parametrize("start", ["fresh", "previous_release"])
def test_a_failed_migration_leaves_the_registry_as_it_was(tmp_path: Path, db_url: str | None, start: str) -> None:
    settings = make_settings(tmp_path, db_url)
    if start == "previous_release":
        write_previous_release_registry(settings)
    engine = make_engine(settings)
    try:
        tables, before = set(inspect(engine).get_table_names()), rows(engine) if start != "fresh" else None
        with pytest.raises(RuntimeError, match="a revision failed"):
            with migrations.migration_transaction(engine) as conn:
                migrations.upgrade_connection(conn, "head")
                assert migrations.current_revision(conn) == migrations.head_revision()
                raise RuntimeError("a revision failed")
        assert revision_of(engine) == [] and set(inspect(engine).get_table_names()) == tables  # not stamped either
        if before is not None:
            assert rows(engine) == before
    finally:
        engine.dispose()


def test_a_sqlite_table_copy_in_a_migration_keeps_the_rows_that_reference_it(tmp_path: Path) -> None:
    """SQLite alters a table by copying and dropping it; with foreign keys on, the DROP would delete
    every token, job and study of the users (ON DELETE CASCADE). Migrations run with them off."""
    from alembic.operations import Operations
    from alembic.runtime.migration import MigrationContext

    settings = make_settings(tmp_path)
    write_previous_release_registry(settings)
    engine = make_engine(settings)
    try:
        Database(settings).migrate()
        before = rows(engine)
        with migrations.migration_transaction(engine) as conn:
            with Operations(MigrationContext.configure(conn)).batch_alter_table("users", recreate="always"):
                pass
        assert rows(engine) == before and len(before["tokens"]) == 4
    finally:
        engine.dispose()


def test_0006_keeps_every_worker_token_of_0005_valid(tmp_path: Path, db_url: str | None) -> None:
    """Revision 0006 (worker_tokens.expires, worker_tokens.disabled) on a registry at 0005 holding
    worker tokens: every row stays, none expires, none is disabled, each is still accepted on the
    worker endpoints' check; head is the models; down to 0005 again with the same rows."""
    from alembic import command

    from backend import worker_tokens

    settings = make_settings(tmp_path, db_url)
    engine = make_engine(settings)
    try:
        migrations.upgrade(engine, "0005_worker_tokens")
        write_previous_release_registry(settings)
        tokens = {name: f"nlw_{name}-secret" for name in ("cluster-a", "node-17")}
        with engine.begin() as c:  # as 0005's `worker-token add` wrote them
            for name, token in tokens.items():
                c.execute(text("INSERT INTO worker_tokens (name, token_hash, created, last_used) "
                               "VALUES (:n, :h, :c, NULL)"),
                          {"n": name, "h": hashlib.sha256(token.encode()).hexdigest(), "c": T0})
        with engine.connect() as c:
            before = [tuple(r) for r in c.execute(text("SELECT id, name, token_hash, created, last_used "
                                                       "FROM worker_tokens ORDER BY id"))]
        old_rows = rows(engine)
        migrations.upgrade(engine, "0006_worker_token_state")
        assert revision_of(engine) == ["0006_worker_token_state"] and rows(engine) == old_rows
        with engine.connect() as c:
            assert [tuple(r) for r in c.execute(text("SELECT id, name, token_hash, created, last_used "
                                                     "FROM worker_tokens ORDER BY id"))] == before
            assert [tuple(r) for r in c.execute(text("SELECT expires, disabled FROM worker_tokens"))] \
                == [(None, False)] * 2
        migrations.upgrade(engine)
        assert schema_diff(engine, Base.metadata) == []
        with Session(engine) as s:
            for name, token in tokens.items():
                row = worker_tokens.check(s, token)
                assert row is not None and row.name == name and worker_tokens.refusal(row) is None
            assert [(t.name, t.state, t.expires) for t in worker_tokens.list_tokens(s)] == \
                [("cluster-a", "enabled", None), ("node-17", "enabled", None)]
        with migrations.migration_transaction(engine) as conn:
            command.downgrade(migrations.alembic_config(conn), "0005_worker_tokens")
        assert revision_of(engine) == ["0005_worker_tokens"] and rows(engine) == old_rows
        assert {col["name"] for col in inspect(engine).get_columns("worker_tokens")} == \
            {"id", "name", "token_hash", "created", "last_used"}
    finally:
        engine.dispose()


def test_0007_adds_pins_stored_bytes_and_quotas_and_keeps_every_row(tmp_path: Path, db_url: str | None) -> None:
    """Revision 0007 (jobs.pinned, jobs.stored_bytes, users.quota_bytes) on a registry at 0006 with the
    last release's rows: every row stays; no job is pinned (the retention applies to all), none has
    its stored bytes measured (the first sweep measures them: backend.retention), no user has a quota
    of their own (the service default applies); head is the models; down to 0006 with the same rows."""
    from alembic import command

    from backend.retention import measure_unrecorded

    settings = make_settings(tmp_path, db_url)
    engine = make_engine(settings)
    try:
        migrations.upgrade(engine, "0006_worker_token_state")
        written = write_previous_release_registry(settings)
        before = rows(engine)
        migrations.upgrade(engine, "0007_retention_quota")
        assert revision_of(engine) == ["0007_retention_quota"] and rows(engine) == before
        with engine.connect() as c:
            assert [tuple(r) for r in c.execute(text("SELECT pinned, stored_bytes FROM jobs"))] == [(False, None)] * 7
            assert [r[0] for r in c.execute(text("SELECT quota_bytes FROM users"))] == [None] * 3
        migrations.upgrade(engine)
        assert schema_diff(engine, Base.metadata) == []
        # the sweep measures the finished jobs of before the revision (their files are absent here: 0 bytes)
        finished = [i for i, (_, status) in written["jobs"].items() if status in ("succeeded", "failed", "cancelled")]
        with Session(engine) as s:
            assert measure_unrecorded(s, settings) == len(finished) > 0
        with engine.connect() as c:
            measured = dict(c.execute(text("SELECT id, stored_bytes FROM jobs")).all())
        assert {i for i, b in measured.items() if b is not None} == set(finished)
        with engine.begin() as c:
            c.execute(text("UPDATE jobs SET stored_bytes = NULL"))
        with migrations.migration_transaction(engine) as conn:
            command.downgrade(migrations.alembic_config(conn), "0006_worker_token_state")
        assert revision_of(engine) == ["0006_worker_token_state"] and rows(engine) == before
        assert not {"pinned", "stored_bytes"} & {col["name"] for col in inspect(engine).get_columns("jobs")}
        assert "quota_bytes" not in {col["name"] for col in inspect(engine).get_columns("users")}
    finally:
        engine.dispose()
