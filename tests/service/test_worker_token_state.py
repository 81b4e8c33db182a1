"""Worker tokens that expire or are disabled (issue 21): `nacrelab worker-token add --expires-in DAYS |
--expires DATE`, `disable NAME`, `enable NAME`, `list` showing expiry and state, and the worker
endpoints refusing an expired or disabled token with a 401 that says why. The real app (TestClient)
and registry (an SQLite file and a PostgreSQL schema), the real CLI entry point in this process.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import update
from test_api_support import Api, bulk

from backend.models import WorkerToken
from backend.timeutil import now
from backend.worker_tokens import parse_expiry
from contract.worker_api import job_path
from nacrelab.cli import main as nacrelab

pytest_plugins = ["test_api_support"]  # the shared fixtures (api: SQLite file or PostgreSQL schema)


class Cli:
    """`nacrelab worker-token ...` on the api's registry; each call returns (exit code, stdout, stderr)."""

    def __init__(self, capsys: pytest.CaptureFixture[str], api: Api) -> None:
        self.capsys = capsys
        url = api.settings.database_url
        self.flags = ["--data", str(api.settings.data)] + (["--database-url", str(url)] if url else [])

    def __call__(self, *argv: str) -> tuple[int, str, str]:
        self.capsys.readouterr()
        try:
            code = nacrelab(["worker-token", *argv, *self.flags])
        except SystemExit as exc:  # argparse's refusals
            code = int(exc.code or 0)
        out = self.capsys.readouterr()
        return code, out.out, out.err


def outcome(api: Api, job_id: str, token: str) -> tuple[int, object]:
    r = api.client.get(job_path(job_id, "outcome"), headers={"Authorization": f"Bearer {token}"})
    return r.status_code, r.json()


def test_an_expired_worker_token_is_refused_and_says_so(api: Api, capsys: pytest.CaptureFixture[str]) -> None:
    cli = Cli(capsys, api)
    job_id = api.submit(bulk(seed=3))["id"]
    t0 = now()
    code, token, err = cli("add", "cluster-a", "--expires-in", "30")
    token = token.strip()
    assert (code, err) == (0, "") and token.startswith("nlw_")
    assert outcome(api, job_id, token) == (200, {"outcome": None})
    listed = {t["name"]: t for t in json.loads(cli("list", "--json")[1])}
    expires = datetime.fromisoformat(listed["cluster-a"]["expires"])
    assert t0 + timedelta(days=30) <= expires <= now() + timedelta(days=30)
    assert listed["cluster-a"]["state"] == "enabled" and listed["cluster-a"]["disabled"] is False
    # a month later (moved back rather than waited for)
    past = datetime(2026, 1, 2, 3, 4, tzinfo=UTC)
    with api.session() as s:
        s.execute(update(WorkerToken).where(WorkerToken.name == "cluster-a").values(expires=past))
        s.commit()
    code, body = outcome(api, job_id, token)
    assert code == 401 and body["detail"] == (
        "Worker token 'cluster-a' expired on 2026-01-02 03:04 UTC: make a new one "
        "(nacrelab worker-token revoke cluster-a; nacrelab worker-token add cluster-a)")
    assert cli("enable", "cluster-a")[0] == 0 and outcome(api, job_id, token)[0] == 401  # enabling does not help
    table = cli("list")[1].splitlines()
    assert table[0].split() == ["name", "created", "last", "used", "expires", "state"]
    assert table[1].split()[0] == "cluster-a" and table[1].endswith("2026-01-02 03:04 UTC  expired"), table


def test_a_disabled_worker_token_is_refused_until_enabled(api: Api, capsys: pytest.CaptureFixture[str]) -> None:
    cli = Cli(capsys, api)
    job_id = api.submit(bulk(seed=4))["id"]
    token = cli("add", "node-7")[1].strip()
    other = cli("add", "node-8", "--expires", (now() + timedelta(days=400)).date().isoformat())[1].strip()
    assert outcome(api, job_id, token)[0] == 200
    assert cli("disable", "node-7") == (0, "disabled worker token node-7\n", "")
    assert cli("disable", "node-7") == (0, "worker token node-7 was already disabled\n", "")
    code, body = outcome(api, job_id, token)
    assert code == 401 and body["detail"] == ("Worker token 'node-7' is disabled "
                                              "(nacrelab worker-token enable node-7 accepts it again)")
    assert outcome(api, job_id, other)[0] == 200  # only that one
    states = {t["name"]: (t["state"], t["expires"] is None) for t in json.loads(cli("list", "--json")[1])}
    assert states == {"node-7": ("disabled", True), "node-8": ("enabled", False)}
    assert cli("list")[1].splitlines()[1].split()[-2:] == ["never", "disabled"]
    assert cli("enable", "node-7") == (0, "enabled worker token node-7\n", "")
    assert outcome(api, job_id, token) == (200, {"outcome": None})
    # a disabled worker token is still a worker token on a user endpoint (403, not "invalid")
    cli("disable", "node-7")
    assert api.client.get("/api/v1/jobs", headers={"Authorization": f"Bearer {token}"}).status_code == 403
    assert cli("disable", "nobody") == (1, "", "nacrelab worker-token disable: no worker token 'nobody'\n")


@pytest.mark.parametrize("argv, message", [
    (["--expires-in", "0"], "nacrelab worker-token add: --expires-in = 0 is out of range "
                            "(allowed: an integer from 1 to 3650 days)\n"),
    (["--expires-in", "4000"], "--expires-in = 4000 is out of range"),
    (["--expires", "2001-01-01"], "--expires = '2001-01-01' is -"),
    (["--expires", "next week"], "--expires = 'next week' is not a date (allowed: an ISO date or date-time"),
    (["--expires-in", "3", "--expires", "2031-01-01"], "not allowed with argument"),
])
def test_a_bad_expiry_creates_nothing_and_names_the_range(api: Api, capsys: pytest.CaptureFixture[str],
                                                          argv: list[str], message: str) -> None:
    cli = Cli(capsys, api)
    code, out, err = cli("add", "node-1", *argv)
    assert (code, out) == (2, "") and message in err, err
    assert json.loads(cli("list", "--json")[1]) == []


def test_parse_expiry() -> None:
    start = datetime(2027, 1, 1, 12, tzinfo=UTC)
    assert parse_expiry(None, None, start) is None
    assert parse_expiry(10, None, start) == start + timedelta(days=10)
    assert parse_expiry(None, "2027-06-30", start) == datetime(2027, 6, 30, tzinfo=UTC)
    assert parse_expiry(None, "2027-06-30T18:00+02:00", start) == datetime(2027, 6, 30, 16, tzinfo=UTC)
    assert parse_expiry(None, "2027-06-30T18:00", start) == datetime(2027, 6, 30, 18, tzinfo=UTC)
    with pytest.raises(ValueError, match="give one of them, not both"):
        parse_expiry(10, "2027-06-30", start)
    with pytest.raises(ValueError, match=r"--expires = '2027-01-01T18:00' is 0.2 days ahead, out of range"):
        parse_expiry(None, "2027-01-01T18:00", start)
