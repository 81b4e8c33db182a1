"""`LoadingRun`: a quasi-static tension test of a `Simulation` under imposed cell strain.

direction "x" (axial) or "y" (transverse) is loaded in tension. Kernel lateral modes: "fixed" keeps
the other strains at 0 (the RVE tests, Sec. 3.2); "free_3d" (alias "free") drives both other normal
stresses to 0 (uniaxial stress: the calibration tension tests); "free_plane" drives only the in-plane
lateral stress to 0 (Σ_yy under x loading, Σ_xx under y loading) and keeps ε_zz = 0 exactly (the RVE's
plane strain with free lateral faces); "shear" is the pure-shear test of the calibration.
`kernel_lateral` maps a spec's `loading.lateral` to one of these. The run finishes when failure is
complete (after the peak, the axial stress falls below `finish_fraction` of the peak), when the
crack has arrested (after the peak, no bond broke while the imposed strain grew by
`arrest_strain_fraction` times the strain at the peak: the broken-bond count has capped, as for
regime 1's frictional residual stress in Sec. 5; None switches this rule off), or when max_strain
is reached. With `peak_ke_tolerance` set, the Eq 8 tolerance follows a schedule, switched at each
curve record: `peak_ke_tolerance` until `init_broken_bonds` bonds have broken (Σ_init's N) and while
the loaded stress is at least `tail_stress_fraction` of its running peak (where Σ_init and Σ_max are
read), `ke_tolerance` in the post-peak tail below it. State, controller and
curves export to a dict (`get_state`) from which `from_state` resumes bit-identically.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from engine import config
from engine import integrate as K
from engine.control import AXES, configure
from engine.simulation import Simulation

CURVE_KEYS = ("step", "strain", "stress", "lateral_strain", "broken_interface", "broken_tablet", "broken_mixed",
              "kinetic_energy", "ke_normalized", "work_cell", "stored_energy", "friction_energy",
              "damping_energy", "released_energy", "energy_residual", "work_predictor")


def kernel_lateral(lateral: str, geometry_type: str, mode: str | None = None) -> str:
    """The `LoadingRun` lateral mode of a spec's `loading.lateral` on a `geometry.type` (and
    `solver.mode`).

    - "auto": "free_plane" on brick_and_mortar (Sec. 5's uniaxial tension of the plane-strain RVE:
      Σ_yy = 0, ε_zz = 0; its slope is Eq 22's E_x, and its failure regimes are the paper's: docs/
      validation.md, issue 20), except on the sequential-linear route, which has "fixed" only (ε = 0
      across, Sec. 3.2's moduli tests), and on the implicit route, whose free lateral axis does not
      yet reach equilibrium reliably after the cell has cracked (Newton and CG stall on a 600-particle
      cell: docs/benchmarks.md); "free_3d" on bulk;
    - "free": "free_plane" on brick_and_mortar (in-plane lateral stress 0, ε_zz = 0: the paper's
      plane-strain RVE, Sec. 3.1), "free_3d" on bulk (uniaxial stress);
    - "free_3d": "free_3d" on any cell (both lateral stresses 0: the "free" of earlier versions);
    - "fixed": "fixed".
    """
    if geometry_type not in ("brick_and_mortar", "bulk"):
        raise ValueError(f"geometry_type: {geometry_type!r} is not 'brick_and_mortar' or 'bulk'")
    rve = geometry_type == "brick_and_mortar"
    auto_rve = "fixed" if mode in ("sequential_linear", "implicit") else "free_plane"
    table = {"auto": auto_rve if rve else "free_3d", "free": "free_plane" if rve else "free_3d",
             "free_3d": "free_3d", "fixed": "fixed"}
    if lateral not in table:
        raise ValueError(f"lateral: {lateral!r} is not one of {sorted(table)}")
    return table[lateral]


class LoadingRun:
    """Quasi-static loading of `sim` (see module docstring).

    Parameters: direction ("x", "y", "z"; "axial" = x, "transverse" = y), lateral ("fixed",
    "free_3d" (alias "free"), "free_plane" (x or y only), "shear"), max_strain (engineering strain
    cap; None: failure complete or SAFE_MAX_STRAIN), ke_tolerance (Eq 8 tolerance; with
    peak_ke_tolerance set, the post-peak tail's), peak_ke_tolerance (None: ke_tolerance throughout),
    tail_stress_fraction and init_broken_bonds (the schedule of the module docstring),
    strain_step_max / strain_step_min / strain_step_initial (strain increment per step),
    finish_fraction, record_every (steps between curve points), progress (callable receiving a
    dict: strain, stress [Pa], broken, fraction, step), progress_every_s, lateral_gain (the lateral
    servo's gain; None: config.LATERAL_GAIN_PLANE for "free_plane", config.LATERAL_GAIN otherwise).
    """

    def __init__(self, sim: Simulation, direction: str = "x", lateral: str = "fixed",
                 max_strain: float | None = None, ke_tolerance: float = config.KE_TOLERANCE,
                 strain_step_max: float = config.STRAIN_STEP_MAX, strain_step_min: float = config.STRAIN_STEP_MIN,
                 strain_step_initial: float | None = None, finish_fraction: float = config.FINISH_FRACTION,
                 record_every: int = 50, progress: Callable[[dict], None] | None = None,
                 progress_every_s: float = 1.0, lateral_gain: float | None = None,
                 adaptive: bool = True,
                 arrest_strain_fraction: float | None = config.ARREST_STRAIN_FRACTION,
                 peak_ke_tolerance: float | None = None,
                 tail_stress_fraction: float = config.TAIL_STRESS_FRACTION,
                 init_broken_bonds: int = config.INIT_BROKEN_BONDS) -> None:
        self.sim = sim
        self.direction = direction
        self.lateral = lateral
        self.max_strain = max_strain
        self._cap = float(config.SAFE_MAX_STRAIN if max_strain is None else max_strain)
        if lateral_gain is None:
            lateral_gain = config.LATERAL_GAIN_PLANE if lateral == "free_plane" else config.LATERAL_GAIN
        configure(sim, direction, lateral, self._cap, ke_tolerance, strain_step_max, strain_step_min,
                  strain_step_initial, lateral_gain, adaptive)
        self.axis = AXES[direction]
        self.ke_tolerance = float(ke_tolerance)
        self.peak_ke_tolerance = None if peak_ke_tolerance is None else float(peak_ke_tolerance)
        if self.peak_ke_tolerance is not None and not (np.isfinite(self.peak_ke_tolerance)
                                                       and self.peak_ke_tolerance > 0):
            raise ValueError(f"peak_ke_tolerance: must be > 0, got {peak_ke_tolerance}")
        if not (0.0 < tail_stress_fraction <= 1.0):
            raise ValueError(f"tail_stress_fraction: must be in (0, 1], got {tail_stress_fraction}")
        self.tail_stress_fraction = float(tail_stress_fraction)
        self.init_broken_bonds = int(init_broken_bonds)
        self._schedule_tolerance()
        self.finish_fraction = float(finish_fraction)
        self.arrest_strain_fraction = None if arrest_strain_fraction is None else float(arrest_strain_fraction)
        self._last_broken = 0  # broken-bond count at the last record where it grew
        self._last_break_strain = 0.0  # imposed strain at that record
        self.record_every = int(record_every)
        self.progress = progress
        self.progress_every_s = float(progress_every_s)
        self.finished = False
        self.reason = ""
        self.steps = 0
        self.wall_s = 0.0
        self._curve: dict[str, list] = {k: [] for k in CURVE_KEYS}
        self._last_progress = -np.inf

    # -- running ---------------------------------------------------------------------------------
    def advance(self, max_steps: int | None = None, max_wall_s: float | None = None) -> bool:
        """Run until finished, or max_steps more steps, or max_wall_s seconds; True when finished."""
        t0 = time.perf_counter()
        done = 0
        sim = self.sim
        sim.ictrl[K.I_LOADING] = 1  # a free `sim.step` in between switched the loading off
        while not self.finished:
            chunk = self.record_every - (self.steps % self.record_every)
            if max_steps is not None:
                chunk = min(chunk, max_steps - done)
                if chunk <= 0:
                    break
            if max_wall_s is not None and time.perf_counter() - t0 > max_wall_s:
                break
            before = sim.step_count
            code = sim._advance(chunk)
            ran = sim.step_count - before
            done += ran
            self.steps += ran
            if self.steps % self.record_every == 0 or code == K.MAX_STRAIN:
                self._record()
                self._check_finished(code)
                self._schedule_tolerance()
            self._maybe_progress()
        self.wall_s += time.perf_counter() - t0
        if self.finished:
            self._maybe_progress(force=True)
        return self.finished

    def record_last(self) -> None:
        """Record the current state if the curve does not end on it (a run stopped by a step budget
        between records), so that every run that took a step has at least one curve point."""
        if self.sim.step_count > 0 and (not self._curve["step"] or self._curve["step"][-1] != self.sim.step_count):
            self._record()

    def _schedule_tolerance(self) -> None:
        """Set the kernel's Eq 8 tolerance for the steps up to the next record (module docstring)."""
        if self.peak_ke_tolerance is None:
            return
        sim = self.sim
        peak = sim.ctrl[K.C_PEAK]
        near_peak = (sim.broken_count < max(self.init_broken_bonds, 1) or not peak > 0
                     or sim.stress_tensor[4 * self.axis] >= self.tail_stress_fraction * peak)
        sim.ctrl[K.C_TOL] = self.peak_ke_tolerance if near_peak else self.ke_tolerance

    def _check_finished(self, code: int) -> None:
        sim = self.sim
        c = sim.ctrl
        sa = sim.stress_tensor[4 * self.axis]
        peak, eps = c[K.C_PEAK], sim.eps[self.axis]
        nbr = sim.broken_count
        if nbr > self._last_broken:
            self._last_broken, self._last_break_strain = nbr, float(eps)
        # ">=": a burst during a hold can set the peak at the strain being held; the stress then falls
        # (and rings) at that same strain, which must still count as after the peak
        if (nbr > 0 and peak > 0 and eps >= c[K.C_PEAK_STRAIN]
                and sa < self.finish_fraction * peak):
            self.finished, self.reason = True, "failure complete"
        elif (self.arrest_strain_fraction is not None and nbr > 0 and peak > 0 and eps > c[K.C_PEAK_STRAIN]
              and eps - self._last_break_strain > self.arrest_strain_fraction * c[K.C_PEAK_STRAIN]):
            self.finished, self.reason = True, "crack arrested"
        elif code == K.MAX_STRAIN or eps >= self._cap:
            self.finished, self.reason = True, "max_strain"

    def _record(self) -> None:
        sim, cv = self.sim, self._curve
        e = sim.energy()
        br = sim.broken_by_phase()
        cv["step"].append(sim.step_count)
        cv["strain"].append(float(sim.eps[self.axis]))
        cv["stress"].append(sim.stress_voigt())
        cv["lateral_strain"].append(np.array([sim.eps[a] for a in range(3) if a != self.axis]))
        cv["broken_interface"].append(br["interface"])
        cv["broken_tablet"].append(br["tablet"])
        cv["broken_mixed"].append(br["mixed"])
        cv["kinetic_energy"].append(e["kinetic"])
        cv["ke_normalized"].append(sim.normalized_kinetic_energy)
        cv["work_cell"].append(e["work_cell"])
        cv["stored_energy"].append(e["stored"])
        cv["friction_energy"].append(e["friction"])
        cv["damping_energy"].append(e["damping"])
        cv["released_energy"].append(e["released"])
        cv["energy_residual"].append(e["residual"])
        cv["work_predictor"].append(e["work_predictor"])

    def fraction_done(self) -> float:
        """Rough estimate of the fraction done: strain over the cap, or the post-peak stress drop."""
        sim = self.sim
        if self.finished:
            return 1.0
        f = float(sim.eps[self.axis]) / self._cap
        peak = sim.ctrl[K.C_PEAK]
        if sim.broken_count > 0 and peak > 0:
            drop = (1.0 - sim.stress_tensor[4 * self.axis] / peak) / (1.0 - self.finish_fraction)
            f = max(f, 0.5 + 0.5 * drop)
        return float(min(max(f, 0.0), 0.999))

    def _maybe_progress(self, force: bool = False) -> None:
        if self.progress is None:
            return
        now = time.perf_counter()
        if not force and now - self._last_progress < self.progress_every_s:
            return
        self._last_progress = now
        sim = self.sim
        self.progress({"strain": float(sim.eps[self.axis]), "stress": float(sim.stress_tensor[4 * self.axis]),
                       "broken": sim.broken_count, "fraction": self.fraction_done(), "step": sim.step_count,
                       "ke_normalized": sim.normalized_kinetic_energy, "finished": self.finished})

    # -- results ---------------------------------------------------------------------------------
    @property
    def curve(self) -> dict[str, np.ndarray]:
        """Curves so far: strain (m,), stress (m, 6) xx yy zz yz xz xy [Pa], broken_* (m,), kinetic_energy
        [J], energy terms [J] (see CURVE_KEYS)."""
        out = {}
        for k, v in self._curve.items():
            if k == "stress":
                out[k] = np.array(v, dtype=float).reshape(-1, 6)
            elif k == "lateral_strain":
                out[k] = np.array(v, dtype=float).reshape(-1, 2)
            elif k in ("step", "broken_interface", "broken_tablet", "broken_mixed"):
                out[k] = np.array(v, dtype=np.int64)
            else:
                out[k] = np.array(v, dtype=float)
        return out

    @property
    def broken_at_strain(self) -> np.ndarray:
        """(nb,) imposed axial strain at which each bond broke; NaN where intact."""
        return self.sim.bonds.broken_at_strain.copy()

    def particle_broken_bonds(self) -> np.ndarray:
        """(n,) number of broken bonds per particle."""
        return self.sim.particle_broken_bonds()

    @property
    def peak_stress(self) -> float:
        """Peak axial stress so far [Pa] (tracked every step)."""
        return float(self.sim.ctrl[K.C_PEAK])

    # -- checkpoint ------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Simulation state, controller state and curves so far: a dict of arrays and scalars."""
        st = self.sim.get_state()
        st.update({"run.direction": self.direction, "run.lateral": self.lateral,
                   "run.max_strain": np.nan if self.max_strain is None else float(self.max_strain),
                   "run.cap": self._cap, "run.finish_fraction": self.finish_fraction,
                   "run.record_every": self.record_every, "run.finished": int(self.finished),
                   "run.reason": self.reason, "run.steps": self.steps, "run.wall_s": self.wall_s,
                   "run.progress_every_s": self.progress_every_s,
                   "run.arrest_strain_fraction": np.nan if self.arrest_strain_fraction is None
                   else self.arrest_strain_fraction, "run.last_broken": self._last_broken,
                   "run.last_break_strain": self._last_break_strain, "run.ke_tolerance": self.ke_tolerance,
                   "run.peak_ke_tolerance": np.nan if self.peak_ke_tolerance is None else self.peak_ke_tolerance,
                   "run.tail_stress_fraction": self.tail_stress_fraction,
                   "run.init_broken_bonds": self.init_broken_bonds})
        for k, v in self.curve.items():
            st[f"curve.{k}"] = v
        return st

    @classmethod
    def from_state(cls, state: dict, progress: Callable[[dict], None] | None = None) -> LoadingRun:
        """Resume a run exported by `get_state` (bit-identical continuation)."""
        self = cls.__new__(cls)
        self.sim = Simulation.from_state(state)

        def sc(k):
            v = state[k]
            v = v.item() if isinstance(v, np.ndarray | np.generic) else v
            return v.decode() if isinstance(v, bytes) else v  # strings come back as bytes from HDF5

        self.direction = str(sc("run.direction"))
        self.lateral = str(sc("run.lateral"))
        ms = float(sc("run.max_strain"))
        self.max_strain = None if np.isnan(ms) else ms
        self._cap = float(sc("run.cap"))
        self.axis = AXES[self.direction]
        self.finish_fraction = float(sc("run.finish_fraction"))
        af = float(sc("run.arrest_strain_fraction")) if "run.arrest_strain_fraction" in state else np.nan
        self.arrest_strain_fraction = None if np.isnan(af) else af
        self._last_broken = int(sc("run.last_broken")) if "run.last_broken" in state else 0
        self._last_break_strain = float(sc("run.last_break_strain")) if "run.last_break_strain" in state else 0.0
        # a state from before the tolerance schedule ran at one tolerance, the kernel's
        self.ke_tolerance = float(sc("run.ke_tolerance")) if "run.ke_tolerance" in state else float(
            self.sim.ctrl[K.C_TOL])
        pk = float(sc("run.peak_ke_tolerance")) if "run.peak_ke_tolerance" in state else np.nan
        self.peak_ke_tolerance = None if np.isnan(pk) else pk
        self.tail_stress_fraction = (float(sc("run.tail_stress_fraction")) if "run.tail_stress_fraction" in state
                                     else config.TAIL_STRESS_FRACTION)
        self.init_broken_bonds = (int(sc("run.init_broken_bonds")) if "run.init_broken_bonds" in state
                                  else config.INIT_BROKEN_BONDS)
        self.record_every = int(sc("run.record_every"))
        self.finished = bool(sc("run.finished"))
        self.reason = str(sc("run.reason"))
        self.steps = int(sc("run.steps"))
        self.wall_s = float(sc("run.wall_s"))
        self.progress = progress
        self.progress_every_s = float(sc("run.progress_every_s"))
        self._last_progress = -np.inf
        # a state from before the predictor has no work_predictor curve: zeros of its length
        n_rec = len(np.asarray(state["curve.step"]))
        self._curve = {k: list(np.asarray(state[f"curve.{k}"]) if f"curve.{k}" in state else np.zeros(n_rec))
                       for k in CURVE_KEYS}
        return self
