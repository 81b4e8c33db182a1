"""The Python client of a NacreLab service: jobs and studies from a script or a notebook.

    >>> from nacrelab.client import Client
    >>> client = Client()                      # $NACRELAB_URL, $NACRELAB_TOKEN
    >>> job = client.submit({"name": "rve", "discretization": {"particles": 20000}})
    >>> job.wait()                             # a progress bar until the job ends
    >>> job.summary["sigma_max"]               # Pa
    >>> job.curves()["axial"].plot(x="strain", y="stress_xx")
    >>> job.download("rve.h5")
    >>> job.download_export("crack.vtu", format="vtk", direction="axial", state="peak")  # ParaView

    >>> study = client.submit({**spec, "sweep": {"tablet.strength": [1e8, 2e8], "discretization.seed": [1, 2]}})
    >>> study.wait().table()                   # a DataFrame, one row per job

Units are SI throughout, as in the spec and the summary (DESIGN.md): Pa for stresses and moduli, J for
energies, m for lengths, s for times; strains are dimensionless.

Light by design: it imports httpx and the standard library (and `contract.states`, standard library
only, and `contract.http_retry`, httpx only); pandas is imported by `curves()` and `table()` and tqdm by
`wait(progress=True)`, never Numba or the engine. httpx, pandas and tqdm are all that the base install
(`pip install nacrelab`) brings; the engine and the service are the `engine` and `server` extras. A
study's table is built by the API (`contract.table`, one definition for `table.csv`, `table.json` and
`Study.table()`).

Errors: a refused spec raises `SpecRejected` (a `ValueError`) whose text names, for each error, the
field, the value and the allowed range; other bad input `InputRejected`; a wrong token
`AuthenticationError`; an unknown id `NotFound`. Connection errors and 5xx answers are retried with
exponential backoff (`retries` more tries, the delay doubling from `backoff_s` up to `backoff_max_s`;
`contract.http_retry`, the policy the remote worker's client shares), then raise `ConnectionFailed` (a
`ConnectionError`) or `ServerError`. A 4xx answer is never retried, 429 included: every `APIError`
carries the server's `Retry-After` as `retry_after_s` (seconds, None without one), so the caller
decides whether to come back and when. Submitting is safe to retry: the API answers an identical spec
of yours with the same job.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import httpx

from contract import http_retry
from contract.states import SUCCEEDED, TERMINAL

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "APIError",
    "AuthenticationError",
    "CURVE_UNITS",
    "Client",
    "EXPORT_FORMATS",
    "ConnectionFailed",
    "FieldError",
    "InputRejected",
    "Job",
    "NacreLabError",
    "NotFound",
    "ServerError",
    "SpecRejected",
    "Study",
]

DEFAULT_URL = "http://127.0.0.1:8000"
API_PREFIX = "/api/v1"

#: `Job.download_export` formats and the file each asks for
EXPORT_FORMATS = {"vtk": "export.vtu", "vtu": "export.vtu", "lammps": "export.data", "data": "export.data"}

#: Units of the columns of `Job.curves()` ("1": dimensionless; counts are cumulative numbers of bonds).
CURVE_UNITS: dict[str, str] = {
    "strain": "1",
    **{f"stress_{c}": "Pa" for c in ("xx", "yy", "zz", "yz", "xz", "xy")},
    "broken_interface": "count",
    "broken_tablet": "count",
    "broken_mixed": "count",
    "kinetic_energy": "J",
}


# ---- errors --------------------------------------------------------------------------------------
class NacreLabError(Exception):
    """Base of every error this client raises."""


class ConnectionFailed(NacreLabError, ConnectionError):
    """The service could not be reached (or gave no usable HTTP answer), after every retry; a URL
    without ``http://`` or ``https://`` fails at once.

    `base_url`: the API root tried; `attempts`: requests made; `reason`: the last transport error.
    """

    def __init__(self, base_url: str, attempts: int, reason: Exception) -> None:
        super().__init__(f"cannot reach {base_url}: {reason} ({attempts} attempt{'s' if attempts != 1 else ''})")
        self.base_url, self.attempts, self.reason = base_url, attempts, reason


class APIError(NacreLabError):
    """The API answered with an error status. `status_code`, `detail` (the body's `detail`, or its
    text), `retry_after_s` (the answer's `Retry-After` in seconds [s], an HTTP date converted; None
    without one: a 429 or 503 that says when to come back has it) and `response` (the
    `httpx.Response`, its body read) describe it."""

    def __init__(self, response: httpx.Response, message: str | None = None) -> None:
        self.response = response
        self.status_code = response.status_code
        self.detail = _detail(response)
        self.retry_after_s: float | None = http_retry.retry_after_s(response)
        super().__init__(message or f"{self.status_code}: {_detail_text(self.detail)}")


class AuthenticationError(APIError, PermissionError):
    """401 or 403: no token, a wrong or revoked one, or not allowed (set `NACRELAB_TOKEN`)."""


class NotFound(APIError, LookupError):
    """404: no such job or study visible to you, or a result not available yet."""


class ServerError(APIError):
    """A 5xx answer that persisted through every retry."""


@dataclass(frozen=True)
class FieldError:
    """One entry of a 422: the field (dotted path in the spec), the value given, the allowed range
    (None where the API gives none), the API's message and the error type."""

    field: str
    value: Any
    allowed: str | None
    message: str
    type: str

    def __str__(self) -> str:
        prefix = f"{self.field} = "
        if prefix in self.message:  # the engine's messages name the field and the value already
            text = self.message
        elif self.type == "missing" or f"{self.field} is required" in self.message:
            text = f"{self.field} (missing): {self.message}"  # no value to show (the API sends the parent)
        else:
            text = f"{prefix}{_short(self.value)}: {self.message}"
        if self.allowed and self.allowed not in text:
            text += f" (allowed: {self.allowed})"
        return text


