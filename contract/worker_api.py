"""The worker endpoints of the API, as the API (`backend/api/routes/worker.py`) serves them and a remote
worker (`worker/remote.py`) calls them: paths, headers, the worker's environment. One definition, so
neither side imports the other.

A remote worker has the broker URL (Redis: messages, progress, heartbeats, locks, cancel flags, as
any worker) but no share of the API's data directory. Every file of `contract.jobfiles` that a
worker reads or writes goes through these endpoints instead, and the API keeps it where a local
worker would have written it:

    GET    {PREFIX}/jobs/{id}/spec         the spec (JSON)
    GET    {PREFIX}/jobs/{id}/outcome      {"outcome": <the outcome> or null}
    POST   {PREFIX}/jobs/{id}/outcome      the terminal outcome (JSON body); answers the outcome that
                                           stands (the first written wins)
    POST   {PREFIX}/jobs/{id}/deliveries   counts one more delivery; answers {"deliveries": n}
    GET    {PREFIX}/jobs/{id}/checkpoint   the checkpoint (HDF5 bytes); 404 when there is none
    PUT    {PREFIX}/jobs/{id}/checkpoint   replaces it (body: HDF5 bytes, header SHA256_HEADER)
    DELETE {PREFIX}/jobs/{id}/checkpoint   removes it
    PUT    {PREFIX}/jobs/{id}/result       the result file (HDF5 bytes, header SHA256_HEADER); only
                                           while the job has no outcome
    POST   {PREFIX}/jobs/{id}/trace        {"lines": [...]}: progress trace lines to append
                                           (`contract.progress`), at most TRACE_BATCH_LINES a request

An upload whose bytes do not hash to its SHA256_HEADER is refused (400) and nothing stored changes.
Only a worker token (`nacrelab worker-token add NAME`, sent as `Authorization: Bearer`) is accepted
there, and a worker token is accepted nowhere else.
"""

from __future__ import annotations

#: Every worker endpoint is under this prefix (the public REST prefix plus `/worker`).
PREFIX = "/api/v1/worker"
#: The hex SHA-256 of an upload's body, checked by the API before anything is stored.
SHA256_HEADER = "X-Content-SHA256"
#: Worker tokens start with this (user tokens with `nl_`): a log line or a mistake shows which kind.
TOKEN_PREFIX = "nlw_"

#: The remote worker's environment: the API's base URL (`https://nacrelab.lab.example.org`) and the
#: worker token. Secrets by environment only, never on a command line.
API_URL_ENV = "NACRELAB_API_URL"
WORKER_TOKEN_ENV = "NACRELAB_WORKER_TOKEN"

#: An HDF5 file begins with this signature (at offset 0 for the files h5py writes): an upload that
#: does not is refused before it can replace a good file.
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


#: A remote worker sends its trace (one line per progress report, about one a second) every
#: TRACE_FLUSH_S seconds [s], at most TRACE_BATCH_LINES lines a request (a line is under 200 bytes, so
#: a request stays far below the API's body limit).
TRACE_FLUSH_S = 2.0
TRACE_BATCH_LINES = 2000


def job_path(job_id: str, what: str) -> str:
    """The path of one worker endpoint of job `job_id` (`what`: spec, outcome, deliveries,
    checkpoint, result)."""
    return f"{PREFIX}/jobs/{job_id}/{what}"
