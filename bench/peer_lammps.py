"""Peer comparison: the engine against LAMMPS's BPM package on the same bonded periodic packing (issue 8).

The same packing (`engine.packing.make_packing`, periodic cube, κ = 1.075) is run by both codes
for the same number of steps of the same loading (affine uniaxial strain along x at a constant
strain per step, lateral fixed, the engine's time step):

- `intact`: every bond intact and unbreakable (the elastic part of a run);
- `broken10`: 10 % of the bonds removed at random and contact search on (the post-failure part:
  the engine's broken bonds become frictional contacts; LAMMPS's removed bonds leave the pairs to
  `pair_style granular` Hertz with Mindlin tangential friction).

LAMMPS: `bond_style bpm/rotational` (normal, shear, bending and twist springs with damping;
the engine's Eqs 3-6 stiffnesses at the mean R*), `atom_style bpm/sphere`, `fix nve/bpm/sphere`,
`fix deform ... erate ... remap x`, run by the `lmp` executable of the PyPI `lammps` wheel (an
optional extra: `pip install -e '.[peer]'`, which also brings the `mpich` wheel), 1 and 2 MPI
ranks. The engine: 1 and 2 Numba threads. Throughput = bonds × steps / loop time (LAMMPS's own
"Loop time", setup excluded; the engine's measured steps, compile excluded).

    .venv/bin/pip install -e '.[peer]'
    .venv/bin/python bench/peer_lammps.py --n 20000 --steps 500
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SIGMA_N, SIGMA_T = 1.2e12, 0.24e12  # [Pa] bond parameters (E ≈ 0.56 σ_N: a ceramic)
DENSITY = 3950.0  # [kg/m³]
STRAIN_STEP = 1e-7  # imposed strain per step [-]


def packing(n: int, seed: int = 1):
    from engine.packing import make_packing

    pk = make_packing(n, seed=seed)
    return pk.position, pk.radius, pk.box, pk.pairs


def intact_mask(nb: int, case: str) -> np.ndarray:
    """(nb,) True for the bonds kept: all of them, or 90 % at random (seed 2) for `broken10`."""
    if case == "broken10":
        return np.random.default_rng(2).random(nb) >= 0.10
    return np.ones(nb, bool)


def engine_row(n: int, case: str, threads: int, steps: int) -> dict:
    """One engine measurement in this process (the Numba thread count is set before any kernel)."""
    import numba

    import engine.config  # noqa: F401  (OpenMP wait policy before numba starts its threads)

    numba.set_num_threads(threads)
    from engine.loading import LoadingRun
    from engine.simulation import Simulation

    x, r, box, pairs = packing(n)
    keep = intact_mask(len(pairs), case)
    nb_all = len(pairs)
    sim = Simulation(x, r, box, pairs, np.full(nb_all, SIGMA_N), np.full(nb_all, SIGMA_T), np.full(nb_all, np.inf),
                     density=DENSITY)
    if case == "broken10":
        sim.bonds.broken[~keep] = 1
        sim._enable_contacts()
    run = LoadingRun(sim, "x", "fixed", max_strain=1.0, strain_step_max=STRAIN_STEP, strain_step_initial=STRAIN_STEP,
                     adaptive=False, record_every=10**9)
    t0 = time.perf_counter()
    run.advance(max_steps=2)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    run.advance(max_steps=steps)
    wall = time.perf_counter() - t0
    nb = int(keep.sum())
    return {"code": "engine", "case": case, "cores": threads, "particles": sim.n, "bonds": nb, "steps": steps,
            "loop_s": wall, "bond_steps_per_s": nb * steps / wall, "compile_s": compile_s, "dt": sim.dt,
            "stress_xx": float(sim.stress_voigt()[0]), "contacts": int(len(sim.contacts.pairs))}


def write_lammps_inputs(d: Path, n: int, case: str, steps: int, dt: float) -> tuple[int, int]:
    """Data file and input script for LAMMPS; returns (particles, bonds)."""
    x, r, box, pairs = packing(n)
    keep = intact_mask(len(pairs), case)
    pairs = pairs[keep]
    rs = 2.0 * r[pairs[:, 0]] * r[pairs[:, 1]] / (r[pairs[:, 0]] + r[pairs[:, 1]])  # Eq 2 in radius form
    rstar = float(rs.mean())
    k_n, k_t = 4 * SIGMA_N * rstar, 4 * SIGMA_T * rstar  # Eqs 3-4 [N/m]
    k_tw, k_b = 8 * SIGMA_T * rstar**3, 4 * SIGMA_N * rstar**3  # Eqs 5-6 [N m/rad]
    bx = [float(v) for v in box]
    lines = ["LAMMPS data file (NacreLab peer benchmark)", "", f"{len(x)} atoms", "1 atom types",
             f"{len(pairs)} bonds", "1 bond types", "",
             f"0 {bx[0]!r} xlo xhi", f"0 {bx[1]!r} ylo yhi", f"0 {bx[2]!r} zlo zhi", "", "Atoms # bpm/sphere", ""]
    xs, ds = x.tolist(), (2.0 * r).tolist()
    lines += [f"{i + 1} 0 1 {ds[i]!r} {DENSITY} {xs[i][0]!r} {xs[i][1]!r} {xs[i][2]!r}" for i in range(len(xs))]
    lines += ["", "Bonds", ""]
    lines += [f"{b + 1} 1 {pairs[b, 0] + 1} {pairs[b, 1] + 1}" for b in range(len(pairs))]
    (d / "packing.data").write_text("\n".join(lines) + "\n")
    big = 1e30  # unbreakable
    rmax = float(r.max())
    pair = ("pair_style granular\npair_coeff * * hertz/material 4e11 0.0 0.2 tangential mindlin NULL 0.0 0.5 "
            "damping mass_velocity" if case == "broken10" else "pair_style none")
    script = f"""units si