class InputRejected(APIError, ValueError):
    """422 (or 413): the API refused the input. `errors` holds one `FieldError` per problem."""

    what = "the input was refused"

    def __init__(self, response: httpx.Response) -> None:
        detail = _detail(response)
        items = detail if isinstance(detail, list) else [detail]
        self.errors = [_field_error(d) for d in items]
        lines = "\n".join(f"  {e}" for e in self.errors)
        super().__init__(response, f"{self.what} ({response.status_code}):\n{lines}")


class SpecRejected(InputRejected):
    """The spec (or study) was refused; `str()` names each field, its value and the allowed range."""

    what = "the spec was refused"


_detail = http_retry.detail


def _detail_text(detail: Any) -> str:
    if isinstance(detail, list):  # a 422's field errors, each naming its field, value and range
        return "; ".join(str(_field_error(d)) for d in detail)
    return http_retry.detail_text(detail)


def _field_error(d: Any) -> FieldError:
    if not isinstance(d, Mapping):
        return FieldError("body", None, None, str(d), "unknown")
    loc = [str(x) for x in d.get("loc") or [] if x not in ("body", "query", "path")]
    allowed = d.get("allowed")
    return FieldError(field=str(d.get("field") or ".".join(loc) or "body"), value=d.get("value"),
                      allowed=None if allowed is None else str(allowed),
                      message=str(d.get("msg") or d.get("message") or d), type=str(d.get("type", "")))


def _short(value: Any, limit: int = 80) -> str:
    text = json.dumps(value, default=str) if not isinstance(value, str) else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


