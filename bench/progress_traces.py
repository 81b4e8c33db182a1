"""Record the progress traces the ETA of `contract.progress` is checked on (issue 22).

A trace is every progress report a run's route emits, with the wall-clock time the worker stamps
it with (`worker.job.Progress`: `time.time()` at the callback, the `t` of `contract.progress`'s
trace and of `Estimator.update`), plus the run's start (the call of `engine.run`: the worker's
"building the sample" report) and its end (the call's return: the result is complete), so that the
true remaining time of every report is known. Each case runs on the current default route
(`solver.mode = "auto"`: the static predictor and the near-peak tolerance schedule to failure, the
static solve below the first break) unless it names another.

Cases (600 particles unless `--particles`; the cells of bench/time_to_solution.py, `case_spec`):
- `nacre`, `soft`, `mid`: axial to failure (`max_strain` null), the time-to-solution cases;
- `<cell>_capped`: the cell axially to the strain cap CAPS[cell], about 3/4 of its peak strain, so
  the run ends at its cap: an ETA must be given where the rule of `contract.progress` can (at 600
  particles the loading lasts 1-6 s; `--particles 2000`: 33-83 s); `soft` at its cap is answered by
  the static route on seed 1 (below the first break), `mid` in one report;
- `nacre_capped_2d`: the same cap, both directions (the transverse loading passes its peak first);
- `nacre_moduli`: `solver.mode = "moduli"` (the static route: no report at all).

Written to tests/service/data/progress_traces/<case>[_n<particles>][_seed<s>].json (small JSON:
reports as rows of [t, direction, strain, stress [Pa], broken bonds, steps, fraction], t in seconds
from the start), each with the engine's code version (`engine.provenance.code_version`: package,
numbers hash, commit, dirty) and the machine, cores, Numba threads and load average it ran on. The
stored set (commit 41de11f, 2 cores, another engine run on the other one) was made, with
NUMBA_NUM_THREADS=1 (one core), by

    python bench/progress_traces.py --seeds 1,2 --cases nacre,mid,nacre_capped,mid_capped,soft_capped,nacre_capped_2d
    python bench/progress_traces.py --cases soft,nacre_moduli
    python bench/progress_traces.py --particles 2000 --seeds 1,2 --cases nacre_capped,nacre_capped_2d
    python bench/progress_traces.py --particles 2000 --seeds 3 --cases nacre_capped

(and tests/service/test_live_progress.py replays every file through `contract.progress.Estimator`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.time_to_solution import case_spec  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "tests" / "service" / "data" / "progress_traces"
N = 600
#: the strain caps of the `<cell>_capped` cases: past the first breaks, about 3/4 of the peak strain
#: (nacre 0.60 %, mid 0.25 %, soft 1.58 % on seed 1's packing), so each run ends at its cap unbroken
CAPS = {"nacre": 0.0045, "mid": 0.0019, "soft": 0.012}
CASES = ("nacre", "soft", "mid", "nacre_capped", "mid_capped", "soft_capped", "nacre_capped_2d", "nacre_moduli")


def spec_of(case: str, seed: int = 1, n: int = N) -> dict[str, Any]:
    """The spec of a case (module docstring)."""
    cell, _, kind = case.partition("_")
    if cell not in CAPS or kind not in ("", "capped", "capped_2d", "moduli"):
        raise SystemExit(f"unknown case {case!r}; one of {', '.join(CASES)}")
    spec = case_spec(cell, n, seed)
    spec["name"] = f"progress trace: {case}"
    if kind.startswith("capped"):
        spec["loading"]["max_strain"] = CAPS[cell]
    if kind == "capped_2d":
        spec["loading"]["directions"] = ["axial", "transverse"]
    if kind == "moduli":
        spec["solver"] = {"mode": "moduli"}
    return spec


def record(case: str, seed: int = 1, n: int = N) -> dict[str, Any]:
    """Run the case once and return its trace (module docstring)."""
    import engine
    from engine.provenance import code_version

    spec = spec_of(case, seed, n)
    reports: list[list[Any]] = []
    t0 = time.time()

    def progress(info: dict[str, Any]) -> None:  # what worker.job.Progress receives, stamped as it does
        t = time.time()
        reports.append([round(t - t0, 4), info.get("direction"), info.get("strain"), info.get("stress"),
                        info.get("broken_bonds"), info.get("step"), info.get("fraction")])

    res = engine.run(spec, progress=progress)
    t_end = time.time() - t0
    s = res.summary
    return {"case": case, "seed": seed, "spec": spec, "route": s["route"], "route_reason": s["route_reason"],
            "particles": s["particles"], "t_end": round(t_end, 4),
            "end_reason": {d: v["end_reason"] for d, v in s["directions"].items()},
            "sigma_max": {d: v["sigma_max"] for d, v in s["directions"].items()},
            "strain_at_max": {d: v.get("strain_at_max") for d, v in s["directions"].items()},
            "timings": {k: round(v, 4) for k, v in s["timings"].items()},
            "code_version": code_version(),
            "machine": {"processor": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                        "numba_threads": os.environ.get("NUMBA_NUM_THREADS", "all"),
                        "load_average": [round(x, 2) for x in os.getloadavg()]},
            "recorded": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t0)),
            "columns": ["t", "direction", "strain", "stress", "broken_bonds", "step", "fraction"],
            "reports": reports}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--seeds", default="1", help="packing seeds; a trace of seed s > 1 is <case>_seed<s>.json")
    ap.add_argument("--particles", type=int, default=N, help=f"particles; other than {N}: <case>_n<particles>.json")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    for seed in (int(x) for x in a.seeds.split(",")):
        for case in a.cases.split(","):
            trace = record(case, seed, a.particles)
            name = case + ("" if a.particles == N else f"_n{a.particles}") + ("" if seed == 1 else f"_seed{seed}")
            (a.out / f"{name}.json").write_text(json.dumps(trace, separators=(",", ":")) + "\n")
            print(f"{name}: {trace['route']}, {len(trace['reports'])} reports, {trace['t_end']:.1f} s, "
                  f"end {trace['end_reason']}", flush=True)


if __name__ == "__main__":
    main()