atom_style bpm/sphere
boundary p p p
newton on off
comm_modify vel yes cutoff {4.5 * rmax!r}
special_bonds lj 0.0 1.0 1.0 coul 0.0 1.0 1.0
read_data packing.data extra/bond/per/atom 30 extra/special/per/atom 60
{pair}
bond_style bpm/rotational break no smooth no
bond_coeff 1 {k_n!r} {k_t!r} {k_tw!r} {k_b!r} {big} {big} {big} {big} 0.0 0.0 0.0 0.0
neighbor {0.2 * rmax!r} bin
neigh_modify every 1 delay 0 check yes
fix 1 all nve/bpm/sphere
fix 2 all deform 1 x erate {STRAIN_STEP / dt!r} remap x
timestep {dt!r}
thermo {steps}
run 2
run {steps}
"""
    (d / "in.peer").write_text(script)
    return len(x), len(pairs)


def lammps_row(n: int, case: str, ranks: int, steps: int, dt: float, lmp: str, mpiexec: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        npart, nb = write_lammps_inputs(d, n, case, steps, dt)
        env = dict(os.environ, OMP_NUM_THREADS="1")
        cmd = [mpiexec, "-n", str(ranks), lmp, "-in", "in.peer", "-log", "log.lammps", "-screen", "none"]
        out = subprocess.run(cmd, cwd=d, capture_output=True, text=True, env=env, timeout=3600)
        log = (d / "log.lammps").read_text() if (d / "log.lammps").exists() else out.stdout + out.stderr
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps", log)
    if len(loops) < 2:
        raise RuntimeError(f"LAMMPS failed ({out.returncode}):\n{log[-3000:]}")
    loop_s, _, st = loops[-1]
    loop_s, st = float(loop_s), int(st)
    return {"code": "LAMMPS BPM", "case": case, "cores": ranks, "particles": npart, "bonds": nb, "steps": st,
            "loop_s": loop_s, "bond_steps_per_s": nb * st / loop_s}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--cases", nargs="+", default=["intact", "broken10"])
    ap.add_argument("--cores", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--engine-one", nargs=2, metavar=("CASE", "THREADS"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.engine_one:
        print("ROW " + json.dumps(engine_row(a.n, a.engine_one[0], int(a.engine_one[1]), a.steps)))
        return 0
    bindir = Path(sys.executable).parent
    lmp = shutil.which("lmp", path=str(bindir)) or shutil.which("lmp")
    mpiexec = shutil.which("mpiexec", path=str(bindir)) or shutil.which("mpiexec")
    if not lmp or not mpiexec:
        print("LAMMPS is not installed: pip install -e '.[peer]' (the lammps and mpich wheels)", file=sys.stderr)
        return 2
    rows = []
    print("| case | code | cores | particles | bonds | steps | loop [s] | bond-steps/s | ns/bond-step | "
          "engine / LAMMPS |\n|" + "---|" * 10, flush=True)
    for case in a.cases:
        for cores in a.cores:
            env = dict(os.environ, NUMBA_NUM_THREADS=str(max(a.cores)))
            out = subprocess.run([sys.executable, __file__, "--n", str(a.n), "--steps", str(a.steps), "--engine-one",
                                  case, str(cores)], capture_output=True, text=True, env=env, cwd=ROOT)
            got = [ln[4:] for ln in out.stdout.splitlines() if ln.startswith("ROW ")]
            if not got:
                print(out.stderr[-2000:])
                return 1
            e = json.loads(got[0])
            lm = lammps_row(a.n, case, cores, a.steps, e["dt"], lmp, mpiexec)
            ratio = e["bond_steps_per_s"] / lm["bond_steps_per_s"]
            for r in (e, lm):
                print(f"| {case} | {r['code']} | {cores} | {r['particles']} | {r['bonds']} | {r['steps']} | "
                      f"{r['loop_s']:.2f} | {r['bond_steps_per_s'] / 1e6:.2f} M | "
                      f"{r['loop_s'] / (r['bonds'] * r['steps']) * 1e9:.1f} | "
                      + (f"{ratio:.2f}x |" if r is lm else "|"), flush=True)
            rows += [e, lm]
    print("\nJSON " + json.dumps(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