# ---- the client ----------------------------------------------------------------------------------
class Client:
    """A connection to one NacreLab service.

    Args:
        url: the service root, e.g. ``http://lab-server:8000`` (default: ``$NACRELAB_URL``, else
            ``http://127.0.0.1:8000``); a trailing ``/api/v1`` is accepted.
        token: your API token, from ``nacrelab user add NAME`` (default: ``$NACRELAB_TOKEN``).
        timeout_s: per-request timeout [s].
        retries: further tries after a connection error or a 5xx answer (0: none); a 4xx is never
            retried.
        backoff_s: delay before the first retry [s]; it doubles on each further retry ...
        backoff_max_s: ... up to this cap [s] (each delay is drawn in [d/2, d] to spread clients).
        transport: an httpx transport to send requests through (tests count attempts with one).
    """

    def __init__(self, url: str | None = None, token: str | None = None, *, timeout_s: float = 30.0,
                 retries: int = 3, backoff_s: float = 0.5, backoff_max_s: float = 8.0,
                 transport: httpx.BaseTransport | None = None) -> None:
        root = (url or os.environ.get("NACRELAB_URL") or DEFAULT_URL).rstrip("/")
        if root.endswith(API_PREFIX):
            root = root[: -len(API_PREFIX)]
        token = token if token is not None else os.environ.get("NACRELAB_TOKEN")
        if retries < 0 or backoff_s < 0 or backoff_max_s < 0:
            raise ValueError("retries, backoff_s and backoff_max_s must be >= 0")
        self.url = root
        self.retries, self.backoff_s, self.backoff_max_s = int(retries), float(backoff_s), float(backoff_max_s)
        self.policy = http_retry.Backoff(self.retries, self.backoff_s, self.backoff_max_s)
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._http = httpx.Client(base_url=root + API_PREFIX, headers=headers, timeout=timeout_s,
                                  transport=transport)

    @property
    def base_url(self) -> str:
        """The API root every path is relative to (``<url>/api/v1/``)."""
        return str(self._http.base_url)

    def __repr__(self) -> str:
        return f"Client({self.url!r})"

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection pool (a `with Client() as c:` block does it)."""
        self._http.close()

    # -- transport ---------------------------------------------------------------------------------
    def _send(self, method: str, path: str, *, stream: bool = False, **kwargs: Any) -> httpx.Response:
        """One request with retries (`contract.http_retry.send`: transport errors and 5xx, never a
        4xx); every request of this API is safe to repeat (a submission is deduplicated)."""
        try:
            return http_retry.send(self._http, lambda: self._http.build_request(method, path, **kwargs),
                                   self.policy, stream=stream)[0]
        except http_retry.Unreachable as exc:
            raise ConnectionFailed(self.base_url, exc.attempts, exc.reason) from exc.reason

    def request(self, method: str, path: str, *, stream: bool = False, spec: bool = False,
                **kwargs: Any) -> httpx.Response:
        """A request to ``/api/v1<path>``, retried as the class says; an error status raises.

        The low-level door for what the methods below do not cover; `kwargs` go to httpx
        (``params=``, ``json=``). With `stream`, the caller reads and closes the response. `spec`:
        a 422 raises `SpecRejected` rather than `InputRejected`.
        """
        response = self._send(method, path, stream=stream, **kwargs)
        if response.status_code < 400:
            return response
        if stream:
            response.read()
            response.close()
        code = response.status_code
        if code in (401, 403):
            raise AuthenticationError(response)
        if code == 404:
            raise NotFound(response)
        if code in (413, 422):
            raise (SpecRejected if spec else InputRejected)(response)
        if code >= 500:
            raise ServerError(response)
        raise APIError(response)

    def _json(self, method: str, path: str, **kwargs: Any) -> Any:
        return self.request(method, path, **kwargs).json()

    # -- resources ---------------------------------------------------------------------------------
    def health(self) -> dict[str, Any]:
        """``GET /healthz``: the service's status, its database and Redis, the engine version."""
        return self._json("GET", "/healthz")

    def submit(self, spec: Mapping[str, Any]) -> Job | Study:
        """Submit a spec (DESIGN.md; SI units): a `Job`, or a `Study` for a spec with ``sweep``.

        The API validates it; a refused spec raises `SpecRejected`, naming each field, its value
        and the allowed range. An identical spec of yours returns your existing job
        (``job.record["deduplicated"]``), so submitting twice never computes twice.
        """
        if isinstance(spec, Mapping) and "sweep" in spec:
            return Study(self, self._json("POST", "/studies", json=spec, spec=True))
        return Job(self, self._json("POST", "/jobs", json=spec, spec=True))

    def me(self) -> dict[str, Any]:
        """``GET /me``: your name, your limits and ``storage`` (stored result bytes, your quota, the
        retention in days; docs/operations.md)."""
        return self._json("GET", "/me")

    def job(self, job_id: str) -> Job:
        """The job with this id (fetched now); `NotFound` if you cannot see it."""
        return Job(self, self._json("GET", f"/jobs/{job_id}"))

    def study(self, study_id: str) -> Study:
        """The study with this id (fetched now); `NotFound` if you cannot see it."""
        return Study(self, self._json("GET", f"/studies/{study_id}"))

    def jobs(self, status: str | None = None, name: str | None = None, *, study: str | None = None,
             owner: str | None = None, limit: int = 100, offset: int = 0) -> list[Job]:
        """Your jobs (an admin's: everyone's), newest first.

        Args:
            status: only jobs in this state (queued, running, succeeded, failed, cancelled).
            name: only jobs whose name contains this (case-insensitive).
            study: only the jobs of this study id.
            owner: only this user's jobs (admins).
            limit: at most this many (1 to 1000); offset: skip this many first.
        """
        params = {k: v for k, v in (("status", status), ("name", name), ("study", study), ("owner", owner),
                                    ("limit", limit), ("offset", offset)) if v is not None}
        return [Job(self, j) for j in self._json("GET", "/jobs", params=params)["data"]]

    def studies(self, *, limit: int = 100, offset: int = 0) -> list[Study]:
        """Your studies (an admin's: everyone's), newest first (`Study.refresh()` loads the jobs)."""
        body = self._json("GET", "/studies", params={"limit": limit, "offset": offset})
        return [Study(self, s) for s in body["data"]]


