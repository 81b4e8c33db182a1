"""Fuzz the API from its own OpenAPI schema (schemathesis): no input may cause a server error.

Runs against the real app over ASGI, with the real Redis (DB 12) and an SQLite registry; the token
is valid, so the generated bodies reach validation, the registry and the file system."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from test_api_support import make_settings, redis_client

from backend.crud import create_user  # noqa: E402
from backend.main import create_app  # noqa: E402

# Built at import: schemathesis parametrizes from the schema at collection time.
_DATA = Path(tempfile.mkdtemp(prefix="nacrelab-fuzz-"))
APP = create_app(make_settings(_DATA))
_STATE = APP.state.nacrelab
_STATE.db.create_all()
with _STATE.db.session() as _s:
    TOKEN = create_user(_s, "fuzzer")[1]
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)
EXAMPLES = int(os.environ.get("NACRELAB_FUZZ_EXAMPLES", "25"))  # per operation
# The suite draws the same examples on every run (derandomized: a CI run fails on a change, not on a
# lucky draw); NACRELAB_FUZZ_RANDOM=1 draws fresh ones, for exploring with more examples. A failure
# found that way gets its own test where the bug is fixed (tests/engine/test_spec.py has the
# tablet_fraction = 5e-324 one).
RANDOM = os.environ.get("NACRELAB_FUZZ_RANDOM") == "1"


@pytest.fixture(scope="module", autouse=True)
def _clean():  # noqa: ANN202
    redis_client().flushdb()
    yield
    redis_client().flushdb()
    _STATE.db.dispose()
    shutil.rmtree(_DATA, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck),
          **({} if RANDOM else {"derandomize": True, "database": None}))
def test_no_server_error(case) -> None:  # noqa: ANN001
    response = case.call(headers={"Authorization": f"Bearer {TOKEN}"})
    case.validate_response(response, checks=[not_a_server_error])
    assert response.status_code < 500, (case.method, case.formatted_path, response.text[:500])
