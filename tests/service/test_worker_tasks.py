"""The worker at its service boundary (docs/CONTRACTS-internal.md), with a real Celery worker process
on the real Redis (one DB of it, flushed before and after) and no API: the test plays the backend,
writing `D/jobs/<id>/spec.json` and sending `nacrelab.run_job` by name.

- checkpoints: bit-identical round trip of a nested state, atomic replacement;
- a job runs: result HDF5, outcome.json, progress hash with the contract's JSON fields, heartbeat;
- idempotent redelivery; input errors failed at once and never retried; infrastructure errors
  retried with backoff up to the limit; cancel before and during a run; a path-like job id refused;
- `kill -9` of the pool child mid-job: the message comes back, the job resumes from its checkpoint
  and its curves equal those of an uninterrupted run, exactly.

The first engine job pays the Numba compile (cached in .pytest-data/numba_cache for later runs).
"""

from __future__ import annotations

import json
import os
import signal
import time
import uuid
from pathlib import Path

import h5py
import numpy as np
import pytest
import redis
from harness import (
    bulk_spec,
    curves_of,
    reference_curves,
    service_env,
    start_worker,
    wait_for,
)

from worker.celery_app import enqueue_job, make_app
from worker.checkpoint import HDF5Checkpoint

pytestmark = pytest.mark.e2e

REDIS_DB = int(os.environ.get("NACRELAB_TEST_REDIS_DB", "14"))
URL = f"redis://127.0.0.1:6379/{REDIS_DB}"


needs_engine = pytest.mark.e2e  # the real engine runs every job


# ---- checkpoint store, in process -------------------------------------------------------------


def test_checkpoint_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    state = {
        "done": {"axial": {"x": rng.random((5, 3)), "n": 7, "flag": True, "name": "axial"}},
        "current": "transverse",
        "current_state": {"v": rng.random(4).astype(np.float32), "pairs": np.arange(6, dtype=np.int64).reshape(3, 2),
                          "t": 1.0 / 3.0, "empty": np.zeros((0, 6)), "nan": float("nan"), "none": None,
                          "scalar0d": np.array(2.5), "np_int": np.int32(4), "tags": ["a", "b"],
                          "weird/key%": 1, "": 2, ".": 3},
        "steps_before": 0,
    }
    ck = HDF5Checkpoint(tmp_path / "checkpoint.h5", interval_s=2.0, spec_sha256="abc")
    assert ck.load() is None
    ck.save(state)
    ck.save(state)  # replaces the previous one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.h5"]  # no temp file left
    got = HDF5Checkpoint(tmp_path / "checkpoint.h5", spec_sha256="abc").load()
    cs, gs = state["current_state"], got["current_state"]
    assert set(gs) == set(cs)
    for k, v in cs.items():
        if isinstance(v, np.ndarray):
            assert gs[k].dtype == v.dtype and gs[k].shape == v.shape and np.array_equal(gs[k], v), k
        elif isinstance(v, float) and v != v:
            assert isinstance(gs[k], float) and gs[k] != gs[k]
        else:
            assert gs[k] == v and type(gs[k]) is type(v), k
    assert got["done"]["axial"]["n"] == 7 and got["done"]["axial"]["flag"] is True
    assert np.array_equal(got["done"]["axial"]["x"], state["done"]["axial"]["x"])
    assert got["current"] == "transverse" and got["steps_before"] == 0
    # a checkpoint of another spec, or a damaged file, is never resumed
    assert HDF5Checkpoint(tmp_path / "checkpoint.h5", spec_sha256="other").load() is None
    (tmp_path / "bad.h5").write_bytes(b"not hdf5")
    assert HDF5Checkpoint(tmp_path / "bad.h5").load() is None


def test_a_checkpoint_of_other_code_or_without_a_code_key_is_refused(tmp_path: Path) -> None:
    """Checkpoints are keyed on the code key (package version + hash of the engine sources and
    calibration table): a state saved by other engine code is never resumed, nor one that records
    no key (written before keys were recorded)."""
    from engine.provenance import code_key

    path = tmp_path / "checkpoint.h5"
    state = {"x": np.arange(4.0), "n": 3}
    HDF5Checkpoint(path, spec_sha256="abc", code_key="0.0.0+0123456789abcdef").save(state)
    with h5py.File(path, "r") as f:
        assert f.attrs["code_key"] == "0.0.0+0123456789abcdef"
    same = HDF5Checkpoint(path, spec_sha256="abc", code_key="0.0.0+0123456789abcdef")
    assert same.load()["n"] == 3 and same.loaded
    ours = HDF5Checkpoint(path, spec_sha256="abc")  # the default: this process's code key
    assert ours.code_key == code_key()
    assert ours.load() is None and not ours.loaded
    ours.save(state)  # the next save replaces the refused file with one of this code
    assert HDF5Checkpoint(path, spec_sha256="abc").load()["n"] == 3
    with h5py.File(path, "r+") as f:
        del f.attrs["code_key"]
    assert HDF5Checkpoint(path, spec_sha256="abc").load() is None


