"""Where a worker keeps a job's files: the shared data directory, or the API (a remote worker).

`worker/job.py` runs a job against a store; the two stores hold the same files of
`contract.jobfiles` (spec, outcome, deliveries, checkpoint, result), and who owns them differs:

- `LocalStore`: the worker shares the API's data directory `D` (a volume, a network file system)
  and reads and writes `D/jobs/<id>/...` and `D/results/<id>.h5` in place (the default).
- `RemoteStore`: the worker has only the broker, the API URL and a worker token
  (`contract.worker_api`). The API owns every job file; the worker owns a scratch directory (its own
  `NACRELAB_DATA_DIR`: engine caches, the running job's checkpoint and result before upload). The
  spec and the outcome go through the API; each checkpoint is uploaded after it is saved (the API's
  copy is what any worker resumes from); the result is uploaded, with its SHA-256, before the
  outcome that records it.

`store_for(job_id)` picks the store from the environment (`worker.api_client.remote_settings`).
"""

from __future__ import annotations

import logging
import os
import shutil
import time
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from contract.config import data_dir
from contract.integrity import file_sha256
from contract.jobfiles import JobFiles, bump_deliveries, read_deliveries, read_outcome, read_spec, write_outcome
from contract.worker_api import TRACE_BATCH_LINES, TRACE_FLUSH_S
from worker.api_client import ApiError, WorkerApi, remote_settings
from worker.checkpoint import HDF5Checkpoint

log = logging.getLogger("nacrelab.worker")


class LocalStore:
    """A job's files in the shared data directory (`data`, default this installation's)."""

    remote = False

    def __init__(self, job_id: str, data: Path | None = None) -> None:
        self.job_id = job_id
        self.files = JobFiles.of(data or data_dir(), job_id)  # BadJobId for an id that is not a plain name

    @property
    def trace(self) -> Path | None:
        return self.files.trace

    @property
    def result(self) -> Path:
        """Where the engine's result file is written."""
        return self.files.result

    def outcome(self) -> dict[str, Any] | None:
        return read_outcome(self.files.outcome)

    def spec(self) -> Any:
        return read_spec(self.files.spec)  # OSError: infrastructure

    def bump_deliveries(self) -> int:
        return bump_deliveries(self.files.deliveries)

    def deliveries(self) -> int:
        return read_deliveries(self.files.deliveries)

    def checkpoint(self, **kwargs: Any) -> HDF5Checkpoint:
        return HDF5Checkpoint(self.files.checkpoint, **kwargs)

    def publish_result(self) -> str:
        """The result is in place already: its SHA-256, for the outcome."""
        return file_sha256(self.files.result)

    def write_outcome(self, status: str, **fields: Any) -> dict[str, Any] | None:
        """The outcome written, or None when another writer decided first (`contract.jobfiles`)."""
        return write_outcome(self.files.outcome, status, **fields)

    def drop_result(self) -> None:
        """Remove the result: another outcome than `succeeded` stands (a result is kept only beside one)."""
        self.files.result.unlink(missing_ok=True)

    def flush_trace(self, force: bool = False) -> None:
        """Nothing to send: the trace is written in place."""

    def cleanup(self) -> None:
        """After the outcome: nothing (the data directory is the API's)."""


class UploadingCheckpoint(HDF5Checkpoint):
    """A checkpoint saved in the scratch directory and uploaded to the API after each save.

    `load` resumes from the API's copy (the last one any worker uploaded), never from a scratch file
    this host may hold from an older attempt; the code-key and spec checks of `HDF5Checkpoint.load`
    apply to it as to any checkpoint. An upload that fails is logged and the run goes on (the next
    save uploads again): the API keeps the previous checkpoint, and losing one only costs a resumed
    run the work since the one before."""

    def __init__(self, path: Path, api: WorkerApi, job_id: str, **kwargs: Any) -> None:
        super().__init__(path, **kwargs)
        self.api, self.job_id = api, job_id
        self.uploads = 0

    def load(self) -> dict[str, Any] | None:
        self.path.unlink(missing_ok=True)
        if not self.api.download(self.job_id, "checkpoint", self.path):  # ApiError: infrastructure, retried
            return None
        return super().load()

    def save(self, state: Mapping[str, Any]) -> None:
        super().save(state)
        try:
            self.api.upload(self.job_id, "checkpoint", self.path, file_sha256(self.path))
            self.uploads += 1
        except ApiError as exc:
            log.warning("job %s: checkpoint not uploaded (%s); the next save tries again", self.job_id, exc)

    def discard(self) -> None:
        super().discard()
        try:
            self.api.delete(self.job_id, "checkpoint")
        except ApiError as exc:  # a stale checkpoint beside a final outcome is never resumed
            log.warning("job %s: checkpoint not deleted on the API (%s)", self.job_id, exc)