# ---- jobs and studies ----------------------------------------------------------------------------
def _poll(refresh: Callable[[], None], done: Callable[[], bool], poll_s: float, timeout_s: float | None,
          what: str) -> Iterator[None]:
    """Refresh, yield (to draw), stop once `done()`; TimeoutError past `timeout_s`."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while True:
        refresh()
        yield
        if done():
            return
        if deadline is not None and time.monotonic() >= deadline:
            raise TimeoutError(f"{what} did not end within {timeout_s:g} s")
        time.sleep(poll_s)


def _tqdm(enabled: bool, **kwargs: Any) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(file=sys.stderr, dynamic_ncols=True, **kwargs)


class _Remote:
    """A job or a study of the service: the client it came from and the API's last answer about it
    (`record`), read without a request."""

    def __init__(self, client: Client, record: Mapping[str, Any]) -> None:
        self.client = client
        self.record: dict[str, Any] = dict(record)
        self.id: str = str(self.record["id"] if "id" in self.record else self.record["job_id"])

    @property
    def name(self) -> str:
        return str(self.record.get("name", ""))

    @property
    def status(self) -> str:
        """As of the last `refresh()`: a job is queued, running, succeeded, failed or cancelled; a study
        is running while a job runs, queued while one waits, then failed, cancelled or succeeded."""
        return str(self.record.get("status", "?"))


class Job(_Remote):
    """One job of the service. `record` is the API's last answer about it (``GET /jobs/{id}``);
    `refresh()` fetches it again; `status` and `progress` are read from it, without a request."""

    def __repr__(self) -> str:
        return f"<Job {self.id} {self.name!r} {self.status}>"

    @property
    def done(self) -> bool:
        """Whether the job had ended (succeeded, failed, cancelled) at the last `refresh()`."""
        return self.status in TERMINAL

    @property
    def error(self) -> str | None:
        """Why a failed job failed (None otherwise)."""
        return self.record.get("error")

    @property
    def progress(self) -> dict[str, Any] | None:
        """The last progress report: ``fraction`` [0-1], ``strain`` [1], ``stress`` [Pa],
        ``broken_bonds``, ``direction``, ``step``, ``eta_s`` [s] (None when none is known)."""
        return self.record.get("progress")

    @property
    def spec(self) -> dict[str, Any]:
        """The validated spec, defaults filled (fetched once if the record lacks it)."""
        if "spec" not in self.record:
            self.refresh()
        return self.record["spec"]

    @property
    def summary(self) -> dict[str, Any] | None:
        """The result summary (DESIGN.md; SI units: moduli and stresses in Pa, energies in J), None
        unless the job succeeded. Fetched again while the job has not ended."""
        if not self.done or "summary" not in self.record:
            self.refresh()
        return self.record.get("summary")

    def refresh(self) -> Job:
        """Fetch the job's record again (``GET /jobs/{id}``)."""
        self.record = self.client._json("GET", f"/jobs/{self.id}")
        return self

    def wait(self, progress: bool = True, *, poll_s: float = 1.0, timeout_s: float | None = None,
             callback: Callable[[Job], None] | None = None) -> Job:
        """Poll every `poll_s` [s] until the job ends; the job (whatever it ended as: check `status`).

        Args:
            progress: draw a tqdm progress bar on stderr (fraction done, direction, strain, broken
                bonds, the service's ETA).
            poll_s: seconds between polls.
            timeout_s: raise TimeoutError after this many seconds (None: wait as long as it takes).
                The job keeps running either way.
            callback: called with this job after every poll (e.g. to draw your own progress).
        """
        bar = _tqdm(progress, total=100, desc=f"job {self.id[:8]}",
                    bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}{postfix}")
        try:
            for _ in _poll(self.refresh, lambda: self.done, poll_s, timeout_s, f"job {self.id}"):
                if callback is not None:
                    callback(self)
                if bar is not None:
                    _draw_job(bar, self)
        finally:
            if bar is not None:
                bar.close()
        return self

    def curves(self) -> dict[str, pd.DataFrame]:
        """The recorded curves, one DataFrame per loaded direction (``"axial"``, ``"transverse"``).

        One row per recorded step (index ``record``); columns ``strain`` [1] (the imposed strain along
        the direction), ``stress_xx`` ... ``stress_xy`` [Pa] (the cell's stress, Voigt order xx, yy, zz,
        yz, xz, xy; tension positive), ``broken_interface``, ``broken_tablet``, ``broken_mixed`` (bonds
        broken so far, by phase) and ``kinetic_energy`` [J]. ``df.attrs["units"]`` maps each column
        to its unit. `NotFound` unless the job succeeded.
        """
        import io

        import pandas as pd

        text = self.client.request("GET", f"/jobs/{self.id}/curves.csv").text
        table = pd.read_csv(io.StringIO(text))
        out: dict[str, pd.DataFrame] = {}
        for direction in dict.fromkeys(table["direction"]):
            df = table[table["direction"] == direction].drop(columns="direction")
            df = df.set_index("index").rename_axis("record")
            df.attrs.update(job_id=self.id, direction=str(direction),
                            units={c: _unit(c) for c in df.columns if _unit(c) is not None})
            out[str(direction)] = df
        return out

    def download(self, path: str | os.PathLike[str] | None = None) -> Path:
        """Save the HDF5 result file; its path. `path`: a file, or an existing folder (then
        ``<folder>/<job id>.h5``; default: the current folder). Written whole or not at all.
        `NotFound` unless the job succeeded."""
        return self.save("result.h5", path)

    def download_export(self, path: str | os.PathLike[str] | None = None, *, format: str = "vtk",
                        direction: str | None = None, state: str = "final") -> Path:
        """Save one particle state for ParaView or LAMMPS / OVITO; its path.

        Args:
            path: a file, or an existing folder (then ``<folder>/<job id>-<direction>-<state>.vtu``
                or ``.data``; default: the current folder).
            format: ``"vtk"`` (or ``"vtu"``: ``export.vtu``, meshio's VTU: particles with radius [m],
                phase and broken-bond count, bonds as lines with ``broken`` and ``broken_at_strain``)
                or ``"lammps"`` (or ``"data"``: ``export.data``, ``atom_style hybrid sphere bond``,
                SI units).
            direction: ``"axial"`` or ``"transverse"`` (default: the first loaded).
            state: ``"reference"`` (alias ``"initial"``), ``"init"`` (Σ_init), ``"peak"`` (Σ_max)
                or ``"final"``.

        `NotFound` unless the job succeeded and holds that state (the message says which it holds).
        """
        what = EXPORT_FORMATS.get(format)
        if what is None:
            raise ValueError(f"format must be one of {', '.join(EXPORT_FORMATS)}, not {format!r}")
        params = {"state": state, **({"direction": direction} if direction else {})}
        suffix = f"-{direction}-{state}" if direction else f"-{state}"
        return self.save(what, path, params=params, default_name=f"{self.id}{suffix}.{what.split('.')[1]}")

    def save(self, what: str, path: str | os.PathLike[str] | None = None, *,
             params: Mapping[str, Any] | None = None, default_name: str | None = None) -> Path:
        """Save one of the job's files (``result.h5``, ``curves.csv``, ``summary.json``,
        ``export.vtu``, ``export.data``; `params`: its query) to `path` (a file, or an existing folder,
        then `default_name`, default ``<job id>.h5`` or ``<job id>-<what>``); its path. Streamed to a
        temporary file, then renamed: written whole or not at all. Connection losses mid-file are
        retried like any request."""
        target = Path(path) if path is not None else Path.cwd()
        if target.is_dir():
            target = target / (default_name or (f"{self.id}.h5" if what == "result.h5" else f"{self.id}-{what}"))
        tmp = target.with_name(f".{target.name}.{os.getpid()}.part")
        client, attempts = self.client, 0
        while True:  # a connection lost mid-file is retried like any request, from the start
            attempts += 1
            response = client.request("GET", f"/jobs/{self.id}/{what}", stream=True, params=dict(params or {}))
            try:
                with open(tmp, "wb") as f:
                    for chunk in response.iter_bytes():
                        f.write(chunk)
                os.replace(tmp, target)
                return target
            except httpx.TransportError as exc:
                if attempts > client.retries:
                    raise ConnectionFailed(client.base_url, attempts, exc) from exc
                time.sleep(client.policy.delay(attempts - 1))
            finally:
                response.close()
                tmp.unlink(missing_ok=True)

    def purge(self) -> Job:
        """``DELETE /jobs/{id}/result``: remove the finished job's result files (its record and summary
        stay; its bytes no longer count in your quota). `APIError` 409 while it is queued or running."""
        self.record.update(self.client._json("DELETE", f"/jobs/{self.id}/result"))
        return self

    def pin(self, pinned: bool = True) -> Job:
        """``PUT /jobs/{id}/pin`` (``DELETE`` with `pinned=False`): the retention sweep keeps (again
        may purge) this job's result. The job, refreshed."""
        self.record.update(self.client._json("PUT" if pinned else "DELETE", f"/jobs/{self.id}/pin"))
        return self

    def cancel(self) -> Job:
        """Cancel: a queued job ends `cancelled` at once; a running one is asked to stop and ends
        `cancelled` at its next progress report (`wait()` for it). A job that had already ended is
        left as it is (no error). The job, refreshed."""
        try:
            self.record.update(self.client._json("DELETE", f"/jobs/{self.id}"))
        except APIError as exc:
            if exc.status_code != 409:  # 409: it had already ended
                raise
            self.refresh()
        return self


