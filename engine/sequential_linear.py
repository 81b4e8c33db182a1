"""Sequential-linear loading: the elastic-brittle part of a test by linear solves between bond breaks.

The explicit route (Sec. 2.3) reaches each quasi-static state by time stepping until Eq 8's kinetic
energy has decayed; for a soft interface (E_i/E_t = 1e-3) that takes ~10⁵ steps per state. Lattice
fracture models get the same states without dynamics (the "sequentially linear" or event-driven
scheme): the intact network is linear (Eqs 3-6, small strain, `engine.static_solve`), so under an
imposed strain ε along one axis (the other normal strains and the shears held at 0, as the explicit
route's fixed lateral boundary) every bond's Rankine stress (Eq 7) is proportional to ε. One solve
per event gives the strain at which the next bond reaches its strength; that bond is removed and the
network solved again:

    ε_b = σ_Rc,b / σ_bR,b(ε = 1)            (Eq 7 is positively homogeneous of degree 1 in ε)
    ε_k = max(ε_{k−1}, min_b ε_b)            (strain control: a break that needs less strain than
                                              already imposed is part of an avalanche at ε_{k−1})
    Σ_k = C_{k−1}[:, a] ε_k                  (the Love stress, Eq 9, of the network just before break k)

What it leaves out: friction and contact of the broken bonds (a broken bond carries nothing; the
first breaks open in tension or shear at the gap ends, where the crack faces do not touch) and the
dynamic overshoot of a break. It is the route for initiation (Σ_init, the first breaks, regime 3's
avalanche); the explicit route stays the reference for the frictional post-failure part.

Solver: CG preconditioned by a smoothed-aggregation AMG hierarchy of the *intact* network (built
once; removing a few bonds leaves it a good preconditioner), warm-started from the previous event's
solution, so an event costs a few CG iterations instead of a new factorisation.

Units: SI at the interface (strain [-], stress [Pa]); internally lengths are scaled by the mean
radius and stresses by the largest σ_N, as in `engine.static_solve.BondNetwork`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from engine.assembly import FluctuationStiffness, NetworkLoadingInput
from engine.bond_law import rankine_stress
from engine.static_solve import amg_hierarchy

_AXIS = {"x": 0, "y": 1, "z": 2}
#: relative residual of every CG solve (at 4,000 particles 1e-6 and 1e-9 give the same break strains to 6
#: digits at 60 % of the iterations)
CG_TOLERANCE = 1e-6
#: the run ends when the network's stiffness along the loaded axis has fallen below this share of
#: the intact one (failure: cut through), or at `max_breaks`
FAILURE_STRESS_SHARE = 0.05


@dataclass
class SequentialLinearRun(NetworkLoadingInput):
    """Event-driven elastic-brittle loading of a periodic bond network along one axis.

    Inputs as `engine.simulation.Simulation`: positions, radii [m], box [m], bonded pairs, per-bond
    σ_N*, σ_T*, strength σ_Rc [Pa]; `max_strain` [-] stops the loading there (None: no cap).
    `advance` breaks bonds one event at a time. Outputs: `curve`
    (dict of arrays in the layout of the explicit route's curves, one point per event: the state just
    before that break), `broken_at_strain` (nb,) [-] (NaN: intact), `steps` (events), `reason`,
    `residual` (worst relative CG residual), `iterations` (CG iterations, all events).
    """

    max_breaks: int = 1000
    tol: float = CG_TOLERANCE
    steps: int = field(init=False, default=0)
    reason: str = field(init=False, default="")
    residual: float = field(init=False, default=0.0)
    iterations: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, float)
        rad = np.asarray(self.radius, float)
        pairs = np.asarray(self.pairs, np.int64).reshape(-1, 2)
        n, nb = len(rad), len(pairs)
        self.pairs = pairs
        self.axis = _AXIS[self.direction]
        net = FluctuationStiffness(pos, rad, self.box, pairs, self.sigma_n, self.sigma_t)
        self._net = net
        self._r0, self._s0 = net.r0, net.s0
        self._B, self._D, self._n, self._dof = net.B, net.D, net.normal, net.dof
        self._r_star = net.k["r_star"]  # scaled; Eq 7's beam area is 4π R*²
        self._strength = np.asarray(self.strength, float) / self._s0
        self._vol = net.vol
        self._A, self._Kqe = net.A, net.Kqe
        ml = amg_hierarchy(net.A, net.near_null, max_coarse=2000, coarse_solver="splu")
        self._M = ml.aspreconditioner(cycle="V")
        self._x = np.zeros(6 * n)
        self._intact = np.ones(nb, bool)
        self.broken_at_strain = np.full(nb, np.nan)
        self._eps = 0.0
        self._peak = 0.0
        self._points: list[tuple[float, np.ndarray, int, int, int]] = [(0.0, np.zeros(6), 0, 0, 0)]
        self._solve()
        self.C_intact = self.stress_per_strain() * self._s0  # (6,) [Pa] column a of the intact C

    # -- one linear state ------------------------------------------------------------------
    def _solve(self) -> None:
        b = -self._Kqe[:, self.axis]
        it = [0]

        def count(_xk: np.ndarray) -> None:
            it[0] += 1

        x, info = spla.cg(self._A, b, x0=self._x, rtol=self.tol, atol=0.0, M=self._M, maxiter=5000,
                          callback=count)
        r = float(np.linalg.norm(self._A @ x - b) / max(np.linalg.norm(b), 1e-300))
        if info != 0 or not np.isfinite(r) or r > 100 * self.tol:
            raise RuntimeError(f"sequential-linear CG did not converge (info {info}, relative residual {r:.2e})")
        self._x = x
        self.iterations += it[0]
        self.residual = max(self.residual, r)

    def stress_per_strain(self) -> np.ndarray:
        """(6,) Love stress (Eq 9, Voigt) of the current network per unit imposed strain, scaled."""
        return (self._net.Kee[:, self.axis] + self._Kqe.T @ self._x) / self._vol

    def critical_strains(self) -> np.ndarray:
        """(nb,) strain at which each intact bond reaches σ_Rc under the current network (inf: broken
        or never, e.g. pure compression)."""
        p = self.pairs
        e = np.zeros((len(p), 6))
        e[:, self.axis] = 1.0
        q = np.concatenate([e, self._x[self._dof]], axis=1)
        f = np.einsum("bij,bj->bi", self._D, np.einsum("bij,bj->bi", self._B, q))[:, :3]
        # f = D δ is the force on i (tension along +n), as in BondNetwork.bond_response
        N = np.einsum("bi,bi->b", f, self._n)
        T = np.linalg.norm(f - N[:, None] * self._n, axis=1)
        s_r = rankine_stress(N, T, self._r_star)
        out = np.full(len(p), np.inf)
        ok = self._intact & (s_r > 0)
        out[ok] = self._strength[ok] / s_r[ok]
        return out

    def _remove(self, b: int) -> None:
        self._net.add(b, -self._net.bond_block(b))
        self._intact[b] = False

    # -- the loading ------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return bool(self.reason)

    def advance(self, max_events: int | None = None) -> bool:
        """Run up to `max_events` break events (all remaining if None); True once finished."""
        done = 0
        while not self.finished and (max_events is None or done < max_events):
            crit = self.critical_strains()
            b = int(np.argmin(crit))
            if not np.isfinite(crit[b]):
                self.reason = "no bond can break"
                break
            if self.max_strain is not None and crit[b] > self.max_strain >= self._eps:
                # the imposed strain stops before the next break: the last state is linear up to it
                e = float(self.max_strain)
                self._points.append((e, self.stress_per_strain() * e * self._s0, *self._points[-1][2:]))
                self._eps = e
                self.reason = "max_strain"
                break
            self._eps = max(self._eps, float(crit[b]))
            stress = self.stress_per_strain() * self._eps * self._s0
            self._peak = max(self._peak, float(stress[self.axis]))
            self.broken_at_strain[b] = self._eps
            self._remove(b)
            self.steps += 1
            done += 1
            ph = self.bond_phase[~self._intact]
            self._points.append((self._eps, stress, int(np.sum(ph == 1)), int(np.sum(ph == 0)), int(np.sum(ph == 2))))
            if self.steps >= self.max_breaks:
                self.reason = "max_breaks"
                continue
            self._solve()
            # failure: the damaged network's stiffness along the axis has fallen below a small share
            # of the intact one (cut through; what is left is the regularisation)
            if self.stress_per_strain()[self.axis] * self._s0 < FAILURE_STRESS_SHARE * self.C_intact[self.axis]:
                self.reason = "failure complete"
                e = self._eps
                self._points.append((e, self.stress_per_strain() * e * self._s0, *self._points[-1][2:]))
        return self.finished

    @property
    def last_point(self) -> tuple[float, np.ndarray]:
        """Strain [-] and Voigt stress [Pa] of the latest event (the unloaded state before any)."""
        return self._points[-1][0], self._points[-1][1]

    @property
    def curve(self) -> dict[str, np.ndarray]:
        """One point per event (strain, Voigt stress [Pa] just before that break, the broken counts
        including it), led by the unloaded state and the intact state at the first break's strain;
        the explicit route's curve keys (kinetic energy 0: there are no dynamics)."""
        pts = list(self._points)
        if len(pts) > 1:  # the intact state at the first break's strain: the elastic slope is C exactly
            pts.insert(1, (pts[1][0], pts[1][1], 0, 0, 0))
        k = len(pts)
        z = np.zeros(k)
        return {"step": np.arange(k, dtype=np.int64), "strain": np.array([p[0] for p in pts]),
                "stress": np.array([p[1] for p in pts]), "lateral_strain": np.zeros((k, 2)),
                "broken_interface": np.array([p[2] for p in pts], np.int64),
                "broken_tablet": np.array([p[3] for p in pts], np.int64),
                "broken_mixed": np.array([p[4] for p in pts], np.int64),
                "kinetic_energy": z.copy(), "ke_normalized": z.copy()}