class RemoteStore:
    """A job's files behind the API's worker endpoints, with a scratch copy under `scratch`."""

    remote = True

    def __init__(self, job_id: str, api: WorkerApi, scratch: Path | None = None) -> None:
        self.job_id = job_id
        self.api = api
        self.files = JobFiles.of(scratch or data_dir(), job_id)  # scratch paths only
        # this delivery's lines only (the API has the earlier ones): a file of this process and store
        self._trace = self.files.dir / f"trace.{os.getpid()}.{uuid.uuid4().hex[:8]}.jsonl"
        self._trace_offset = 0
        self._trace_sent_at = 0.0

    @property
    def trace(self) -> Path | None:
        """The trace is appended in scratch, then sent (`flush_trace`)."""
        self.files.dir.mkdir(parents=True, exist_ok=True)
        return self._trace

    @property
    def result(self) -> Path:
        return self.files.result

    def outcome(self) -> dict[str, Any] | None:
        return self.api.get_json(self.job_id, "outcome")["outcome"]

    def spec(self) -> Any:
        return self.api.get_json(self.job_id, "spec")

    def bump_deliveries(self) -> int:
        n = int(self.api.post_json(self.job_id, "deliveries")["deliveries"])
        self.files.dir.mkdir(parents=True, exist_ok=True)
        self.files.deliveries.write_text(f"{n}\n")  # for `deliveries()` without a request
        return n

    def deliveries(self) -> int:
        return read_deliveries(self.files.deliveries)

    def checkpoint(self, **kwargs: Any) -> UploadingCheckpoint:
        return UploadingCheckpoint(self.files.checkpoint, self.api, self.job_id, **kwargs)

    def publish_result(self) -> str:
        """Upload the result with its SHA-256 (the API verifies it); the hash, for the outcome."""
        sha = file_sha256(self.files.result)
        self.api.upload(self.job_id, "result", self.files.result, sha)
        return sha

    def write_outcome(self, status: str, **fields: Any) -> dict[str, Any] | None:
        body = {"status": status, **fields}
        answer = self.api.post_json(self.job_id, "outcome", body)
        return answer["outcome"] if answer.get("written") else None

    def drop_result(self) -> None:
        self.files.result.unlink(missing_ok=True)  # the API drops its copy itself

    def flush_trace(self, force: bool = False) -> None:
        """Send the trace lines appended since the last send (at most every TRACE_FLUSH_S unless
        `force`). Best-effort, like the trace itself: a failed send is logged and its lines go with
        the next one."""
        now = time.monotonic()
        if not force and now - self._trace_sent_at < TRACE_FLUSH_S:
            return
        self._trace_sent_at = now
        try:
            with open(self._trace, "rb") as f:
                f.seek(self._trace_offset)
                data = f.read()
        except FileNotFoundError:
            return
        end = data.rfind(b"\n") + 1  # whole lines only
        lines = data[:end].decode("utf-8", "replace").splitlines()
        sent = 0
        try:
            for i in range(0, len(lines), TRACE_BATCH_LINES):
                batch = lines[i:i + TRACE_BATCH_LINES]
                self.api.post_json(self.job_id, "trace", {"lines": batch})
                sent += sum(len(x.encode()) + 1 for x in batch)
        except ApiError as exc:
            log.warning("job %s: trace not sent (%s); the next send tries again", self.job_id, exc)
        self._trace_offset += sent

    def cleanup(self) -> None:
        """The job is final on the API: its scratch files are garbage."""
        self.files.result.unlink(missing_ok=True)
        shutil.rmtree(self.files.dir, ignore_errors=True)


Store = LocalStore | RemoteStore

_API: dict[tuple[str, str], WorkerApi] = {}  # one client per process (made in the pool child)


def store_for(job_id: str, data: Path | None = None) -> Store:
    """The store of this worker: remote when the API URL and worker token are set (and no `data`
    directory is given explicitly), else the shared data directory."""
    remote = None if data is not None else remote_settings()
    if remote is None:
        return LocalStore(job_id, data)
    if remote not in _API:
        _API[remote] = WorkerApi(*remote)
    return RemoteStore(job_id, _API[remote])