def test_the_first_terminal_outcome_stands(tmp_path: Path) -> None:
    """The backend may fail a job as lost while a late copy still finishes it: the first outcome
    written stays, and a result file is left only beside a succeeded outcome."""
    from worker import job

    job_id = "a" * 32
    files = job.job_files(job_id, tmp_path)
    files.dir.mkdir(parents=True)
    backend = {"status": "failed", "summary": None, "error": "worker lost", "attempt": 3, "written_by": "backend"}
    files.outcome.write_text(json.dumps(backend))
    files.result.parent.mkdir(parents=True)
    files.result.write_bytes(b"late result")
    got = job.finish(job_id, "succeeded", summary={"x": 1}, attempt=4, data=tmp_path, r=job.Redis(URL))
    assert got["status"] == "failed" and json.loads(files.outcome.read_text()) == backend
    assert not files.result.exists()
    assert sorted(p.name for p in files.dir.iterdir()) == ["outcome.json"]  # no temp file left


# ---- a real worker ----------------------------------------------------------------------------


def test_a_shutdown_request_saves_at_the_next_chunk_then_exits(tmp_path: Path) -> None:
    """The pool child's terminate signal only sets a flag (worker/tasks.py): the next progress call
    asks the checkpoint for a save at this chunk boundary, the one after raises billiard's exit
    (SystemExit with -(256 - signum)), never earlier, so the saved state is the newest one."""
    from worker import job

    ckpt = HDF5Checkpoint(tmp_path / "c.h5", interval_s=1e9)
    prog = job.Progress(job.Redis(URL), f"shutdown-{uuid.uuid4().hex}", "tok", 1, RuntimeError, checkpoint=ckpt)
    info = {"direction": "axial", "step": 10, "fraction": 0.1}
    try:
        prog(info)
        assert ckpt.save_now is False  # nothing asked yet
        job.request_shutdown(signal.SIGQUIT)
        prog(info)
        assert ckpt.save_now is True
        ckpt.save({"x": np.arange(3)})  # what engine.run does at the boundary when save_now is set
        assert ckpt.save_now is False and ckpt.saves == 1
        with pytest.raises(job.WorkerShutdown) as stop:
            prog(info)
        assert stop.value.code == -(256 - signal.SIGQUIT)
    finally:
        job._SHUTDOWN["signum"] = 0


@pytest.fixture(scope="module")
def rdb() -> redis.Redis:
    r = redis.Redis.from_url(URL, decode_responses=True)
    r.ping()
    r.flushdb()
    yield r
    r.flushdb()


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("worker-data")


@pytest.fixture(scope="module")
def env(data: Path) -> dict[str, str]:
    return service_env(data, URL)


@pytest.fixture(scope="module")
def worker(env: dict[str, str], data: Path, rdb: redis.Redis):
    proc = start_worker(env, data / "worker.log", threads=1)
    yield proc
    proc.stop()


@pytest.fixture(scope="module")
def celery_app():
    return make_app(broker=URL)


def new_job(data: Path, spec: dict | None) -> str:
    job_id = uuid.uuid4().hex
    d = data / "jobs" / job_id
    d.mkdir(parents=True)
    if spec is not None:
        (d / "spec.json").write_text(json.dumps(spec))
    return job_id


def outcome(data: Path, job_id: str, timeout_s: float = 120.0) -> dict:
    path = data / "jobs" / job_id / "outcome.json"
    wait_for(path.exists, timeout_s, 0.1, f"the outcome of {job_id}")
    return json.loads(path.read_text())


def progress(rdb: redis.Redis, job_id: str) -> dict:
    return {k: json.loads(v) for k, v in rdb.hgetall(f"nacrelab:progress:{job_id}").items()}


def test_bad_spec_fails_at_once_and_is_not_retried(worker, celery_app, data: Path, rdb: redis.Redis) -> None:
    spec = bulk_spec()
    spec["tablet"]["poisson_ratio"] = 0.45
    job_id = new_job(data, spec)
    enqueue_job(job_id, celery_app=celery_app)
    out = outcome(data, job_id, 60)
    assert out["status"] == "failed" and out["summary"] is None and out["attempt"] == 1
    assert "tablet.poisson_ratio" in out["error"] and "0.45" in out["error"], out["error"]
    time.sleep(1.0)  # a retry would have been scheduled by now (base backoff 0.5 s)
    assert (data / "jobs" / job_id / "deliveries").read_text().strip() == "1"
    assert f"job {job_id}: infrastructure error" not in worker.output()
    assert progress(rdb, job_id)["status"] == "failed"


