"""Implicit quasi-static loading: equilibrium per load state by Newton iterations, friction and contact kept.

The explicit route (Sec. 2.3) reaches each quasi-static state by damped time stepping, and a stiff
tablet sliding on a soft interface is its slowest mode: at E_i/E_t = 1e-3 it needs ~10⁵ steps per
state. Here each state is solved for directly. The kinematics are those of `engine.static_solve`
(small strain, the bond frame of the packing; δ_b = B_b [e, w_i, θ_i, w_j, θ_j] is the relative
displacement of the contact points and the relative rotation, Eqs 3-6), and the bond law is the
explicit kernel's (`engine.bond_law.beam_bond`) in that reading:

- intact bond: f_b = D_b δ_b (Eqs 3-6); it breaks when its Rankine stress reaches σ_Rc (Eq 7);
- broken bond (Sec. 2.2): normal force k_n g in compression only (g = n·δ measured from the bonding
  distance L0, as in the kernel), no tension; tangential force k_t (δ_t − s) with the slip s from a
  Coulomb return map, |T| ≤ μ|N|; bending moment k_bend (θ_t − θ_ref) (M_T only, no twist). While a
  broken bond is open it carries nothing and its references follow it (its history restarts at the
  next closure, as in the kernel).

Loading (strain control along one axis; the other normal strains held at 0, or free through the
stress-free condition of `lateral`): from an equilibrium, the strain grows by an increment, the new
state is solved, and the first intact bond to reach Eq 7 inside the increment is found exactly
(the forces are affine in the strain while no contact changes: Eq 7 along the increment is a
quadratic in the fraction of the increment). The state at that strain is taken, that bond breaks
(the saw-tooth is kept: the point before and the re-equilibrated point after each break), and
breaks at a fixed strain go on while bonds stay overstressed (an avalanche). `breaks_per_solve` > 1
breaks that many of the most overstressed bonds at once inside an avalanche.

Left out: contacts between particles that were never bonded (the explicit route detects them), and
finite kinematics (the bond frames are the packing's): the route is for the small strains of the
tablets' and interfaces' failure (a few 1e-3), not for pull-out over a particle diameter.

Each equilibrium is Newton's method on the residual forces (the secant tangential stiffness μ|N|/|u|
for slipping bonds keeps the tangent symmetric positive, so the solve is CG preconditioned by a
sparse Cholesky factor of the tangent, updated in place bond by bond: `engine.sparse_cholesky`). An
accepted state has a force residual (per particle, forces and moments apart) at most `tol` of the
largest bond force and moment.

`steps` counts linear solves (one CG run each), the cost a time step has on the explicit route;
`kinetic_energy` is 0 on this route's curves and `ke_normalized` holds the equilibrium residual.

Units: SI at the interface (strain [-], stress [Pa], energies [J]); internally lengths are scaled by
the mean radius and stresses by the largest σ_N, as in `engine.static_solve.BondNetwork`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from engine import config
from engine.assembly import FluctuationStiffness, NetworkLoadingInput
from engine.bond_law import ContactLaw, break_force, rankine_stress
from engine.sparse_cholesky import NotPositiveDefinite, UpdatableCholesky

_AXIS = {"x": 0, "y": 1, "z": 2}
#: bond states
INTACT, OPEN, STICK, SLIP = 0, 1, 2, 3
#: relative residual of each CG solve of a Newton correction
CG_TOLERANCE = 1e-10
#: shortest load increment (fraction of strain_increment) tried by Newton before the relaxation takes it
MIN_STEP_FRACTION = 1.0 / 64.0
#: Newton iterations per equilibrium before the state is refused
MAX_NEWTON = 60
#: halvings of a Newton step that does not reduce the residual
LINE_SEARCH_STEPS = 12
#: stiffness along the slip direction of a slipping bond, as a fraction of the secant μ|N|/|u|: the
#: return map's own is 0, which would leave a sliding block without stiffness (a singular tangent);
#: the residual, not the tangent, decides equilibrium, so this changes the iterations, not the state.
#: Measured on the nacre case at 1,500 particles (bench/time_to_solution.py): 1.0 (the secant) 2,349
#: solves, 108 s; 0.3 1,324 solves, 109 s; 0.1 1,199, 125 s; 0.01 1,214, 158 s (a softer tangent
#: costs CG iterations and refactorisations what it saves in Newton iterations)
SLIP_STIFFNESS_ALONG = 0.3
#: the relaxation a break falls back on when Newton finds no equilibrium (`ImplicitRun._relax`):
#: FIRE's parameters (Bitzek et al. 2006) in mass-scaled coordinates, where the largest eigenvalue of
#: the stiffness is a few (a dof's mass is its diagonal stiffness), so 0.5 is below the 2/√λ limit
FIRE_DT_START, FIRE_DT_MAX, FIRE_DT_GROW, FIRE_DT_SHRINK = 0.1, 0.5, 1.1, 0.5
FIRE_ALPHA_START, FIRE_ALPHA_SHRINK, FIRE_N_MIN = 0.1, 0.99, 5
RELAX_MAX_ITERATIONS = 200_000
#: CG iterations above which the SuperLU stand-in (the tangent when it was built) is rebuilt
REBUILD_ITERATIONS_LU = 6
#: an intact bond breaks at the current strain from this Rankine ratio (Eq 7 over σ_Rc): 1 less the
#: round-off of the exact crossing of an increment (~1e-15), with margin
BREAK_RATIO = 1.0 - 1e-9
#: lateral modes: the free normal strains (solved for zero stress) of each
FREE_STRAINS = {"fixed": {0: (), 1: (), 2: ()}, "free_3d": {0: (1, 2), 1: (0, 2), 2: (0, 1)},
                "free_plane": {0: (1,), 1: (0,)}}


@dataclass
class ImplicitRun(NetworkLoadingInput):
    """Quasi-static tension along `direction` solved state by state (see the module docstring).

    Inputs: those of `engine.assembly.NetworkLoadingInput` (`max_strain` None: to failure or the safe
    cap), and `friction` μ, `lateral` ('fixed', 'free_3d', 'free_plane'), `strain_increment` (largest
    strain step between two states), `breaks_per_solve`, `tol` (equilibrium residual), `max_solves`
    (None: no cap), `contact_law` (`engine.bond_law.ContactLaw`; this route has its `tangential`
    choice, and the other fields at `config.IMPLICIT_CONTACT_LAW`).

    Outputs: `curve` (the explicit route's curve keys), `broken_at_strain` (nb,) [-] (NaN: intact),
    `steps` (linear solves), `reason`, `residual` (worst accepted equilibrium residual),
    `iterations` (CG iterations, all solves), `energies` [J] (work, stored, friction, released).
    """

    lateral: str = "fixed"
    friction: float = config.DEFAULT_FRICTION
    strain_increment: float = config.IMPLICIT_STRAIN_INCREMENT
    breaks_per_solve: int = config.BREAKS_PER_SOLVE
    tol: float = config.EQUILIBRIUM_TOLERANCE
    max_solves: int | None = None
    finish_fraction: float = config.FINISH_FRACTION
    arrest_strain_fraction: float | None = config.ARREST_STRAIN_FRACTION
    contact_law: ContactLaw | None = None
    steps: int = field(init=False, default=0)
    reason: str = field(init=False, default="")
    residual: float = field(init=False, default=0.0)
    iterations: int = field(init=False, default=0)
    factorizations: int = field(init=False, default=0)
    relax_iterations: int = field(init=False, default=0)

    # -- set-up ------------------------------------------------------------------------------
    def __post_init__(self) -> None:
        pos = np.asarray(self.position, float)
        rad = np.asarray(self.radius, float)
        pairs = np.asarray(self.pairs, np.int64).reshape(-1, 2)
        n, nb = len(rad), len(pairs)
        if self.lateral not in FREE_STRAINS or _AXIS[self.direction] not in FREE_STRAINS[self.lateral]:
            raise ValueError(f"lateral {self.lateral!r} along {self.direction!r} is not a mode of this route")
        self.pairs = pairs
        self.axis = _AXIS[self.direction]
        self._free_e = list(FREE_STRAINS[self.lateral][self.axis])
        net = FluctuationStiffness(pos, rad, self.box, pairs, self.sigma_n, self.sigma_t)
        self._net = net
        self._r0, self._s0 = net.r0, net.s0
        self._B, self._D0, self._nrm, self._dof, self._vol = net.B, net.D, net.normal, net.dof, net.vol
        law = ContactLaw() if self.contact_law is None else self.contact_law
        for name, value in config.IMPLICIT_CONTACT_LAW.items():
            if getattr(law, name) != value:
                raise ValueError(f"contact.{name} = {getattr(law, name)!r}: the implicit route has {value!r} only")
        # k_t of a broken bond in contact (the intact bonds' are in D0)
        self._kn, self._kb = net.k["k_n"], net.k["k_bend"]
        self._kt = law.contact_stiffness(net.k["k_n"], net.k["k_t"], np.asarray(self.bond_phase))
        # Eq 7 in force units: a bond breaks when |T|² = s² − s N, s = σ_Rc · 4πR*² (scaled)
        self._r_star = net.k["r_star"]
        self._strength_s = np.asarray(self.strength, float) / self._s0
        self._s_break = break_force(self._strength_s, self._r_star)
        net.pin_translation()
        self._mass_q = net.A.diagonal().copy()  # the relaxation's masses (intact diagonal stiffness)
        self._A, self._Kqe, self._n6 = net.A, net.Kqe, net.n6
        self._chol: UpdatableCholesky | None = None
        self._chol_valid = False
        self._factor_stale = False
        self._build_preconditioner()
        # state: macroscopic strain e (6,) and fluctuations q (6n,), the committed bond states
        self._e = np.zeros(6)
        self._q = np.zeros(6 * n)
        self._status = np.zeros(nb, np.int8)
        self._status_tan = np.zeros(nb, np.int8)  # the bond states the assembled tangent describes
        self._rate_q = np.zeros(6 * n)  # dq/dε and de/dε of the last loading step (warm start)
        self._rate_e = np.zeros(6)
        self._tan = np.zeros(nb)  # tangential stiffness in the tangent now assembled (broken bonds)
        self._tdir = np.zeros((nb, 3))  # and the slip direction it was assembled with (0: sticking)
        self._slip = np.zeros((nb, 3))
        self._bend_ref = np.zeros((nb, 3))
        self._Y: np.ndarray | None = None  # A⁻¹ Kqe[:, free e] for the current tangent
        self._Y_valid = False
        self.broken_at_strain = np.full(nb, np.nan)
        self._peak = 0.0
        self._strain_at_peak = 0.0
        self._strain_last_break = 0.0
        self._step = float(self.strain_increment)
        self.energies = {"work": 0.0, "stored": 0.0, "friction": 0.0, "released": 0.0}
        self._points: list[dict] = []
        f, _ = self._forces(self._delta(self._e, self._q), commit=False)
        self._record(f, 0.0)

    def _build_preconditioner(self) -> None:
        """CG's preconditioner for the tangent now assembled: its sparse Cholesky factor, kept equal to
        the tangent by a rank-one update per changed bond block (`engine.sparse_cholesky`), so each
        solve takes one or two CG iterations; refactored from the tangent when a downdate fails or
        CG has slowed (round-off of many updates). SuperLU stands in where the factorisation meets a
        non-positive pivot (a cluster cut loose keeps only the regularisation's stiffness)."""
        self.factorizations += 1
        self._extra_iterations = 0
        try:
            if self._chol is None:
                self._chol = UpdatableCholesky(self._A)
            else:
                self._chol.refactor(self._A)
            self._chol_valid = True
            self._M = spla.LinearOperator(self._A.shape, matvec=self._chol.solve)
            self._rebuild_after = None
            return
        except NotPositiveDefinite:
            self._chol_valid = False
        lu = spla.splu(self._A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        self._M = spla.LinearOperator(self._A.shape, matvec=lu.solve)
        self._rebuild_after = REBUILD_ITERATIONS_LU

    # -- the bond law over all bonds -----------------------------------------------------------
    def _delta(self, e: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(nb, 6) relative contact displacement and rotation of every bond (scaled)."""
        B = self._B
        qb = q[self._dof]
        return B[:, :, 0:6] @ e + np.einsum("bij,bj->bi", B[:, :, 6:18], qb)

    def _forces(self, d: np.ndarray, commit: bool) -> tuple[np.ndarray, dict]:
        """(nb, 6) bond forces and moments (on i, tension along +n positive) for the relative motions
        d, with the broken bonds' return map from the committed history; `commit` stores the new
        history. Returns the forces and the broken bonds' trial states (index, status, tangential
        stiffness of the tangent, slip increment, |T|)."""
        f = np.einsum("bij,bj->bi", self._D0, d)
        idx = np.flatnonzero(self._status != INTACT)
        trial = {"idx": idx, "status": np.zeros(0, np.int8), "kt": np.zeros(0), "dslip": np.zeros(0),
                 "T": np.zeros(0), "tdir": np.zeros((0, 3))}
        if idx.size == 0:
            return f, trial
        n = self._nrm[idx]
        dt, dr = d[idx, :3], d[idx, 3:]
        g = np.einsum("bi,bi->b", dt, n)
        ut = dt - g[:, None] * n
        rt = dr - np.einsum("bi,bi->b", dr, n)[:, None] * n
        contact = g < 0.0
        kn, kt, kb = self._kn[idx], self._kt[idx], self._kb[idx]
        N = np.where(contact, kn * g, 0.0)
        u = ut - self._slip[idx]
        T = kt[:, None] * u
        tn = np.linalg.norm(T, axis=1)
        cap = self.friction * (-N)
        slip = contact & (tn > cap)
        scale = np.where(slip, cap / np.maximum(tn, 1e-300), 1.0)
        T *= scale[:, None]
        M = kb[:, None] * (rt - self._bend_ref[idx])
        fb = np.concatenate([N[:, None] * n + T, M], axis=1)
        fb[~contact] = 0.0
        f[idx] = fb
        new_slip = np.where(contact[:, None], np.where(slip[:, None], ut - T / kt[:, None], self._slip[idx]), ut)
        dslip = np.where(slip, np.linalg.norm(new_slip - self._slip[idx], axis=1), 0.0)
        status = np.where(~contact, OPEN, np.where(slip, SLIP, STICK)).astype(np.int8)
        tdir = np.where(slip[:, None], T / np.maximum(np.linalg.norm(T, axis=1), 1e-300)[:, None], 0.0)
        trial.update(status=status, kt=np.where(contact, kt * scale, 0.0), dslip=dslip,
                     T=np.linalg.norm(T, axis=1), tdir=tdir)
        if commit:
            self._slip[idx] = new_slip
            self._bend_ref[idx] = np.where(contact[:, None], self._bend_ref[idx], rt)
            self._status[idx] = status
        return f, trial

    def _bond_energy(self, d: np.ndarray, f: np.ndarray) -> np.ndarray:
        """(nb,) stored elastic energy of each bond (scaled): ½ δᵀDδ intact, ½(N²/k_n + |T|²/k_t +
        |M|²/k_bend) for a broken bond in contact, 0 open."""
        e = 0.5 * np.einsum("bi,bi->b", d, f)
        idx = np.flatnonzero(self._status != INTACT)
        if idx.size:
            fb = f[idx]
            n = self._nrm[idx]
            N = np.einsum("bi,bi->b", fb[:, :3], n)
            T = fb[:, :3] - N[:, None] * n
            e[idx] = 0.5 * (N**2 / self._kn[idx] + np.einsum("bi,bi->b", T, T) / self._kt[idx]
                            + np.einsum("bi,bi->b", fb[:, 3:], fb[:, 3:]) / self._kb[idx])
        return e

    # -- the tangent and its solves ------------------------------------------------------------
    def _set_tangent(self, idx: np.ndarray, trial: dict) -> None:
        """Replace the assembled blocks of broken bonds `idx` by their tangent: in contact, k_n along n,
        bending k_bend, and tangentially k_t when sticking, the secant μ|N|/|u| when slipping (the
        return map's derivative is unsymmetric, and singular along the slip: CG needs a symmetric
        positive tangent, and Newton's iterations then converge on the slip at a linear rate); 0 when
        open. Intact blocks are the assembly's."""
        status, kt_new, t_new = trial["status"], trial["kt"], trial["tdir"]
        old_contact = self._status_tan[idx] >= STICK
        new_contact = status >= STICK
        change = ((old_contact != new_contact) | (np.abs(kt_new - self._tan[idx]) > 1e-12 * self._kt[idx])
                  | (np.max(np.abs(t_new - self._tdir[idx]), axis=1) > 1e-9))
        for m in np.flatnonzero(change):
            b = int(idx[m])
            D_old = self._block_D(b, old_contact[m], self._tan[b], self._tdir[b])
            D_new = self._block_D(b, new_contact[m], kt_new[m], t_new[m])
            self._add_block(b, D_new - D_old)
            self._tan[b], self._status_tan[b], self._tdir[b] = kt_new[m], status[m], t_new[m]
        if change.any():
            self._Y_valid = False

    def _block_D(self, b: int, contact: bool, kt: float, t: np.ndarray) -> np.ndarray:
        """(6, 6) tangent of broken bond b: k_n n nᵀ + kt (P − (1 − β) t tᵀ) + k_bend P, with t the slip
        direction (0 when sticking) and β = SLIP_STIFFNESS_ALONG: the return map's stiffness along
        the slip is 0, across it the secant μ|N|/|u| (the symmetric part of its derivative)."""
        D = np.zeros((6, 6))
        if contact:
            n = self._nrm[b]
            nn = np.outer(n, n)
            P = np.eye(3) - nn
            D[:3, :3] = self._kn[b] * nn + kt * (P - (1.0 - SLIP_STIFFNESS_ALONG) * np.outer(t, t))
            D[3:, 3:] = self._kb[b] * P
        return D

    def _add_block(self, b: int, dD: np.ndarray) -> None:
        """Add bond b's block change B_bᵀ dD B_b to the tangent, and to its factor while that is valid."""
        dK = self._net.bond_block(b, dD)
        self._net.add(b, dK)
        if self._chol_valid:
            try:
                self._chol.update(self._net.dof[b], dK[6:, 6:])
            except NotPositiveDefinite:
                self._chol_valid = False
                self._factor_stale = True

    def _break(self, bonds: np.ndarray) -> None:
        """Intact bonds become broken: their intact block leaves the assembly (the contact block, if
        any, comes with the next Newton iteration)."""
        for b in bonds:
            self._add_block(int(b), -self._D0[b])
        self._status[bonds] = OPEN
        self._status_tan[bonds] = OPEN
        self._tan[bonds] = 0.0
        self._tdir[bonds] = 0.0
        self._slip[bonds] = 0.0  # the sticking history continues from the intact state (s = 0)
        self._bend_ref[bonds] = 0.0
        self._Y_valid = False

    def _cg(self, rhs: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """CG on the tangent, preconditioned (`_build_preconditioner`)."""
        if self._factor_stale:
            self._factor_stale = False
            self._build_preconditioner()
        it = [0]

        def count(_xk: np.ndarray) -> None:
            it[0] += 1

        x, info = spla.cg(self._A, rhs, x0=x0, rtol=CG_TOLERANCE, atol=0.0, M=self._M, maxiter=5000,
                          callback=count)
        self.steps += 1
        self.iterations += it[0]
        if self._rebuild_after is None:
            # the factor equals the tangent, so CG needs one iteration; the ones beyond it are the
            # round-off of the downdates (a particle cut loose is a downdate to the regularisation's
            # 1e-12). Refactor once they have cost what a factorisation costs.
            self._extra_iterations += max(it[0] - 1, 0)
            if self._extra_iterations > self._chol.factor_cost_solves:
                self._factor_stale = True
        elif it[0] > self._rebuild_after:
            self._build_preconditioner()
        if info != 0 or not np.all(np.isfinite(x)):
            raise RuntimeError(f"implicit route: CG did not converge (info {info}, {it[0]} iterations)")
        return x

    def _correction(self, Rq: np.ndarray, Re: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Newton correction (Δq, Δe) for residuals Rq, Re; the free normal strains by their Schur
        complement (zero stress on their axes), the others held."""
        dq = -self._cg(Rq)
        de = np.zeros(6)
        F = self._free_e
        if F:
            if not self._Y_valid:
                Y = np.zeros((self._n6, len(F)))
                for c, a in enumerate(F):
                    x0 = self._Y[:, c] if self._Y is not None else None
                    Y[:, c] = self._cg(self._Kqe[:, a], x0=x0)
                self._Y, self._Y_valid = Y, True
            Kf = self._Kqe[:, F]
            S = self._net.Kee[np.ix_(F, F)] - Kf.T @ self._Y
            de_f = np.linalg.solve(S, -Re[F] - Kf.T @ dq)
            dq -= self._Y @ de_f
            de[F] = de_f
        return dq, de

    def _residual(self, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Residual forces on the fluctuation dofs Rq (6n,), on the strains Re (6,) (V Σ), and the
        equilibrium measure: the largest particle force (moment) over the largest bond force (moment)."""
        Bf = np.einsum("bji,bj->bi", self._B, f)  # (nb, 18) = Bᵀ f
        Rq = np.bincount(self._dof.ravel(), weights=Bf[:, 6:].ravel(), minlength=self._n6)
        Re = Bf[:, :6].sum(axis=0)
        Fmax = max(float(np.max(np.linalg.norm(f[:, :3], axis=1))), 1e-300)
        Mmax = max(float(np.max(np.linalg.norm(f[:, 3:], axis=1))), 1e-300)
        r = Rq.reshape(-1, 6)
        res = max(float(np.max(np.linalg.norm(r[:, :3], axis=1))) / Fmax,
                  float(np.max(np.linalg.norm(r[:, 3:], axis=1))) / Mmax)
        F = self._free_e
        if F:  # the free axes' stress against the largest stress component
            res = max(res, float(np.max(np.abs(Re[F]))) / max(float(np.max(np.abs(Re))), 1e-300))
        return Rq, Re, res

    def _equilibrate(self, e_axis: float, q0: np.ndarray, e0: np.ndarray) -> tuple:
        """Newton's method at imposed strain e_axis from the guess (q0, e0), with the committed history.
        Returns (q, e, f, trial, residual)."""
        q, e = q0.copy(), e0.copy()
        e[self.axis] = e_axis
        F = self._free_e
        f, trial = self._forces(self._delta(e, q), commit=False)
        Rq, Re, res = self._residual(f)
        for _ in range(MAX_NEWTON):
            if res <= self.tol:
                return q, e, f, trial, res
            if trial["idx"].size:
                self._set_tangent(trial["idx"], trial)
            dq, de = self._correction(Rq, Re)
            # backtracking on the residual norm: a contact that opens or closes inside the step (the
            # unilateral law is piecewise linear) can make the full Newton step overshoot and cycle
            merit0 = float(Rq @ Rq + Re[F] @ Re[F])
            alpha = 1.0
            for _ls in range(LINE_SEARCH_STEPS):
                q1, e1 = q + alpha * dq, e + alpha * de
                f1, trial1 = self._forces(self._delta(e1, q1), commit=False)
                Rq1, Re1, res1 = self._residual(f1)
                if float(Rq1 @ Rq1 + Re1[F] @ Re1[F]) < merit0 or res1 <= self.tol:
                    break
                alpha *= 0.5
            q, e, f, trial, Rq, Re, res = q1, e1, f1, trial1, Rq1, Re1, res1
        raise RuntimeError(f"implicit route: no equilibrium in {MAX_NEWTON} Newton iterations at strain "
                           f"{e_axis * 1.0:.4g} (residual {res:.2e})")

    def _relax(self, eps: float) -> tuple | None:
        """Damped relaxation (FIRE, Bitzek et al. 2006) at the strain eps from the committed state, for
        a state Newton does not reach (a block held only by slipping contacts after a break): the
        dynamics the explicit route follows through such an event, with each dof's mass the diagonal
        of the intact stiffness (the quasi-static state does not depend on the masses). Bonds that
        reach Eq 7 on the way break (the avalanche); the slip history is committed at every iterate,
        its friction work counted. Newton is not tried again part-way: near such a state its tangent
        is nearly singular, and its CG iterations cost more than the relaxation (measured on the soft
        case of bench/time_to_solution.py). Returns (q, e, f, trial, residual) at the equilibrium
        tolerance, or None after RELAX_MAX_ITERATIONS."""
        F = self._free_e
        m = np.concatenate([self._mass_q, np.diag(self._net.Kee)[F]])
        sq = np.sqrt(m)
        q, e = self._q.copy(), self._e.copy()
        e[self.axis] = eps
        v = np.zeros(len(m))  # velocity of the mass-scaled coordinates y = √m x
        dt, alpha, positive = FIRE_DT_START, FIRE_ALPHA_START, 0
        for _ in range(RELAX_MAX_ITERATIONS):
            self.relax_iterations += 1
            f, trial = self._forces(self._delta(e, q), commit=False)
            Rq, Re, res = self._residual(f)
            if res <= self.tol:
                return q, e, f, trial, res
            ratios = self._ratios(f)
            over = np.flatnonzero(ratios >= BREAK_RATIO)
            if over.size:
                self.broken_at_strain[over] = eps
                self._break(over)
                continue
            if trial["idx"].size:
                self.energies["friction"] += float(np.sum(trial["T"] * trial["dslip"])) * self._escale
                self._forces(self._delta(e, q), commit=True)
            force = -np.concatenate([Rq, Re[F]]) / sq
            power = float(force @ v)
            if power > 0.0:
                fn = float(np.linalg.norm(force))
                v = (1.0 - alpha) * v + alpha * float(np.linalg.norm(v)) * force / max(fn, 1e-300)
                positive += 1
                if positive > FIRE_N_MIN:
                    dt, alpha = min(dt * FIRE_DT_GROW, FIRE_DT_MAX), alpha * FIRE_ALPHA_SHRINK
            else:
                v[:] = 0.0
                dt, alpha, positive = dt * FIRE_DT_SHRINK, FIRE_ALPHA_START, 0
            v += dt * force
            x = dt * v / sq
            q = q + x[: self._n6]
            if F:
                e[F] = e[F] + x[self._n6:]
        return None

    # -- Eq 7 along an increment -----------------------------------------------------------------
    def _rankine_terms(self, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self._nrm
        N = np.einsum("bi,bi->b", f[:, :3], n)
        return N, f[:, :3] - N[:, None] * n

    def _ratios(self, f: np.ndarray) -> np.ndarray:
        """(nb,) Rankine stress over strength of intact bonds (0 for broken ones): Eq 7."""
        N, T = self._rankine_terms(f)
        out = rankine_stress(N, np.linalg.norm(T, axis=1), self._r_star) / self._strength_s  # Eq 7
        out[self._status != INTACT] = 0.0
        return out

    def _crossing(self, f0: np.ndarray, f1: np.ndarray) -> np.ndarray:
        """(nb,) fraction t of the increment f0 -> f1 at which each intact bond reaches Eq 7 (forces
        affine in t: |T(t)|² + s N(t) − s² = 0, the smaller positive root; inf if none)."""
        N0, T0 = self._rankine_terms(f0)
        N1, T1 = self._rankine_terms(f1)
        dN, dT = N1 - N0, T1 - T0
        s = self._s_break
        a = np.einsum("bi,bi->b", dT, dT)
        b = 2.0 * np.einsum("bi,bi->b", T0, dT) + s * dN
        c = np.einsum("bi,bi->b", T0, T0) + s * N0 - s * s
        disc = np.maximum(b * b - 4.0 * a * c, 0.0)
        den = b + np.sqrt(disc)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(den > 0.0, -2.0 * c / den, np.inf)
        t = np.where(c >= 0.0, 0.0, t)
        t[self._status != INTACT] = np.inf
        return t

    # -- states ------------------------------------------------------------------------------------
    def _commit(self, q: np.ndarray, e: np.ndarray, f: np.ndarray, trial: dict, res: float) -> None:
        """Accept an equilibrium: friction work of its slips, the history, the work of the strain step."""
        if trial["idx"].size:
            self.energies["friction"] += float(np.sum(trial["T"] * trial["dslip"])) * self._escale
            self._forces(self._delta(e, q), commit=True)
        stress = self._stress(f)
        if self._points:
            prev = self._points[-1]
            de = e - prev["e"]
            self.energies["work"] += 0.5 * float((prev["stress_s"] + stress) @ de) * self._vol * self._escale
        self._q, self._e = q, e
        self.residual = max(self.residual, res)

    @property
    def _escale(self) -> float:
        return self._s0 * self._r0**3  # scaled energy -> J

    def _stress(self, f: np.ndarray) -> np.ndarray:
        """(6,) Love stress (Eq 9, Voigt, scaled): V⁻¹ Σ_b B_e,bᵀ f_b over every force-carrying bond."""
        return np.einsum("bji,bj->i", self._B[:, :, 0:6], f) / self._vol

    def _record(self, f: np.ndarray, res: float) -> None:
        d = self._delta(self._e, self._q)
        stored = float(self._bond_energy(d, f).sum()) * self._escale
        self.energies["stored"] = stored
        stress_s = self._stress(f)
        ph = self.bond_phase[self._status != INTACT]
        E = self.energies
        self._points.append({
            "e": self._e.copy(), "stress_s": stress_s, "stress": stress_s * self._s0, "res": res,
            "broken": (int(np.sum(ph == 1)), int(np.sum(ph == 0)), int(np.sum(ph == 2))), "steps": self.steps,
            "work": E["work"], "stored": stored, "friction": E["friction"], "released": E["released"],
        })
        s_axis = float(stress_s[self.axis] * self._s0)
        if s_axis > self._peak:
            self._peak, self._strain_at_peak = s_axis, float(self._e[self.axis])

    # -- the loading ---------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return bool(self.reason)

    @property
    def strain(self) -> float:
        return float(self._e[self.axis])

    def _cap(self) -> float:
        return float(self.max_strain) if self.max_strain is not None else config.SAFE_MAX_STRAIN

    def advance(self, max_events: int | None = None) -> bool:
        """Run up to `max_events` accepted states (all remaining if None); True once finished."""
        done = 0
        while not self.finished and (max_events is None or done < max_events):
            done += 1
            if self.max_solves is not None and self.steps >= self.max_solves:
                self.reason = "max_steps"
                break
            f_now, _ = self._forces(self._delta(self._e, self._q), commit=False)
            ratios = self._ratios(f_now)
            if ratios.max() >= BREAK_RATIO:  # avalanche: break at the current strain
                self._break_and_relax(ratios, f_now)
                continue
            if self._end_of_loading():
                break
            self._load_step(f_now)
        return self.finished

    def _end_of_loading(self) -> bool:
        eps = self.strain
        s_axis = float(self._points[-1]["stress"][self.axis])
        if self._peak > 0 and np.isfinite(self.broken_at_strain).any():
            if s_axis < self.finish_fraction * self._peak:
                self.reason = "failure complete"
            elif (self.arrest_strain_fraction is not None and self._strain_last_break > self._strain_at_peak
                  and eps - self._strain_last_break > float(self.arrest_strain_fraction) * self._strain_at_peak):
                self.reason = "crack arrested"
        if not self.reason and eps >= self._cap() * (1.0 - 1e-12):
            self.reason = "max_strain"
        return self.finished

    def _load_step(self, f_now: np.ndarray) -> None:
        """Raise the strain by the increment (to the cap at most), stopping at the first break."""
        eps0 = self.strain
        de = min(self._step, self._cap() - eps0)
        try:
            q1, e1, f1, trial1, res1 = self._equilibrate(eps0 + de, self._q + de * self._rate_q,
                                                         self._e + de * self._rate_e)
        except RuntimeError:
            # Newton finds no equilibrium over the increment (after breaks, a block held by slipping
            # contacts, or a free lateral axis whose cell is nearly cut): shorter increments first,
            # then the relaxation over the shortest
            if de > float(self.strain_increment) * MIN_STEP_FRACTION:
                self._step = de / 4.0
                return
            self._relaxed_load_step(eps0 + de)
            return
        self._rate_q, self._rate_e = (q1 - self._q) / de, (e1 - self._e) / de
        t = self._crossing(f_now, f1)
        tb = float(t.min())
        if tb >= 1.0:  # no break inside the increment
            self._commit(q1, e1, f1, trial1, res1)
            self._record(f1, res1)
            self._step = min(2.0 * self._step, float(self.strain_increment))
            return
        # the first break inside the increment: the state at its strain (exact when the response is
        # affine over the increment: no broken bond changed state or slipped; else solved again)
        affine = trial1["idx"].size == 0 or (np.array_equal(trial1["status"], self._status[trial1["idx"]])
                                             and not np.any(trial1["status"] == SLIP))
        eps_b = eps0 + tb * de
        if affine:
            q, e = self._q + tb * (q1 - self._q), self._e + tb * (e1 - self._e)
            f, trial = self._forces(self._delta(e, q), commit=False)
            _, _, res = self._residual(f)
            if res > self.tol:
                q, e, f, trial, res = self._equilibrate(eps_b, q, e)
        else:
            q, e, f, trial, res = self._equilibrate(eps_b, self._q + tb * (q1 - self._q), self._e)
        self._commit(q, e, f, trial, res)
        self._record(f, res)
        self._step = max(de, 1e-12)

    def _relaxed_load_step(self, eps: float) -> None:
        """A load step to `eps` by the relaxation (`_relax`), bonds breaking on the way. The work is the
        trapezoid of the step, as in `_commit`; the energy the breaks released is what the balance of
        the step leaves (work − Δstored − friction), the only way to split it on a path that is not
        solved state by state."""
        relaxed = self._relax(eps)
        if relaxed is None:
            raise RuntimeError(f"implicit route: no equilibrium at strain {eps:.4g} by Newton or the relaxation")
        q, e, f, trial, res = relaxed
        before = dict(self.energies)
        self._commit(q, e, f, trial, res)
        stored_after = float(self._bond_energy(self._delta(e, q), f).sum()) * self._escale
        E = self.energies
        E["released"] += ((E["work"] - before["work"]) - (stored_after - before["stored"])
                          - (E["friction"] - before["friction"]))
        if np.isfinite(self.broken_at_strain).any():
            self._strain_last_break = max(self._strain_last_break, float(np.nanmax(self.broken_at_strain)))
        self._record(f, res)

    def _break_and_relax(self, ratios: np.ndarray, f_now: np.ndarray) -> None:
        """Break the most overstressed bond(s) at the current strain and re-equilibrate (the load drop)."""
        over = np.flatnonzero(ratios >= BREAK_RATIO)
        k = max(1, int(self.breaks_per_solve))
        bonds = over[np.argsort(-ratios[over], kind="stable")[:k]]
        eps = self.strain
        d = self._delta(self._e, self._q)
        stored_before = float(self._bond_energy(d, f_now).sum()) * self._escale
        friction_before = self.energies["friction"]
        self.broken_at_strain[bonds] = eps
        self._strain_last_break = eps
        self._break(bonds)
        try:
            q, e, f, trial, res = self._equilibrate(eps, self._q, self._e)
        except RuntimeError as exc:
            relaxed = self._relax(eps)
            if relaxed is None:
                if self._peak > 0:  # after the peak: the run ends at its last equilibrium, and says why
                    self.reason = f"no equilibrium after the peak ({exc}; relaxation: none in {RELAX_MAX_ITERATIONS})"
                    return
                raise
            q, e, f, trial, res = relaxed
        self._commit(q, e, f, trial, res)
        stored_after = float(self._bond_energy(self._delta(e, q), f).sum()) * self._escale
        self.energies["released"] += stored_before - stored_after - (self.energies["friction"] - friction_before)
        self._record(f, res)

    # -- checkpoint ------------------------------------------------------------------------------
    _STATE_ARRAYS = ("_e", "_q", "_status", "_status_tan", "_rate_q", "_rate_e", "_tan", "_tdir", "_slip",
                     "_bend_ref", "broken_at_strain")
    _STATE_SCALARS = ("_peak", "_strain_at_peak", "_strain_last_break", "_step", "steps", "residual",
                      "iterations", "factorizations", "relax_iterations")
    _POINT_KEYS = ("e", "stress_s", "stress", "res", "broken", "steps", "work", "stored", "friction", "released")

    def get_state(self) -> dict[str, object]:
        """The run's state as a flat dict of arrays, numbers and strings (a checkpoint): the committed
        state, the bond histories, the tangent's bond states, the curve points and the counters. The
        assembled tangent and its factor are not in it: `from_state` rebuilds them from the bond states."""
        out: dict[str, object] = {k: np.array(getattr(self, k)) for k in self._STATE_ARRAYS}
        out.update({k: float(getattr(self, k)) for k in self._STATE_SCALARS})
        out["reason"] = self.reason
        out.update({f"energy.{k}": float(v) for k, v in self.energies.items()})
        for k in self._POINT_KEYS:
            out[f"points.{k}"] = np.array([p[k] for p in self._points])
        return out

    def set_state(self, state: dict) -> None:
        """Resume from `get_state()` of a run on the same inputs: the state restored, the tangent
        re-assembled from the bond states and refactored. The next states equal the uninterrupted
        run's to the equilibrium tolerance (the factor is fresh, not the updated one: CG's round-off
        differs)."""
        def scalar(k: str) -> object:
            v = state[k]
            v = v.item() if isinstance(v, np.ndarray | np.generic) and np.ndim(v) == 0 else v
            return v.decode() if isinstance(v, bytes) else v

        for k in self._STATE_ARRAYS:
            cur = getattr(self, k)
            setattr(self, k, np.array(state[k], dtype=cur.dtype).reshape(cur.shape))
        for k in self._STATE_SCALARS:
            setattr(self, k, type(getattr(self, k))(scalar(k)))
        self.reason = str(scalar("reason"))
        self.energies = {k: float(scalar(f"energy.{k}")) for k in self.energies}
        cols = {k: np.asarray(state[f"points.{k}"]) for k in self._POINT_KEYS}
        self._points = [{"e": cols["e"][i].copy(), "stress_s": cols["stress_s"][i].copy(),
                         "stress": cols["stress"][i].copy(), "res": float(cols["res"][i]),
                         "broken": tuple(int(x) for x in cols["broken"][i]), "steps": int(cols["steps"][i]),
                         **{k: float(cols[k][i]) for k in ("work", "stored", "friction", "released")}}
                        for i in range(len(cols["res"]))]
        for b in np.flatnonzero(self._status != INTACT):  # the tangent of the restored bond states
            D = self._block_D(int(b), bool(self._status_tan[b] >= STICK), float(self._tan[b]), self._tdir[b])
            self._net.add(int(b), self._net.bond_block(int(b), D - self._D0[b]))
        self._Y, self._Y_valid = None, False
        self._build_preconditioner()

    # -- results -----------------------------------------------------------------------------
    @property
    def last_point(self) -> tuple[float, np.ndarray]:
        p = self._points[-1]
        return float(p["e"][self.axis]), p["stress"]

    def fraction_done(self) -> float:
        """Rough estimate: strain over the cap, or the post-peak stress drop."""
        if self.finished:
            return 1.0
        f = self.strain / self._cap()
        if self._peak > 0 and np.isfinite(self.broken_at_strain).any():
            drop = (1.0 - float(self._points[-1]["stress"][self.axis]) / self._peak) / (1.0 - self.finish_fraction)
            f = max(f, 0.5 + 0.5 * drop)
        return float(min(max(f, 0.0), 0.999))

    @property
    def curve(self) -> dict[str, np.ndarray]:
        """One point per accepted state (before and after each break), the explicit route's keys;
        `kinetic_energy` 0 (no dynamics), `ke_normalized` the equilibrium residual, energies [J]."""
        pts = self._points
        k = len(pts)
        other = [a for a in range(3) if a != self.axis]
        work = np.array([p["work"] for p in pts])
        stored = np.array([p["stored"] for p in pts])
        fric = np.array([p["friction"] for p in pts])
        rel = np.array([p["released"] for p in pts])
        return {"step": np.array([p["steps"] for p in pts], np.int64),
                "strain": np.array([p["e"][self.axis] for p in pts]),
                "stress": np.array([p["stress"] for p in pts]),
                "lateral_strain": np.array([[p["e"][a] for a in other] for p in pts]),
                "broken_interface": np.array([p["broken"][0] for p in pts], np.int64),
                "broken_tablet": np.array([p["broken"][1] for p in pts], np.int64),
                "broken_mixed": np.array([p["broken"][2] for p in pts], np.int64),
                "kinetic_energy": np.zeros(k), "ke_normalized": np.array([p["res"] for p in pts]),
                "work_cell": work, "stored_energy": stored, "friction_energy": fric,
                "damping_energy": np.zeros(k), "released_energy": rel,
                "energy_residual": work - stored - fric - rel}
