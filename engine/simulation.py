"""`Simulation`: a bonded periodic packing, validated at setup, advanced by the compiled step loop.

The Python driver owns the state (`engine.state`), checks the input (`SetupError` before any step),
calls `engine.integrate.run_steps` for many steps at a time, rebuilds the contact list when the
kernel asks, and turns kernel failure codes into `SimulationError`.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
from numpy.typing import ArrayLike

from engine import config
from engine import integrate as K
from engine.bond_law import ContactLaw, break_force, effective_radius, stiffnesses
from engine.cell import branch_vectors
from engine.contact import empty_contacts, rebuild_contacts
from engine.csr import build_csr
from engine.energy import energy_terms
from engine.errors import SetupError, SimulationError
from engine.neighbors import contact_candidates, pair_keys
from engine.state import (
    H_DIST,
    H_NORMAL,
    N_HISTORY,
    N_PARAMS,
    P_BREAK,
    P_FRAC,
    P_KB,
    P_KN,
    P_KT,
    P_KTC,
    P_KTW,
    P_L0,
    P_RSTAR,
    BondState,
    ParticleState,
    arrays_of,
    restore,
)
from engine.stress import to_voigt


def _arr(name: str, a, shape_tail: tuple, dtype=float) -> np.ndarray:
    try:
        out = np.ascontiguousarray(np.array(a, dtype=dtype, copy=True))
    except (TypeError, ValueError) as exc:
        raise SetupError(f"{name}: cannot be read as an array of {np.dtype(dtype).name} ({exc})") from exc
    if out.ndim != 1 + len(shape_tail) or out.shape[1:] != shape_tail:
        raise SetupError(f"{name}: expected shape (*, {', '.join(map(str, shape_tail))}), got {out.shape}"
                         if shape_tail else f"{name}: expected a 1-D array, got shape {out.shape}")
    if dtype is float and not np.all(np.isfinite(out)):
        bad = int(np.flatnonzero(~np.isfinite(out.reshape(len(out), -1)).all(axis=1))[0])
        raise SetupError(f"{name}: non-finite value (NaN or inf) at index {bad}")
    return out


class Simulation:
    """A bonded-particle DEM sample in a periodic orthorhombic cell (Secs. 2.1-2.3).

    Parameters
    ----------
    position : (n, 3) [m] particle centres, inside [0, box).
    radius : (n,) [m].
    box : (3,) [m] periodic cell lengths.
    pairs : (nb, 2) int bonded pairs; each bond is stress-free at creation (rest length = its
        current minimum-image length).
    sigma_n, sigma_t, strength : (nb,) [Pa] per-bond sigma_N*, sigma_T*, sigma_Rc (Eq 2 applied;
        see `engine.bond_law.bond_parameters`). strength may be inf (unbreakable).
    bond_phase : (nb,) 0 tablet, 1 interface, 2 mixed. particle_phase : (n,) 0 tablet, 1 interface.
    friction : Coulomb mu of broken bonds and contacts [-].
    density : particle density [kg/m^3]; mass_scale multiplies it (quasi-static mass scaling: the
        controller works in strain per step, so a uniform mass scale only rescales physical time,
        dt ~ sqrt(m)). inertia_scale multiplies the rotational inertia 2/5 m R^2 only: with
        alpha = sigma_T/sigma_N ~ 0.2 the rotational modes can be the stiffest, and scaling their
        inertia raises dt_critical without changing any static equilibrium.
    damping : local non-viscous damping coefficient alpha in [0, 1) (0: undamped dynamics).
    dt : time step [s]; None gives dt_safety * dt_critical. Above dt_critical: SetupError.
    contacts : allow new contacts between never-bonded particles (found after the first break, or
        from the start when unbonded pairs already touch).
    contact_skin : Verlet skin of the contact list [m]; default CONTACT_SKIN * mean radius.
    contact_law : the law of broken bonds in contact and of contacts (`engine.bond_law.ContactLaw`);
        default: Sec. 2.2 as the spec's defaults read it.
    fixed : (n,) bool, clamped particles (no translation, no rotation).
    """

    def __init__(self, position: ArrayLike, radius: ArrayLike, box: ArrayLike, pairs: ArrayLike,
                 sigma_n: ArrayLike, sigma_t: ArrayLike, strength: ArrayLike, bond_phase: ArrayLike | None = None,
                 particle_phase: ArrayLike | None = None, friction: float = config.DEFAULT_FRICTION,
                 density: float = config.DEFAULT_DENSITY, damping: float = config.DEFAULT_DAMPING,
                 dt: float | None = None, dt_safety: float = config.DT_SAFETY, mass_scale: float = 1.0,
                 inertia_scale: float = 1.0,
                 contacts: bool = True, contact_skin: float | None = None, fixed: ArrayLike | None = None,
                 contact_law: ContactLaw | None = None) -> None:
        x = _arr("position", position, (3,))
        n = len(x)
        r = _arr("radius", radius, ())
        bx = _arr("box", box, ())
        if len(bx) != 3 or np.any(bx <= 0):
            raise SetupError(f"box: expected 3 positive lengths [m], got {bx}")
        if len(r) != n:
            raise SetupError(f"radius: {len(r)} values for {n} particles")
        if n == 0:
            raise SetupError("position: no particles")
        if np.any(r <= 0):
            raise SetupError(f"radius: must be > 0, got {r[r <= 0][0]} at index {int(np.argmax(r <= 0))}")
        outside = np.flatnonzero(np.any((x < 0) | (x >= bx), axis=1))
        if len(outside):
            raise SetupError(f"position: particle {int(outside[0])} at {x[outside[0]]} is outside the box "
                             f"[0, {bx}) ({len(outside)} outside; wrap positions first)")
        pr = np.array(pairs, dtype=np.int64, copy=True).reshape(-1, 2) if len(pairs) else np.zeros((0, 2), np.int64)
        nb = len(pr)
        if nb and (pr.min() < 0 or pr.max() >= n or np.any(pr[:, 0] == pr[:, 1])):
            raise SetupError("pairs: indices must be distinct particles in [0, n)")
        sn = _arr("sigma_n", sigma_n, ())
        st = _arr("sigma_t", sigma_t, ())
        try:
            sr = np.ascontiguousarray(np.array(strength, dtype=float, copy=True))
        except (TypeError, ValueError) as exc:
            raise SetupError(f"strength: {exc}") from exc
        for name, a in (("sigma_n", sn), ("sigma_t", st), ("strength", sr)):
            if a.shape != (nb,):
                raise SetupError(f"{name}: expected {nb} per-bond values, got shape {a.shape}")
        if np.any(np.isnan(sr)):
            raise SetupError(f"strength: NaN at bond {int(np.flatnonzero(np.isnan(sr))[0])}")
        for name, a in (("sigma_n", sn), ("sigma_t", st), ("strength", sr)):
            if np.any(a <= 0):
                k = int(np.flatnonzero(a <= 0)[0])
                raise SetupError(f"{name}: stiffness and strength must be > 0 [Pa]; bond {k} has {a[k]}")
        bp = np.zeros(nb, np.int8) if bond_phase is None else np.array(bond_phase, dtype=np.int8).reshape(-1)
        pp = np.zeros(n, np.int8) if particle_phase is None else np.array(particle_phase, dtype=np.int8).reshape(-1)
        if bp.shape != (nb,) or pp.shape != (n,):
            raise SetupError("bond_phase / particle_phase: wrong length")
        for name, val, lo, hi in (("friction", friction, 0.0, np.inf), ("density", density, 0.0, np.inf),
                                  ("damping", damping, 0.0, 1.0), ("mass_scale", mass_scale, 0.0, np.inf),
                                  ("inertia_scale", inertia_scale, 0.0, np.inf)):
            if not np.isfinite(val) or val < lo or val >= hi or (name in ("density", "mass_scale", "inertia_scale")
                                                                 and val <= 0):
                raise SetupError(f"{name}: {val} outside its allowed range [{lo}, {hi})")
        # The cell must be larger than twice any interaction: else minimum images are ambiguous and
        # a particle meets its own image (an overlapping cell).
        reach = 4.0 * r.max()  # a particle must not touch its own image nor meet a neighbour twice
        if nb:
            l = branch_vectors(x, pr, bx)
            dist = np.linalg.norm(l, axis=1)
            if np.any(dist <= 0):
                raise SetupError(f"pairs: bond {int(np.argmin(dist))} joins coincident particles")
            reach = max(reach, 2.0 * float(dist.max()))
        if np.any(bx < reach):
            raise SetupError(f"box: cell {bx} overlaps its periodic images: every length must exceed "
                             f"twice the longest interaction ({reach:.3e} m)")
        fx = np.zeros(n, np.int8) if fixed is None else np.array(fixed, dtype=bool).astype(np.int8).reshape(-1)
        if fx.shape != (n,):
            raise SetupError("fixed: wrong length")

        mass = (4.0 / 3.0) * np.pi * r**3 * density * mass_scale
        inertia = 0.4 * mass * r**2 * inertia_scale
        z3 = np.zeros((n, 3))
        drot = np.zeros((n, 5))
        drot[:, 3] = 1.0
        drot[:, 4] = 0.5
        self.particles = ParticleState(
            position=x, velocity=z3.copy(), omega=z3.copy(), radius=r, mass=mass, inertia=inertia, phase=pp,
            fixed=fx, force=z3.copy(), torque=z3.copy(), damp_force=z3.copy(), damp_torque=z3.copy(),
            ext_force=z3.copy(), ext_torque=z3.copy(), rotation=z3.copy(), drot=drot)
        self.contact_law = ContactLaw() if contact_law is None else contact_law
        params = np.zeros((nb, N_PARAMS))
        history = np.zeros((nb, N_HISTORY))
        if nb:
            ri, rj = r[pr[:, 0]], r[pr[:, 1]]
            rs = effective_radius(ri, rj)
            kn, kt, ktw, kb = stiffnesses(sn, st, rs)
            params[:, P_FRAC] = ri / (ri + rj)
            params[:, P_L0] = dist
            params[:, P_RSTAR] = rs
            params[:, P_KN] = kn
            params[:, P_KT] = kt
            params[:, P_KTW] = ktw
            params[:, P_KB] = kb
            params[:, P_BREAK] = break_force(sr, rs)  # Eq 7
            params[:, P_KTC] = self.contact_law.contact_stiffness(kn, kt, bp)
            history[:, H_NORMAL:H_NORMAL + 3] = l / dist[:, None]
            history[:, H_DIST] = dist
        self.bonds = BondState(pairs=pr, phase=bp, sigma_n=sn, sigma_t=st, strength=sr, params=params,
                               history=history, load=np.zeros((nb, 9)), broken=np.zeros(nb, np.int8),
                               flag=np.zeros(nb, np.int8), broken_at_strain=np.full(nb, np.nan))
        self.contacts = empty_contacts()
        self.friction = float(friction)
        self.density = float(density)
        self.mass_scale = float(mass_scale)
        self.inertia_scale = float(inertia_scale)
        self.contacts_allowed = bool(contacts)
        self.contact_skin = float(config.CONTACT_SKIN * r.mean() if contact_skin is None else contact_skin)
        self.box0 = bx.copy()
        self.box = bx.copy()
        self.eps = np.zeros(3)
        self.ctrl = np.zeros(K.N_CTRL)
        self.ictrl = np.zeros(K.N_ICTRL, np.int64)
        self.acc = np.zeros(K.N_ACC)
        self.stress_tensor = np.zeros(9)
        self.obs = np.zeros(K.N_OBS)
        self.obs[K.O_BAD] = -1
        self.ctrl[K.C_DAMP] = damping
        self.ctrl[K.C_MU] = friction
        self.ctrl[K.C_MOMENT], self.ctrl[K.C_NORMAL_REF], self.ctrl[K.C_BEND_RESET] = self.contact_law.kernel_codes()
        self.ctrl[K.C_RUNAWAY] = config.KE_RUNAWAY_FACTOR
        self.ctrl[K.C_MAX_STRAIN] = np.inf
        self.ctrl[K.C_SKIN] = self.contact_skin
        self.ctrl[K.C_PEAK] = -np.inf
        self._finish_setup()
        lam = K.stability_bound(pr, params, mass, inertia, fx)
        if lam == 0.0 and nb:  # every bond clamped at both ends: any dt is stable; use the free bound
            lam = K.stability_bound(pr, params, mass, inertia)
        self.dt_critical = 2.0 / np.sqrt(lam) if lam > 0 else np.inf
        if dt is None:
            if not np.isfinite(self.dt_critical):
                raise SetupError("dt: no bond, so no stability limit: give dt explicitly")
            dt = dt_safety * self.dt_critical
        if not (np.isfinite(dt) and dt > 0):
            raise SetupError(f"dt: must be a positive finite time step [s], got {dt}")
        if dt > self.dt_critical:
            raise SetupError(f"dt: {dt:.4e} s is above the stability limit 2/omega_max = "
                             f"{self.dt_critical:.4e} s (stiffest translational or rotational mode)")
        self.dt = float(dt)
        # unbonded pairs that already touch: contacts on from the start
        if self.contacts_allowed:
            cand = contact_candidates(x, r, bx, 0.0, self._bonded_keys)
            if len(cand):
                self._enable_contacts()

    # -- setup helpers ---------------------------------------------------------------------------
    def _finish_setup(self) -> None:
        n = len(self.particles.position)
        self.indptr, self.adj = build_csr(self.bonds.pairs, n)
        self._bonded_keys = pair_keys(self.bonds.pairs, n) if len(self.bonds.pairs) else np.zeros(0, np.int64)
        bp, bph = self.bonds, self.bonds.phase
        sn_all = float(np.mean(bp.sigma_n)) if len(bph) else 1.0
        st_all = float(np.mean(bp.sigma_t)) if len(bph) else 1.0
        # contact stiffness per particle phase: the mean sigma of that phase's own bonds
        self._sigma_n_phase = np.array([float(np.mean(bp.sigma_n[bph == p])) if np.any(bph == p) else sn_all
                                        for p in (0, 1)])
        self._sigma_t_phase = np.array([float(np.mean(bp.sigma_t[bph == p])) if np.any(bph == p) else st_all
                                        for p in (0, 1)])
        n = len(self.particles.position)
        self._fc = np.zeros((n, 3))
        self._tc = np.zeros((n, 3))
        self._cref = np.zeros((n, 3))
        self._cref_eps = np.zeros(3)
        self.chi = np.zeros((3, n, 6))

    def _enable_contacts(self) -> None:
        self.ictrl[K.I_CONTACTS] = 1
        self._rebuild_contacts()

    def _rebuild_contacts(self) -> None:
        p = self.particles
        self.contacts = rebuild_contacts(self.contacts, p.position, p.radius, p.phase, self.box, self.contact_skin,
                                         self._bonded_keys, self._sigma_n_phase, self._sigma_t_phase,
                                         self.contact_law.tangential_ratio_phase())
        self._cref[:] = p.position / self.box
        self._cref_eps[:] = self.eps

    # -- running ---------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of particles."""
        return len(self.particles.position)

    @property
    def nb(self) -> int:
        """Number of bonds."""
        return len(self.bonds.pairs)

    @property
    def step_count(self) -> int:
        """Steps done since creation."""
        return int(self.ictrl[K.I_STEP])

    def set_external(self, force: ArrayLike | None = None, torque: ArrayLike | None = None) -> None:
        """Set external forces (n, 3) [N] and torques (n, 3) [N m]; they act from the next kick."""
        p = self.particles
        for arr, new, tot in ((p.ext_force, force, p.force), (p.ext_torque, torque, p.torque)):
            if new is not None:
                new = np.asarray(new, dtype=float)
                if new.shape != arr.shape or not np.all(np.isfinite(new)):
                    raise SetupError("external force/torque: expected finite (n, 3)")
                tot += new - arr
                arr[:] = new

    #: Below this particle count the thread-free copy of the kernel runs (same results); None:
    #: config.SERIAL_BELOW. The compile warm-up sets 0 to run the threaded kernel on two particles.
    serial_below: int | None = None

    def _advance(self, nsteps: int) -> int:
        """Run up to nsteps; returns the kernel code of the last call (DONE or MAX_STRAIN)."""
        p, b, c = self.particles, self.bonds, self.contacts
        left = int(nsteps)
        code = K.DONE
        while left > 0:
            c = self.contacts
            below = config.SERIAL_BELOW if self.serial_below is None else self.serial_below
            kernel = K.run_steps_serial if self.n < below else K.run_steps
            code, done = kernel(
                left, self.dt, p.position, p.velocity, p.omega, p.mass, p.inertia, p.radius, p.fixed, p.force,
                p.torque, p.damp_force, p.damp_torque, p.ext_force, p.ext_torque, p.rotation, p.drot, self.chi,
                b.pairs, b.params, b.history, b.load, b.broken, b.flag, b.broken_at_strain,
                self.indptr, self.adj, c.pairs, c.params, c.history, c.load, self._fc, self._tc, self._cref,
                self._cref_eps, self.box0, self.eps, self.box, self.ctrl, self.ictrl, self.acc,
                self.stress_tensor, self.obs)
            left -= done
            if code == K.NONFINITE:
                bad = int(self.obs[K.O_BAD])
                raise SimulationError(f"non-finite force or moment in bond {bad} "
                                      f"(particles {tuple(int(v) for v in b.pairs[bad])})",
                                      step=self.step_count, bond=bad)
            if code == K.RUNAWAY:
                mag = np.linalg.norm(b.load[:, 0:3], axis=1) if self.nb else np.zeros(1)
                bad = int(np.nanargmax(np.where(np.isfinite(mag), mag, np.inf))) if self.nb else -1
                raise SimulationError(f"kinetic energy runaway: E_kin = {self.acc[K.A_KT] + self.acc[K.A_KR]:.3e} J "
                                      f"exceeds {self.ctrl[K.C_RUNAWAY]:g} x the energy put in; largest force "
                                      f"in bond {bad}", step=self.step_count, bond=bad)
            if code == K.FIRST_BREAK:
                if self.contacts_allowed:
                    self._enable_contacts()
                else:
                    self.ictrl[K.I_CONTACTS] = 2  # breaks seen, contacts disabled: do not ask again
            elif code == K.REBUILD:
                self._rebuild_contacts()
            elif code == K.MAX_STRAIN:
                return code
        return code

    def set_predictor(self, chi: ArrayLike | None) -> None:
        """Quasi-static predictor of the loading: chi (3, n, 6) is the fluctuation [m] and rotation
        [rad] of each particle per unit normal strain ε_xx, ε_yy, ε_zz (the linear static solve of the
        network, `engine.static_solve.BondNetwork.fluctuation`). Each loading step then moves the
        particles by chi · Δε besides the affine move, so that a linear elastic network follows its
        equilibrium with no kinetic energy; the dynamics corrects what the predictor misses (breaks,
        contacts, friction), and the work of the internal forces along the predicted moves is booked
        as `work_predictor` in the energy balance. None switches it off."""
        if chi is None:
            self.chi = np.zeros((3, self.n, 6))
            self.ictrl[K.I_PREDICT] = 0
            return
        chi = np.asarray(chi, dtype=float)
        if chi.shape != (3, self.n, 6) or not np.all(np.isfinite(chi)):
            raise SetupError(f"predictor: expected a finite (3, {self.n}, 6) array, got shape {chi.shape}")
        chi = chi.copy()
        chi[:, self.particles.fixed != 0] = 0.0
        self.chi = chi
        self.ictrl[K.I_PREDICT] = 1

    def step(self, nsteps: int = 1) -> None:
        """Free dynamics for nsteps steps under the current (fixed) cell."""
        self.ictrl[K.I_LOADING] = 0
        self._advance(nsteps)

    # -- observables -----------------------------------------------------------------------------
    def stress(self) -> np.ndarray:
        """(3, 3) [Pa] Love stress of the last step (Eq 9), Sigma_ij = (1/V) sum F_i l_j."""
        return self.stress_tensor.reshape(3, 3).copy()

    def stress_voigt(self) -> np.ndarray:
        """(6,) [Pa] xx, yy, zz, yz, xz, xy of the symmetric part of the Love stress."""
        return to_voigt(self.stress())

    @property
    def kinetic_energy(self) -> float:
        """Kinetic energy [J], translation + rotation, at the last full step."""
        return float(self.acc[K.A_KT] + self.acc[K.A_KR])

    @property
    def normalized_kinetic_energy(self) -> float:
        """E_kin/(n max |N| R*) of the last step (Eq 8)."""
        return float(self.obs[K.O_KE_NORM])

    def energy(self) -> dict[str, float]:
        """Energy terms [J] and the balance residual (see `engine.energy`)."""
        return energy_terms(self.acc, self.ctrl[K.C_E0])

    def set_velocities(self, velocity: ArrayLike | None = None, omega: ArrayLike | None = None) -> None:
        """Set velocities (n, 3) [m/s] and angular velocities [rad/s]; resets the energy reference."""
        p = self.particles
        if velocity is not None:
            p.velocity[:] = velocity
        if omega is not None:
            p.omega[:] = omega
        p.velocity[p.fixed != 0] = 0.0
        p.omega[p.fixed != 0] = 0.0
        self.acc[K.A_KT] = 0.5 * float(np.sum(p.mass[:, None] * p.velocity**2))
        self.acc[K.A_KR] = 0.5 * float(np.sum(p.inertia[:, None] * p.omega**2))
        self.ctrl[K.C_E0] = self.acc[K.A_KT] + self.acc[K.A_KR] + self.acc[K.A_STORED] - (
            self.acc[K.A_WCELL] + self.acc[K.A_WFORCE] + self.acc[K.A_WPRED] - self.acc[K.A_FRIC]
            - self.acc[K.A_DAMP] - self.acc[K.A_BREAK])

    @property
    def broken_count(self) -> int:
        """Number of broken bonds."""
        return int(np.count_nonzero(self.bonds.broken))

    def broken_by_phase(self) -> dict[str, int]:
        """Broken bonds by bond phase: interface, tablet, mixed."""
        br = self.bonds.broken != 0
        ph = self.bonds.phase
        return {"tablet": int(np.count_nonzero(br & (ph == 0))), "interface": int(np.count_nonzero(br & (ph == 1))),
                "mixed": int(np.count_nonzero(br & (ph == 2)))}

    def particle_broken_bonds(self) -> np.ndarray:
        """(n,) int64 number of broken bonds at each particle."""
        br = self.bonds.broken != 0
        pr = self.bonds.pairs[br]
        return (np.bincount(pr[:, 0], minlength=self.n) + np.bincount(pr[:, 1], minlength=self.n)).astype(np.int64)

    # -- checkpoint ------------------------------------------------------------------------------
    _SCALARS = ("friction", "density", "mass_scale", "inertia_scale", "contacts_allowed", "contact_skin", "dt",
                "dt_critical")
    _ARRAYS = ("box0", "box", "eps", "ctrl", "ictrl", "acc", "stress_tensor", "obs", "_fc", "_tc", "_cref", "_cref_eps",
               "chi")

    def get_state(self) -> dict:
        """Everything needed to resume bit-identically: a dict of NumPy arrays and scalars."""
        st: dict = {}
        st.update(arrays_of(self.particles, "particles"))
        st.update(arrays_of(self.bonds, "bonds"))
        st.update(arrays_of(self.contacts, "contacts"))
        for k in self._SCALARS:
            st[f"sim.{k}"] = getattr(self, k)
        for k in self._ARRAYS:
            st[f"sim.{k}"] = np.array(getattr(self, k), copy=True)
        st["sim.contact_law"] = json.dumps(dataclasses.asdict(self.contact_law))
        return st

    @classmethod
    def from_state(cls, state: dict) -> Simulation:
        """Rebuild a Simulation from `get_state` output (no re-validation, no new rest lengths)."""
        self = cls.__new__(cls)
        self.particles = restore(ParticleState, state, "particles")
        self.bonds = restore(BondState, state, "bonds")
        self.contacts = restore(BondState, state, "contacts")
        for k in self._SCALARS:
            v = state[f"sim.{k}"]
            setattr(self, k, v.item() if isinstance(v, np.ndarray | np.generic) else v)
        self.contacts_allowed = bool(self.contacts_allowed)
        law = json.loads(str(state["sim.contact_law"]))
        self.contact_law = ContactLaw(**{**law, "poisson": tuple(law["poisson"])})
        self._finish_setup()
        for k in self._ARRAYS:
            if f"sim.{k}" in state:  # a state without the predictor (chi) keeps it off
                setattr(self, k, np.array(state[f"sim.{k}"], copy=True))
        return self