def test_infrastructure_error_is_retried_with_backoff_then_fails(worker, celery_app, data: Path) -> None:
    job_id = new_job(data, None)  # the spec file is missing: the data volume is broken, not the input
    enqueue_job(job_id, celery_app=celery_app)
    out = outcome(data, job_id, 60)
    assert out["status"] == "failed"
    assert out["error"].startswith("infrastructure error after 3 tries") and "spec.json" in out["error"]
    assert out["attempt"] == 3
    log = worker.output()
    assert f"job {job_id}: infrastructure error" in log and "retry 1/2" in log and "retry 2/2" in log


def test_cancel_flag_before_start(worker, celery_app, data: Path, rdb: redis.Redis) -> None:
    job_id = new_job(data, bulk_spec())
    rdb.set(f"nacrelab:cancel:{job_id}", "1")
    enqueue_job(job_id, celery_app=celery_app)
    out = outcome(data, job_id, 60)
    assert out["status"] == "cancelled" and out["error"] is None
    assert not (data / "results" / f"{job_id}.h5").exists()


def test_terminal_outcome_makes_redelivery_a_no_op(worker, celery_app, data: Path) -> None:
    job_id = new_job(data, bulk_spec())
    path = data / "jobs" / job_id / "outcome.json"
    path.write_text(json.dumps({"status": "succeeded", "summary": {"x": 1}, "error": None, "attempt": 1}))
    before = path.stat().st_mtime_ns
    enqueue_job(job_id, celery_app=celery_app)
    wait_for(lambda: f"job {job_id} already succeeded" in worker.output(), 30, 0.1, "the worker to skip it")
    assert path.stat().st_mtime_ns == before
    assert not (data / "jobs" / job_id / "deliveries").exists()


def test_path_like_job_id_is_refused(worker, celery_app, data: Path) -> None:
    enqueue_job("../../escape", celery_app=celery_app)
    wait_for(lambda: "invalid job id '../../escape'" in worker.output(), 30, 0.1, "the refusal")
    assert not (data.parent / "escape").exists()


def test_messages_are_json_only(worker, celery_app, data: Path) -> None:
    job_id = new_job(data, bulk_spec())
    celery_app.send_task("nacrelab.run_job", args=[job_id], queue="jobs", serializer="pickle")
    wait_for(lambda: "untrusted content" in worker.output(), 30, 0.1,
             "the refusal of a pickle message")
    time.sleep(0.5)
    assert not (data / "jobs" / job_id / "outcome.json").exists()


# ---- with the engine --------------------------------------------------------------------------


@needs_engine
def test_job_runs_with_progress_heartbeat_and_result(worker, celery_app, data: Path, rdb: redis.Redis) -> None:
    job_id = new_job(data, bulk_spec(300, seed=11))
    enqueue_job(job_id, celery_app=celery_app)
    seen_heartbeat = wait_for(lambda: rdb.exists(f"nacrelab:heartbeat:{job_id}")
                              or (data / "jobs" / job_id / "outcome.json").exists(), 600, 0.05, "a heartbeat")
    out = outcome(data, job_id, 600)
    assert out["status"] == "succeeded", out
    assert seen_heartbeat
    assert out["summary"]["particles"] > 0 and out["error"] is None and out["attempt"] == 1
    with h5py.File(data / "results" / f"{job_id}.h5", "r") as f:
        assert f.attrs["status"] == "succeeded"
        assert f["curves/axial/stress"].shape[1] == 6
        attrs = dict(f.attrs)
    # provenance, stamped by the worker: in the summary and as root attributes of the result
    from engine import provenance

    s = out["summary"]
    assert s["code_version"]["key"] == provenance.code_key() == json.loads(attrs["code_version"])["key"]
    assert s["code_version"]["numbers_hash"] == provenance.numbers_hash()
    assert s["libraries"] == json.loads(attrs["libraries"]) and s["libraries"]["numba"]
    assert s["threads"] == int(attrs["threads"]) == 1  # the worker's --threads
    assert s["host"] == attrs["host"] and s["host"]
    assert s["spec_hash"] == attrs["spec_hash"] == provenance.spec_hash(bulk_spec(300, seed=11, name="other"))
    assert json.loads(attrs["summary"])["spec_hash"] == s["spec_hash"]
    p = progress(rdb, job_id)
    assert p["status"] == "succeeded"
    assert {"status", "updated", "attempt"} <= set(p)
    assert not rdb.exists(f"nacrelab:heartbeat:{job_id}")
    wait_for(lambda: not (data / "jobs" / job_id / "checkpoint.h5").exists(), 10, 0.05, "the checkpoint's removal")
    # delivered again (e.g. after a lost ack): nothing is recomputed or rewritten
    mtime = (data / "jobs" / job_id / "outcome.json").stat().st_mtime_ns
    enqueue_job(job_id, celery_app=celery_app)
    wait_for(lambda: f"job {job_id} already succeeded" in worker.output(), 30, 0.1, "the skip")
    assert (data / "jobs" / job_id / "outcome.json").stat().st_mtime_ns == mtime