def _unit(column: str) -> str | None:
    if column in CURVE_UNITS:
        return CURVE_UNITS[column]
    if column.startswith("lateral_strain"):
        return "1"
    return None


def progress_parts(progress: Mapping[str, Any]) -> list[str]:
    """What a progress report says, as short texts: direction, strain, broken bonds (absent ones left out)."""
    p = progress
    parts = []
    if p.get("direction"):
        parts.append(str(p["direction"]))
    if isinstance(p.get("strain"), int | float):
        parts.append(f"strain {p['strain']:.3e}")
    if isinstance(p.get("broken_bonds"), int | float):
        parts.append(f"broken {int(p['broken_bonds'])}")
    return parts


def _draw_job(bar: Any, job: Job) -> None:
    p = job.progress or {}
    frac = p.get("fraction")
    if job.status == SUCCEEDED:
        frac = 1.0
    elif not isinstance(frac, int | float):
        frac = 0.0
    bar.n = round(100 * min(max(float(frac), 0.0), 1.0), 1)
    parts = [job.status, *progress_parts(p)]
    if isinstance(p.get("eta_s"), int | float) and p["eta_s"] >= 0 and not job.done:
        parts.append(f"ETA {int(p['eta_s'])} s")
    bar.set_postfix_str("  ".join(parts), refresh=False)
    bar.refresh()


