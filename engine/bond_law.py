"""The beam bond law of Radi et al. (2019), Secs. 2.1-2.2, for one bond and its parameters.

Three tiers (after jax-md): `beam_bond` is the law for one bond (compiled, called by the step
kernel in `engine.integrate` and by the tests); the NumPy formulas below (Eqs 1-2 and 3-7 over arrays
of bonds) are the only ones: the explicit kernel's parameters (`engine.simulation`), the assembled
stiffness of the static and sequential-linear routes (`engine.static_solve`) and the per-bond phase
table of a spec (`engine.runner`) all call them.

Sign conventions. l = x_j - x_i (minimum image), n = l/|l|. delta_N = |l| - L0 (extension positive).
N = k_n delta_N is the normal force, tension positive; the force of the bond on particle i is
F_i = N n + k_t u_s (the opposite acts on j), where u_s is the tangential displacement of j's
contact point relative to i's. The paper's Eqs 3-4 (N = -4 sigma_N R* delta_N n, with its delta_N
counted positive in approach) are the same law. theta_N and theta_T are the rotations of j relative
to i; the moments on i are +k_twist theta_N n + k_bend theta_T (minus on j), i.e. Eqs 5-6 acting on j.

Contact points: i's lever arm is a_i = |l| R_i/(R_i + R_j), so a_i + a_j = |l| even when the rest
length differs from R_i + R_j (kappa up to 1.075): a rigid rotation then moves both contact points
alike (objectivity) and the bond conserves angular momentum exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

import engine._numba_env  # noqa: F401
from engine.config import ERROR_MODEL, FASTMATH
from engine.state import (
    H_BEND,
    H_DIST,
    H_SHEAR,
    H_TWIST,
    L_TORQUE_I,
    L_TORQUE_J,
    P_FRAC,
    P_KB,
    P_KN,
    P_KT,
    P_KTC,
    P_KTW,
    P_L0,
    P_RSTAR,
)

PHASE_TABLET, PHASE_INTERFACE, PHASE_MIXED = 0, 1, 2

# ---- the law of a broken bond in contact (Sec. 2.2), as codes of the compiled kernel ----------------
#: M_T of a broken bond in contact: Eq 6 on the bending since contact ('elastic', Sec. 2.2 keeps it),
#: the same capped at μ|N|R* (a rolling-friction cap), or none.
MOMENT_ELASTIC, MOMENT_CAPPED, MOMENT_NONE = 0, 1, 2
#: where compression starts: at the bond's rest length L0 (stress-free at bonding) or at R1 + R2.
NORMAL_BOND_LENGTH, NORMAL_RADII_SUM = 0, 1
MOMENT_CODES = {"elastic": MOMENT_ELASTIC, "capped": MOMENT_CAPPED, "none": MOMENT_NONE}
NORMAL_CODES = {"bond_length": NORMAL_BOND_LENGTH, "radii_sum": NORMAL_RADII_SUM}


def mindlin_ratio(poisson_ratio: np.ndarray | float) -> np.ndarray | float:
    """k_t/k_n of two like elastic spheres in sticking contact (Mindlin 1949): 8G*a/(2E*a) =
    2(1 − ν)/(2 − ν)."""
    return 2.0 * (1.0 - poisson_ratio) / (2.0 - poisson_ratio)


@dataclass(frozen=True)
class ContactLaw:
    """The law of a broken bond in contact and of contacts between never-bonded particles (Sec. 2.2):
    the normal stiffness of the intact bond in compression only, a tangential spring capped by
    Coulomb μ|N|, and the bending moment M_T. The fields choose where the paper is silent:

    - moment: 'elastic' (Eq 6), 'capped' (|M_T| ≤ μ|N|R*, the excess dissipated like slip), 'none';
    - bending_history: 'kept' (a bond broken in compression keeps the bending it had) or 'reset'
      (M_T counts from the break);
    - normal_reference: 'bond_length' (compression from L0, so a broken bond closes where it was
      stress-free) or 'radii_sum' (from R1 + R2, the spheres' touching distance);
    - tangential: 'bond' (the intact k_t of Eq 4) or 'mindlin' (Hertz–Mindlin in sticking, as Sec. 2.2
      states: k_t = 2(1 − ν)/(2 − ν) k_n with the bond's k_n and the phase's ν).

    `poisson` holds (ν_tablet, ν_interface) for 'mindlin'; a mixed bond takes their mean."""

    moment: str = "elastic"
    bending_history: str = "kept"
    normal_reference: str = "bond_length"
    tangential: str = "bond"
    poisson: tuple[float, float] = (0.2, 0.2)

    def __post_init__(self) -> None:
        for name, allowed in (("moment", MOMENT_CODES), ("normal_reference", NORMAL_CODES),
                              ("bending_history", ("kept", "reset")), ("tangential", ("bond", "mindlin"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"contact.{name} = {getattr(self, name)!r}; allowed: {', '.join(map(repr, allowed))}")

    def kernel_codes(self) -> tuple[int, int, int]:
        """(moment code, normal-reference code, 1 if the bending history resets at the break)."""
        return MOMENT_CODES[self.moment], NORMAL_CODES[self.normal_reference], int(self.bending_history == "reset")

    def tangential_ratio_phase(self) -> np.ndarray | None:
        """(3,) k_t/k_n of the broken law per bond phase (tablet, interface, mixed), None for 'bond'."""
        if self.tangential == "bond":
            return None
        nu_t, nu_i = self.poisson
        return np.array([mindlin_ratio(nu_t), mindlin_ratio(nu_i), mindlin_ratio(0.5 * (nu_t + nu_i))])

    def contact_stiffness(self, k_n: np.ndarray, k_t: np.ndarray, bond_phase: np.ndarray) -> np.ndarray:
        """(nb,) tangential stiffness [N/m] of each bond once broken and in contact."""
        ratio = self.tangential_ratio_phase()
        return np.array(k_t, float, copy=True) if ratio is None else ratio[np.asarray(bond_phase, np.int64)] * k_n

    @classmethod
    def from_spec(cls, sd: dict) -> ContactLaw:
        """The law of a validated spec dict (`engine.spec.Spec.model_dump()`)."""
        c = sd.get("contact") or {}
        return cls(moment=c.get("moment", "elastic"), bending_history=c.get("bending_history", "kept"),
                   normal_reference=c.get("normal_reference", "bond_length"), tangential=c.get("tangential", "bond"),
                   poisson=(float(sd["tablet"]["poisson_ratio"]), float(sd["interface"]["poisson_ratio"])))


def effective_radius(r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """R* = (1/R1 + 1/R2)^-1 [m] (Eq 1)."""
    return r1 * r2 / (r1 + r2)


def series(s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    """Series combination of two phases' sigma parameters [Pa] (Eq 2): 2 s1 s2/(s1 + s2).

    Eq 2 combines K_N = 2 sigma R_i of the two particles in series; for equal radii, and in the
    form used with R* (PHYSICS.md), sigma* = 2 sigma_1 sigma_2/(sigma_1 + sigma_2).
    """
    return 2.0 * s1 * s2 / (s1 + s2)


def phase_table_parameters(bond_phase: np.ndarray, tablet: tuple[float, float, float],
                           interface: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-bond (σ_N*, σ_T*, σ_Rc) [Pa] from the (σ_N, σ_T, σ_Rc) of each phase.

    bond_phase: (nb,) int, 0 tablet, 1 interface, 2 mixed (one particle of each phase). A mixed bond
    has the series stiffness of Eq 2 and the smaller strength (Sec. 3.1).
    """
    t = np.asarray(tablet, float)
    i = np.asarray(interface, float)
    table = np.array([t, i, [series(t[0], i[0]), series(t[1], i[1]), min(t[2], i[2])]])
    rows = table[np.asarray(bond_phase, np.int64)]
    return rows[:, 0].copy(), rows[:, 1].copy(), rows[:, 2].copy()


def stiffnesses(sigma_n: np.ndarray, sigma_t: np.ndarray, r_eff: np.ndarray) -> tuple[np.ndarray, ...]:
    """(k_n, k_t, k_twist, k_bend) of Eqs 3-6: 4 sigma_N R*, 4 sigma_T R* [N/m], 8 sigma_T R*^3,
    4 sigma_N R*^3 [N m/rad] (a beam of radius 2R*)."""
    return 4.0 * sigma_n * r_eff, 4.0 * sigma_t * r_eff, 8.0 * sigma_t * r_eff**3, 4.0 * sigma_n * r_eff**3


def beam_area(r_eff: np.ndarray) -> np.ndarray:
    """Cross-section of the beam of radius 2R* [m^2]: 4 pi R*^2 (Eq 7)."""
    return 4.0 * np.pi * r_eff**2


def break_force(strength: np.ndarray, r_eff: np.ndarray) -> np.ndarray:
    """Normal force [N] at which an unsheared bond reaches σ_Rc (Eq 7): σ_Rc times 4πR*²."""
    return strength * beam_area(r_eff)


def rankine_stress(normal_force: np.ndarray, tangential_force: np.ndarray, r_eff: np.ndarray) -> np.ndarray:
    """Rankine equivalent stress of the beam [Pa] (Eq 7), tension positive:
    sigma_bR = (sigma_bN + sqrt(sigma_bN^2 + 4 sigma_bT^2))/2, sigma_b = force/(4 pi R*^2)."""
    a = beam_area(r_eff)
    sn, st = normal_force / a, tangential_force / a
    return 0.5 * (sn + np.sqrt(sn * sn + 4.0 * st * st))


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def rotation_coefficients(px: float, py: float, pz: float) -> tuple[float, float]:
    """c1 = sin(phi)/phi, c2 = (1 - cos phi)/phi^2 of the finite rotation Q(phi) (Rodrigues), so that
    (Q - I) v = c1 (phi x v) + c2 phi x (phi x v). Series below 1e-2 rad (truncation < 1e-16);
    below 1e-8 rad c2 is returned as 0 (its term is under 1e-16 of the first-order one) so that the
    bond law can skip it."""
    p2 = px * px + py * py + pz * pz
    if p2 < 1e-16:  # phi < 1e-8 rad: (1 - cos)/phi^2 term below round-off of the first order
        return 1.0, 0.0
    if p2 < 1e-4:
        return 1.0 - p2 / 6.0 + p2 * p2 / 120.0, 0.5 - p2 / 24.0 + p2 * p2 / 720.0
    p = math.sqrt(p2)
    return math.sin(p) / p, (1.0 - math.cos(p)) / p2


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _rot_minus_identity(c1, c2, px, py, pz, vx, vy, vz):
    ax = py * vz - pz * vy
    ay = pz * vx - px * vz
    az = px * vy - py * vx
    if c2 == 0.0:  # rotation below 1e-8 rad: the second-order term is under round-off
        return c1 * ax, c1 * ay, c1 * az
    bx = py * az - pz * ay
    by = pz * ax - px * az
    bz = px * ay - py * ax
    return c1 * ax + c2 * bx, c1 * ay + c2 * by, c1 * az + c2 * bz


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _carry2(vx, vy, vz, ux, uy, uz, ox, oy, oz, nx, ny, nz, psi):
    """Carry two tangential vectors v, u with the bond: the minimal rotation taking the old normal o
    to the new normal n, then a twist psi about n (the mean spin of the two particles), then a
    projection on the tangent plane of n (round-off only)."""
    kx = oy * nz - oz * ny
    ky = oz * nx - ox * nz
    kz = ox * ny - oy * nx
    c = ox * nx + oy * ny + oz * nz
    e1 = 1.0 - c
    if e1 < 1e-5:  # 1/(1 + c) = 1/(2 - e1) by its series (truncation < 1e-16): no division
        ic = 0.5 + e1 * (0.25 + e1 * (0.125 + e1 * 0.0625))
    else:
        ic = 1.0 / (1.0 + c)
    kv = (kx * vx + ky * vy + kz * vz) * ic
    rx = c * vx + (ky * vz - kz * vy) + kv * kx
    ry = c * vy + (kz * vx - kx * vz) + kv * ky
    rz = c * vz + (kx * vy - ky * vx) + kv * kz
    ku = (kx * ux + ky * uy + kz * uz) * ic
    qx = c * ux + (ky * uz - kz * uy) + ku * kx
    qy = c * uy + (kz * ux - kx * uz) + ku * ky
    qz = c * uz + (kx * uy - ky * ux) + ku * kz
    if psi != 0.0:
        p2 = psi * psi
        if p2 < 1e-4:
            cs = 1.0 - 0.5 * p2 + p2 * p2 / 24.0
            sn = psi * (1.0 - p2 / 6.0 + p2 * p2 / 120.0)
        else:
            cs = math.cos(psi)
            sn = math.sin(psi)
        tx = ny * rz - nz * ry
        ty = nz * rx - nx * rz
        tz = nx * ry - ny * rx
        rx = rx * cs + tx * sn
        ry = ry * cs + ty * sn
        rz = rz * cs + tz * sn
        tx = ny * qz - nz * qy
        ty = nz * qx - nx * qz
        tz = nx * qy - ny * qx
        qx = qx * cs + tx * sn
        qy = qy * cs + ty * sn
        qz = qz * cs + tz * sn
    d = rx * nx + ry * ny + rz * nz
    e = qx * nx + qy * ny + qz * nz
    return rx - d * nx, ry - d * ny, rz - d * nz, qx - e * nx, qy - e * ny, qz - e * nz


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL)
def beam_bond(b, lx, ly, lz, drot, i, j, params, history, load, broken, mu, moment=MOMENT_ELASTIC,
              normal_ref=NORMAL_BOND_LENGTH):
    """Update bond b to the branch vector l = (lx, ly, lz) [m] and write its force and torques.

    drot: (n, 5) per-particle rotation increments of the step (phi [rad], c1, c2). params,
    history, load: the packed per-bond arrays of `engine.state.BondState`. broken: 0 intact
    (Eqs 3-6), 1 broken (compression only, Coulomb-capped tangential force of stiffness P_KTC, M_T
    only). mu: Coulomb friction coefficient of broken bonds. moment, normal_ref: the `ContactLaw`
    codes of a broken bond's M_T and of where its compression starts.

    Returns (N [N] tension positive, |T|^2 [N^2], stored elastic energy [J], frictional dissipation of
    this step [J]).
    """
    onx = history[b, 0]
    ony = history[b, 1]
    onz = history[b, 2]
    lo = history[b, H_DIST]
    ox = onx * lo
    oy = ony * lo
    oz = onz * lo
    dist = math.sqrt(lx * lx + ly * ly + lz * lz)
    inv = 1.0 / dist
    nx = lx * inv
    ny = ly * inv
    nz = lz * inv
    f = params[b, P_FRAC]
    # Relative displacement of the contact points over the step (exact finite rotations):
    # du = dl - (Q_i - I)(f l_old) - (Q_j - I)((1 - f) l_old); zero for any rigid motion.
    pix = drot[i, 0]
    piy = drot[i, 1]
    piz = drot[i, 2]
    pjx = drot[j, 0]
    pjy = drot[j, 1]
    pjz = drot[j, 2]
    qix, qiy, qiz = _rot_minus_identity(drot[i, 3], drot[i, 4], pix, piy, piz, f * ox, f * oy, f * oz)
    g = 1.0 - f
    qjx, qjy, qjz = _rot_minus_identity(drot[j, 3], drot[j, 4], pjx, pjy, pjz, g * ox, g * oy, g * oz)
    dux = (lx - ox) - qix - qjx
    duy = (ly - oy) - qiy - qjy
    duz = (lz - oz) - qiz - qjz
    dn_ = dux * nx + duy * ny + duz * nz
    dux -= dn_ * nx
    duy -= dn_ * ny
    duz -= dn_ * nz
    psi = 0.5 * ((pix + pjx) * nx + (piy + pjy) * ny + (piz + pjz) * nz)
    sx, sy, sz, tx, ty, tz = _carry2(history[b, H_SHEAR], history[b, H_SHEAR + 1], history[b, H_SHEAR + 2],
                                     history[b, H_BEND], history[b, H_BEND + 1], history[b, H_BEND + 2],
                                     onx, ony, onz, nx, ny, nz, psi)
    sx += dux
    sy += duy
    sz += duz
    # Relative rotation of j with respect to i: twist (normal part) and bending (tangential part).
    rx = pjx - pix
    ry = pjy - piy
    rz = pjz - piz
    rn = rx * nx + ry * ny + rz * nz
    tx += rx - rn * nx
    ty += ry - rn * ny
    tz += rz - rn * nz
    twist = history[b, H_TWIST] + rn
    kn = params[b, P_KN]
    kt = params[b, P_KT]
    kb = params[b, P_KB]
    ktw = params[b, P_KTW]
    dN = dist - params[b, P_L0]
    fric = 0.0
    if broken == 0:
        N = kn * dN  # Eq 3
    else:
        if normal_ref == NORMAL_RADII_SUM:
            dN = dist - params[b, P_RSTAR] / (f * (1.0 - f))  # R* / (f (1 - f)) = R1 + R2
        if dN < 0.0:
            # Broken bond in contact: the same normal stiffness, compression only; tangential force
            # incremental (sticking, stiffness P_KTC) capped by Coulomb mu |N|; no twisting moment.
            N = kn * dN
            kt = params[b, P_KTC]
            ktw = 0.0
            twist = 0.0
            s = math.sqrt(sx * sx + sy * sy + sz * sz)
            smax = -mu * N / kt
            if s > smax:
                fric = kt * smax * (s - smax)  # mu |N| times the slip of this step
                sc = smax / s
                sx *= sc
                sy *= sc
                sz *= sc
            if moment == MOMENT_NONE:
                kb = 0.0
                tx = ty = tz = 0.0
            elif moment == MOMENT_CAPPED:
                tm = math.sqrt(tx * tx + ty * ty + tz * tz)
                tmax = -mu * N * params[b, P_RSTAR] / kb  # |M_T| <= mu |N| R*
                if tm > tmax:
                    fric += kb * tmax * (tm - tmax)
                    sc = tmax / tm
                    tx *= sc
                    ty *= sc
                    tz *= sc
        else:
            # Broken bond, open: no force, no moment; the history restarts at the next closure.
            N = 0.0
            kt = 0.0
            kb = 0.0
            ktw = 0.0
            sx = sy = sz = 0.0
            tx = ty = tz = 0.0
            twist = 0.0
    history[b, 0] = nx
    history[b, 1] = ny
    history[b, 2] = nz
    history[b, H_DIST] = dist
    history[b, H_SHEAR] = sx
    history[b, H_SHEAR + 1] = sy
    history[b, H_SHEAR + 2] = sz
    history[b, H_BEND] = tx
    history[b, H_BEND + 1] = ty
    history[b, H_BEND + 2] = tz
    history[b, H_TWIST] = twist
    fsx = kt * sx  # Eq 4 (tangential force on i)
    fsy = kt * sy
    fsz = kt * sz
    load[b, 0] = N * nx + fsx
    load[b, 1] = N * ny + fsy
    load[b, 2] = N * nz + fsz
    mn = ktw * twist  # Eq 5
    # n x T, the lever arms a_i = f |l|, a_j = (1 - f)|l|; bending moment Eq 6.
    cx = ny * fsz - nz * fsy
    cy = nz * fsx - nx * fsz
    cz = nx * fsy - ny * fsx
    ai = f * dist
    aj = g * dist
    load[b, L_TORQUE_I] = ai * cx + mn * nx + kb * tx
    load[b, L_TORQUE_I + 1] = ai * cy + mn * ny + kb * ty
    load[b, L_TORQUE_I + 2] = ai * cz + mn * nz + kb * tz
    load[b, L_TORQUE_J] = aj * cx - mn * nx - kb * tx
    load[b, L_TORQUE_J + 1] = aj * cy - mn * ny - kb * ty
    load[b, L_TORQUE_J + 2] = aj * cz - mn * nz - kb * tz
    T2 = fsx * fsx + fsy * fsy + fsz * fsz
    energy = 0.5 * (N * dN + kt * (sx * sx + sy * sy + sz * sz) + ktw * twist * twist
                    + kb * (tx * tx + ty * ty + tz * tz))
    return N, T2, energy, fric