@needs_engine
def test_numba_lives_in_the_pool_child_only_with_the_thread_count(worker, celery_app, data: Path) -> None:
    """The prefork parent never loads Numba (so it can fork a fresh child at any time); the child
    that runs jobs has it, with NUMBA_NUM_THREADS from `--threads`."""
    job_id = new_job(data, bulk_spec(300, seed=15))
    enqueue_job(job_id, celery_app=celery_app)
    out = outcome(data, job_id, 600)
    assert out["status"] == "succeeded" and out["numba_threads"] == 1, out

    def maps(pid: int) -> str:
        return Path(f"/proc/{pid}/maps").read_text()

    assert "numba" not in maps(worker.pid)
    assert any("numba" in maps(pid) for pid in worker.children())


def test_default_threads_divide_the_cores_between_workers(monkeypatch: pytest.MonkeyPatch) -> None:
    from nacrelab.cmd_worker import available_cores, default_threads

    monkeypatch.setenv("NACRELAB_WORKERS_PER_HOST", "1")
    assert default_threads() == available_cores()
    assert default_threads(2) == max(1, available_cores() // 2)
    assert default_threads(10 * available_cores()) == 1


@needs_engine
def test_cancel_during_a_run(worker, celery_app, data: Path, rdb: redis.Redis) -> None:
    # ~20 s of loading (both directions to failure) against a cancel read within one ~1 s chunk: the
    # 600-particle axial job used before (a few seconds) failed here once after tests/service/test_faults.py
    job_id = new_job(data, bulk_spec(2000, seed=12, loading={"directions": ["axial", "transverse"],
                                                              "max_strain": None}))
    enqueue_job(job_id, celery_app=celery_app)
    wait_for(lambda: progress(rdb, job_id).get("step", 0) > 0, 600, 0.05, "the run to start")
    rdb.set(f"nacrelab:cancel:{job_id}", "1")
    out = outcome(data, job_id, 60)
    assert out["status"] == "cancelled"
    assert not (data / "results" / f"{job_id}.h5").exists()


@needs_engine
def test_kill9_pool_child_resumes_from_checkpoint_exactly(worker, celery_app, data: Path, rdb: redis.Redis,
                                                          tmp_path: Path) -> None:
    spec = bulk_spec(600, seed=13)
    job_id = new_job(data, spec)
    enqueue_job(job_id, celery_app=celery_app)
    ckpt = data / "jobs" / job_id / "checkpoint.h5"
    wait_for(ckpt.exists, 600, 0.05, "a first checkpoint")
    children = worker.children()
    assert children, "no pool child"
    for pid in children:  # the ForkPoolWorker running the job (its heartbeat sidecar sees EOF)
        os.kill(pid, signal.SIGKILL)
    out = outcome(data, job_id, 600)
    assert out["status"] == "succeeded", out
    assert out["resumed"] is True and out["attempt"] == 2, out
    assert out["summary"]["resumed_from_checkpoint"] is True
    got = curves_of(data / "results" / f"{job_id}.h5")
    ref = reference_curves(spec, tmp_path)
    assert set(got) == set(ref)
    for k in ref:
        assert np.array_equal(got[k], ref[k], equal_nan=True), k


def test_progress_callback_enforces_the_wall_time_deadline() -> None:
    """The job's wall time limit is also checked in the progress callback, where no finaliser or
    weakref callback can swallow it (Celery's soft limit arrives as a signal: raised while a weakref
    callback runs, Python drops the exception and the job would go on to succeed)."""
    from worker import job

    r = job.Redis(URL)
    ok = job.Progress(r, "deadline-test", "t", 1, job.JobCancelled, deadline=time.monotonic() + 60.0)
    ok({"step": 1, "fraction": 0.1})  # before the deadline: nothing raised
    late = job.Progress(r, "deadline-test", "t", 1, job.JobCancelled, deadline=time.monotonic() - 1e-3)
    with pytest.raises(job.WallTimeLimitExceeded, match="wall time limit exceeded"):
        late({"step": 2, "fraction": 0.2})
    redis.Redis.from_url(URL).delete("nacrelab:progress:deadline-test")


@needs_engine
def test_wall_time_limit_fails_the_job_with_the_reason(worker, celery_app, data: Path) -> None:
    job_id = new_job(data, bulk_spec(800, seed=14))
    enqueue_job(job_id, time_limit_s=1.5, celery_app=celery_app)  # the user's limit, as the backend sends it
    out = outcome(data, job_id, 120)
    assert out["status"] == "failed" and "wall time limit exceeded" in out["error"], out
    assert not (data / "results" / f"{job_id}.h5").exists()


def test_engine_defects_are_told_from_infrastructure_faults():
    """A programming error raised in engine code on an accepted spec fails the job at once (a
    retry repeats it); the same exception type raised in worker code (checkpoint store, progress
    callback) stays an infrastructure fault that the task retries. Real tracebacks, no mocks."""
    from engine.metrics import fracture_metrics
    from worker import job

    try:
        fracture_metrics(np.array([]), np.array([]), np.array([]))  # numpy raises inside engine code
    except ValueError as exc:
        assert isinstance(exc, job.PROGRAMMING_ERRORS) and job.raised_by_engine_code(exc)
    else:
        raise AssertionError("fracture_metrics of an empty curve should raise")
    try:
        job.job_files("../not-an-id")  # raised by worker code
    except Exception as exc:  # noqa: BLE001 - whatever it raises, it is not the engine's
        assert not job.raised_by_engine_code(exc)
    try:
        raise KeyError("here")
    except KeyError as exc:
        assert not job.raised_by_engine_code(exc)


def test_a_checkpoint_the_engine_cannot_resume_is_discarded_and_the_job_reruns(worker, celery_app,
                                                                               data: Path) -> None:
    """A readable checkpoint of the right spec whose state the engine cannot use (e.g. written by an
    older engine) must not fail the job: the attempt that loaded it discards it and the retry runs
    afresh to success."""
    from worker.job import spec_sha256

    spec = bulk_spec()
    job_id = new_job(data, spec)
    ck = HDF5Checkpoint(data / "jobs" / job_id / "checkpoint.h5", spec_sha256=spec_sha256(spec))
    ck.save({"runner.done": "", "runner.current": "axial", "axial::run.direction": "x"})  # keys missing
    enqueue_job(job_id, celery_app=celery_app)
    out = outcome(data, job_id, 180)
    assert out["status"] == "succeeded", out
    assert out["attempt"] == 2  # the first delivery hit the bad state, the retry started afresh
    assert f"job {job_id}: engine error on a resumed run" in worker.output()


@needs_engine
def test_a_checkpoint_of_other_code_is_refused_and_the_job_restarts(worker, celery_app, data: Path) -> None:
    """After an engine change a job delivered again must not resume the old code's state: a real,
    resumable checkpoint of this very spec, saved under another code key, is refused by the worker
    (a warning in its log) and the job runs from the start."""
    import engine
    from worker.job import spec_sha256

    spec = bulk_spec(300, seed=16)
    job_id = new_job(data, spec)
    path = data / "jobs" / job_id / "checkpoint.h5"
    other = "0.0.0+0123456789abcdef"
    writer = HDF5Checkpoint(path, interval_s=0.0, spec_sha256=spec_sha256(spec), code_key=other)
    engine.run(spec, checkpoint=writer)  # saves at every chunk; the last save stays on disk
    assert writer.saves > 0 and path.exists()
    assert HDF5Checkpoint(path, spec_sha256=spec_sha256(spec), code_key=other).load() is not None
    enqueue_job(job_id, celery_app=celery_app)
    out = outcome(data, job_id, 600)
    assert out["status"] == "succeeded", out
    assert out["resumed"] is False and out["attempt"] == 1, out
    assert out["summary"]["resumed_from_checkpoint"] is False
    assert f"checkpoint {path} was written by other code (code key '{other}'" in worker.output()
    # the job is final: its checkpoint is gone. The worker removes it just after it writes the outcome
    # (a crash in between leaves a stale file, never a lost state), so the outcome can be read a moment
    # before: allow that moment (10 s on a loaded machine; it is milliseconds on an idle one)
    deadline = time.monotonic() + 10.0
    while path.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not path.exists()