class Study(_Remote):
    """A spec with a sweep: one job per point. `record` is the API's last answer about it
    (``GET /studies/{id}``: counts, jobs and their summaries, aggregates over seeds)."""

    def __repr__(self) -> str:
        return f"<Study {self.id} {self.name!r} {self.status} {self.counts}>"

    @property
    def counts(self) -> dict[str, int]:
        """Jobs by status, as of the last `refresh()`."""
        counts = self.record.get("counts")
        if isinstance(counts, Mapping):
            return {str(k): int(v) for k, v in counts.items() if isinstance(v, int)}
        out: dict[str, int] = {}
        for j in self.record.get("jobs") or []:
            out[j.get("status", "?")] = out.get(j.get("status", "?"), 0) + 1
        return out

    @property
    def done(self) -> bool:
        """Whether every job had ended at the last `refresh()`."""
        counts = self.counts
        total = sum(counts.values()) or len(self.record.get("jobs") or [])
        return total > 0 and sum(counts.get(s, 0) for s in TERMINAL) >= total

    @property
    def jobs(self) -> list[Job]:
        """The study's jobs in sweep order (records from the study; `Job.refresh()` for the rest)."""
        if "jobs" not in self.record:
            self.refresh()
        return [Job(self.client, {"id": j["job_id"], **j}) for j in self.record.get("jobs") or []]

    def refresh(self) -> Study:
        """Fetch the study again (``GET /studies/{id}``)."""
        self.record = self.client._json("GET", f"/studies/{self.id}")
        return self

    def wait(self, progress: bool = True, *, poll_s: float = 1.0, timeout_s: float | None = None,
             callback: Callable[[Study], None] | None = None) -> Study:
        """Poll every `poll_s` [s] until every job has ended; the study. A tqdm bar (jobs done of
        all, counts by status) with `progress`; TimeoutError past `timeout_s` [s] (the jobs keep
        running); `callback(study)` after every poll."""
        bar = _tqdm(progress, total=max(1, len(self.record.get("jobs") or [])), unit="job",
                    desc=f"study {self.id[:8]}")
        try:
            for _ in _poll(self.refresh, lambda: self.done, poll_s, timeout_s, f"study {self.id}"):
                if callback is not None:
                    callback(self)
                if bar is not None:
                    counts = self.counts
                    bar.total = max(1, sum(counts.values()))
                    bar.n = sum(counts.get(s, 0) for s in TERMINAL)
                    bar.set_postfix_str(", ".join(f"{k} {v}" for k, v in sorted(counts.items()) if v),
                                        refresh=False)
                    bar.refresh()
        finally:
            if bar is not None:
                bar.close()
        return self

    def table(self) -> pd.DataFrame:
        """One row per job (``GET /studies/{id}/table.json``, the same table as ``table.csv``):
        ``point`` (index in the sweep), ``job_id``, each swept parameter but the seed (as
        submitted, SI units), ``seed``, ``status``, then the summary flattened to dotted columns
        (``E_x`` [Pa], ``broken_bonds.tablet``, ``directions.axial.sigma_max`` [Pa], ...): NaN or
        None where a job has no summary yet."""
        import pandas as pd

        body = self.client._json("GET", f"/studies/{self.id}/table.json")
        df = pd.DataFrame(body["data"], columns=body["columns"])
        df.attrs.update(study_id=self.id)
        return df

    def cancel(self) -> Study:
        """Cancel every unfinished job of the study; the study, refreshed."""
        self.record = self.client._json("DELETE", f"/studies/{self.id}")
        return self
