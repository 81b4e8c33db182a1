"""Schema migrations of the registry (Alembic), run by every process that opens the registry.

`upgrade(engine)` brings the registry to the newest revision (`head`). It is what `nacrelab serve`,
`nacrelab user add` and the API's startup call; no alembic.ini is read: the configuration is built
here and `script_location` is this package's folder, so the revisions in `versions/` ship with the
package and no file outside it is needed at run time.

- A registry written by a release before migrations (tables made by `create_all`, no
  `alembic_version` table) is stamped as the baseline revision, then upgraded: its rows stay.
- Concurrent starts (the API, `nacrelab user add`, a second API) take one lock for the whole
  check-stamp-upgrade, so exactly one process migrates and the others then find the registry at
  head and do nothing. On PostgreSQL the lock is a transaction-scoped advisory lock
  (`pg_advisory_xact_lock`) keyed on the database and schema; the DDL is transactional there, so a
  failed migration leaves the previous schema. On SQLite it is the file's write lock
  (`BEGIN IMMEDIATE`, waited on for `SQLITE_LOCK_WAIT_S`); SQLite's DDL is transactional too.
  Other databases get one transaction and no lock (run one process first, then the others).

Developers: `python -m backend.migrations revision "what changed"` writes a new revision from the
difference between the models and a scratch registry at head (see backend/README.md).
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import Connection, Engine, create_engine, event, inspect, text
from sqlalchemy.pool import NullPool

log = logging.getLogger("nacrelab.registry")

SCRIPT_LOCATION = Path(__file__).resolve().parent
#: The revision whose schema is the one `create_all` made in the releases before migrations.
BASELINE = "0001_baseline"
#: The tables of the baseline: a registry holding all of them and no version table is stamped.
BASELINE_TABLES = frozenset({"users", "tokens", "jobs", "studies", "study_points"})
VERSION_TABLE = "alembic_version"
#: How long a process waits for another one's migration of an SQLite registry [s].
SQLITE_LOCK_WAIT_S = 300.0
_LOCK_NAMESPACE = b"nacrelab.registry.migrate:"


def alembic_config(connection: Connection | None = None):  # noqa: ANN201 (alembic.config.Config)
    """Alembic's Config built in code: this package's scripts, the caller's connection."""
    from alembic.config import Config

    cfg = Config()
    # configparser interpolation: a '%' in the install path must be doubled
    cfg.set_main_option("script_location", str(SCRIPT_LOCATION).replace("%", "%%"))
    cfg.attributes["connection"] = connection
    return cfg


def head_revision() -> str:
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None, "backend/migrations/versions holds no revision"
    return head


def current_revision(connection: Connection) -> str | None:
    """The registry's revision (None: never migrated, which includes a pre-migration release's)."""
    from alembic.runtime.migration import MigrationContext

    return MigrationContext.configure(connection).get_current_revision()


def _is_memory(engine: Engine) -> bool:
    db = engine.url.database
    return not db or db == ":memory:" or "mode=memory" in str(engine.url)


def _sqlite_migration_engine(engine: Engine) -> Engine:
    """An engine on the same SQLite file whose transactions are `BEGIN IMMEDIATE` (the write lock, taken
    before the version is read) and whose foreign keys are off: SQLite alters a table by copying and
    dropping it, and a DROP with foreign keys on would delete the rows that reference it."""
    eng = create_engine(engine.url, poolclass=NullPool, connect_args={"timeout": SQLITE_LOCK_WAIT_S})

    @event.listens_for(eng, "connect")
    def _connect(dbapi_conn, _record):  # noqa: ANN001
        dbapi_conn.isolation_level = None  # the driver issues no BEGIN of its own; `_begin` does
        cur = dbapi_conn.cursor()
        cur.execute(f"PRAGMA busy_timeout={int(SQLITE_LOCK_WAIT_S * 1000)}")
        cur.execute("PRAGMA journal_mode=WAL")  # as the service's engine (backend.db): readers never block
        cur.execute("PRAGMA foreign_keys=OFF")
        cur.close()

    @event.listens_for(eng, "begin")
    def _begin(conn):  # noqa: ANN001
        conn.exec_driver_sql("BEGIN IMMEDIATE")

    return eng


def _pg_lock_key(connection: Connection) -> int:
    """A signed 64-bit advisory-lock key for this database and schema (two registries in one
    PostgreSQL, in different schemas, do not wait for each other)."""
    where = connection.execute(text("SELECT current_database() || '.' || coalesce(current_schema(), '')")).scalar()
    digest = hashlib.blake2b(_LOCK_NAMESPACE + str(where).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big", signed=True)


@contextmanager
def migration_transaction(engine: Engine) -> Iterator[Connection]:
    """A connection in a transaction that holds the migration lock; commits on exit, rolls back on error."""
    dialect = engine.dialect.name
    if dialect == "sqlite" and not _is_memory(engine):
        eng = _sqlite_migration_engine(engine)
        try:
            with eng.begin() as conn:
                yield conn
        finally:
            eng.dispose()
        return
    with engine.begin() as conn:
        if dialect == "postgresql":
            conn.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": _pg_lock_key(conn)})
        yield conn


def upgrade_connection(conn: Connection, revision: str) -> str | None:
    """Stamp a pre-migration registry as the baseline, then upgrade; returns the revision found."""
    from alembic import command

    cfg = alembic_config(conn)
    found = current_revision(conn)
    if found is None:
        tables = set(inspect(conn).get_table_names())
        if BASELINE_TABLES <= tables:
            log.info("registry: written by a release before migrations; stamping it as %s", BASELINE)
            command.stamp(cfg, BASELINE)
        elif tables & BASELINE_TABLES:
            # create_all of those releases made one table at a time (no transaction on SQLite): a start
            # interrupted half-way. The baseline creates only the tables that are missing.
            log.warning("registry: tables %s only; the baseline adds the others",
                        ", ".join(sorted(tables & BASELINE_TABLES)))
    command.upgrade(cfg, revision)
    return found


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Bring the registry behind `engine` to `revision` (default: the newest), under the migration lock."""
    with migration_transaction(engine) as conn:
        found = upgrade_connection(conn, revision)
        now = current_revision(conn)
    if found != now:
        log.info("registry: migrated from %s to %s", found or "an unversioned schema", now)
