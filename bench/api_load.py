"""API load: 200 job submissions from 10 concurrent clients while a worker is busy.

    .venv/bin/python bench/api_load.py [--n 200] [--clients 10] [--json]

Starts its own service on this machine (a private redis-server on a free port, the API under uvicorn
with the SQLite registry, one Celery worker) in a temporary data directory, one user per client (a
lab sharing the server). A long job is started first and kept running, so the worker is busy and the
API's scheduler is syncing progress the whole time. Then every client submits its share of distinct
specs (different seeds: no deduplication) as fast as it can, and then reads each of its jobs back.

Checks: every submission answered 202 with a new id; every id appears exactly once in the registry
(admin listing); the broker holds no duplicate message. Prints a table of latencies (median, p90,
p99, max) and throughput; `--json` prints the same numbers as JSON. Everything it started is stopped.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "service"))  # the service harness of the tests

import httpx  # noqa: E402
import redis  # noqa: E402
from harness import RedisServer, Service, bulk_spec, wait_for  # noqa: E402


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile (q in [0, 100])."""
    s = sorted(values)
    k = max(0, min(len(s) - 1, int(round(q / 100.0 * len(s) + 0.5)) - 1))
    return s[k]


def stats_ms(values: list[float]) -> dict[str, float]:
    ms = [v * 1000.0 for v in values]
    return {"n": len(ms), "median_ms": statistics.median(ms), "p90_ms": percentile(ms, 90),
            "p99_ms": percentile(ms, 99), "max_ms": max(ms)}


def run_clients(base: str, tokens: list[str], n: int, busy_seed: int) -> dict[str, Any]:
    """Each client (a thread with its own connection) submits its share, then reads its jobs back."""
    clients = len(tokens)
    share = [n // clients + (1 if i < n % clients else 0) for i in range(clients)]
    post_lat: list[list[float]] = [[] for _ in range(clients)]
    get_lat: list[list[float]] = [[] for _ in range(clients)]
    ids: list[list[str]] = [[] for _ in range(clients)]
    codes: list[list[int]] = [[] for _ in range(clients)]
    errors: list[str] = []
    barrier = threading.Barrier(clients + 1)

    def client(i: int) -> None:
        with httpx.Client(base_url=f"{base}/api/v1", timeout=60.0,
                          headers={"Authorization": f"Bearer {tokens[i]}"}) as http:
            http.get("/healthz")  # connect before the clock starts
            barrier.wait()
            for k in range(share[i]):
                seed = 10_000 + i * 1000 + k
                t0 = time.perf_counter()
                try:
                    r = http.post("/jobs", json=bulk_spec(300, seed=seed, name=f"load c{i} #{k}"))
                except httpx.HTTPError as exc:
                    errors.append(f"client {i}: {exc!r}")
                    continue
                post_lat[i].append(time.perf_counter() - t0)
                codes[i].append(r.status_code)
                if r.status_code == 202:
                    ids[i].append(r.json()["id"])
                else:
                    errors.append(f"client {i}: {r.status_code} {r.text[:200]}")
            for job_id in ids[i]:
                t0 = time.perf_counter()
                r = http.get(f"/jobs/{job_id}")
                get_lat[i].append(time.perf_counter() - t0)
                if r.status_code != 200:
                    errors.append(f"client {i}: GET {job_id}: {r.status_code}")

    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    barrier.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    return {
        "post": [x for xs in post_lat for x in xs], "get": [x for xs in get_lat for x in xs],
        "ids": [x for xs in ids for x in xs], "codes": [x for xs in codes for x in xs],
        "errors": errors, "wall_s": wall,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=200, help="submissions in all")
    p.add_argument("--clients", type=int, default=10, help="concurrent clients (one user each)")
    p.add_argument("--busy-particles", type=int, default=4000, help="size of the job that keeps the worker busy")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    a = p.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="nacrelab-load-") as tmp:
        server = RedisServer(Path(tmp) / "redis").start()
        svc = Service(Path(tmp) / "data", server.url, NACRELAB_SOFT_SHUTDOWN_S="1")
        try:
            tokens = [svc.add_user(f"user{i}") for i in range(a.clients)]
            svc.add_user("admin", admin=True)
            svc.start_api()
            svc.start_worker()
            with svc.client("user0") as http:
                busy = http.post("/jobs", json=bulk_spec(a.busy_particles, seed=1, name="busy")).json()["id"]
                svc.wait_job(http, busy, 600, statuses=("running",))
            res = run_clients(svc.base, tokens, a.n, busy)
            with svc.client("admin", timeout_s=120) as admin:
                still_busy = admin.get(f"/jobs/{busy}").json()["status"] == "running"
                listed = admin.get("/jobs", params={"limit": 1000}).json()
                registry = [j["id"] for j in listed["data"] if j["id"] != busy]
                r = redis.Redis.from_url(server.url)
                broker = [json.loads(m)["headers"]["argsrepr"] for m in r.lrange("jobs", 0, -1)]
                unacked = [json.loads(v)[0]["headers"]["argsrepr"] for v in r.hvals("unacked")]
                for job_id in res["ids"] + [busy]:  # stop the queue: the worker would run them all
                    admin.delete(f"/jobs/{job_id}")
                wait_for(lambda: admin.get(f"/jobs/{busy}").json()["status"] == "cancelled", 120, 0.2,
                         "the busy job to stop")
        finally:
            svc.stop()
            server.stop()

    ids = res["ids"]
    lost = sorted(set(ids) - set(registry))
    extra = sorted(set(registry) - set(ids))
    dup_registry = len(registry) - len(set(registry))
    messages = broker + unacked
    dup_broker = len(messages) - len(set(messages))
    post, get = stats_ms(res["post"]), stats_ms(res["get"]) if res["get"] else {}
    out = {
        "submissions": a.n, "clients": a.clients, "accepted_202": res["codes"].count(202),
        "distinct_ids": len(set(ids)), "lost": len(lost), "unexpected": len(extra),
        "duplicated_in_registry": dup_registry, "duplicated_in_broker": dup_broker,
        "errors": res["errors"][:10], "worker_busy_throughout": still_busy,
        "wall_s": res["wall_s"], "post": post, "get": get,
        "throughput_post_per_s": len(res["post"]) / res["wall_s"] if res["wall_s"] else 0.0,
        "machine": f"{platform.machine()}, {platform.python_version()}, {__import__('os').cpu_count()} cores",
    }
    if a.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"API load: {a.n} submissions from {a.clients} concurrent clients while a worker is busy "
              f"(SQLite registry, one uvicorn process; {out['machine']})\n")
        print("| request | n | median [ms] | p90 [ms] | p99 [ms] | max [ms] |")
        print("|---|---|---|---|---|---|")
        for name, s in (("POST /api/v1/jobs", post), ("GET /api/v1/jobs/{id}", get)):
            if s:
                print(f"| {name} | {s['n']} | {s['median_ms']:.1f} | {s['p90_ms']:.1f} | {s['p99_ms']:.1f} | "
                      f"{s['max_ms']:.1f} |")
        print(f"\naccepted {out['accepted_202']}/{a.n}, distinct ids {out['distinct_ids']}, lost {len(lost)}, "
              f"duplicated (registry/broker) {dup_registry}/{dup_broker}, errors {len(res['errors'])}, "
              f"worker busy throughout: {still_busy}; wall {res['wall_s']:.1f} s "
              f"({out['throughput_post_per_s']:.0f} submissions/s, reads included)")
    ok = (out["accepted_202"] == a.n and not lost and not extra and not dup_registry and not dup_broker
          and not res["errors"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
