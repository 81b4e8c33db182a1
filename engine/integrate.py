"""Velocity-Verlet with rotations over the bonded packing: the fused, compiled step loop.

`run_steps` advances many steps in one compiled call. Each step, one stage function each
(`inline="always"`, so the stages compile into the one kernel and its prange loops):

1. `_strain_increments`, the quasi-static control (Eq 8): the axial strain increment of the step
   from the previous step's normalised kinetic energy (hold while it exceeds the tolerance), lateral
   strain increments (fixed, or a stress servo for lateral = free_3d / free_plane / shear);
2. `_drift`: first half kick, drift, affine displacement into the deformed cell, rotation
   increments (prange over fixed particle chunks);
3. `_bond_pass` (prange over fixed bond chunks): beam law (Eqs 3-6), Rankine check (Eq 7, flag
   only), Love stress (Eq 9), stored energy and max |N| R*, each summed per chunk;
4. `_apply_breaks`: flagged bonds become broken (each bond writes only its own row);
5. `_contact_pass` (serial, only once a bond broke or unbonded pairs can touch);
6. `_gather` through the CSR adjacency, local non-viscous damping, second half kick, kinetic
   energy (prange over particle chunks); `_end_of_step` then decides whether the call returns.

The stages live in this file because Numba's on-disk cache of `run_steps` is invalidated by this
file's changes only: a stage in another module could change under a stale cached kernel.

Every reduction is a per-chunk partial (fixed chunk sizes from `engine.config`) summed over chunks in
index order: results are bit-identical for any thread count. No prange iteration writes to memory
that another iteration writes.

Return codes of `run_steps`: DONE, REBUILD (the contact list must be rebuilt before the next step),
FIRST_BREAK (a bond broke while contacts were off), NONFINITE (bad bond in `obs[O_BAD]`),
RUNAWAY (kinetic energy above the runaway bound), MAX_STRAIN (the imposed strain reached its cap).
"""

from __future__ import annotations

import math
import types

import numba
import numpy as np

import engine._numba_env  # noqa: F401
from engine.bond_law import MOMENT_CAPPED, MOMENT_NONE, NORMAL_RADII_SUM, beam_bond, rotation_coefficients
from engine.cell import min_image_inv
from engine.config import BOND_CHUNK, ERROR_MODEL, FASTMATH, PARTICLE_CHUNK
from engine.state import H_DIST, P_BREAK, P_FRAC, P_KB, P_KN, P_KT, P_KTC, P_KTW, P_L0, P_RSTAR

DONE, REBUILD, FIRST_BREAK, NONFINITE, RUNAWAY, MAX_STRAIN = 0, 1, 2, 3, 4, 5

# ctrl (float64) slots
C_RATE, C_TOL, C_RATE_MIN, C_RATE_MAX, C_INC, C_DEC, C_DAMP, C_MU, C_LAT_GAIN, C_LAT_MOD = range(10)
C_PEAK, C_PEAK_STRAIN, C_RUNAWAY, C_E0, C_MAX_STRAIN, C_LAT_MAX, C_SKIN, C_HOLD = range(10, 18)
#: the broken-bond law's codes (`engine.bond_law.ContactLaw.kernel_codes`)
C_MOMENT, C_NORMAL_REF, C_BEND_RESET = range(18, 21)
N_CTRL = 21
# ictrl (int64) slots
I_AXIS, I_LATERAL, I_LOADING, I_STEP, I_ADAPT, I_NBROKEN, I_CONTACTS, I_HELD, I_PREDICT = range(9)
N_ICTRL = 9
# ictrl[I_LATERAL] codes (kept from the first checkpoints: 1 was "free", both other axes servoed).
# Each call expands the code into per-axis servo flags once, before the step loop.
LAT_FIXED, LAT_FREE_3D, LAT_SHEAR, LAT_FREE_PLANE = 0, 1, 2, 3
# acc (float64) energy ledger [J]
A_WCELL, A_WFORCE, A_STORED, A_KT, A_KR, A_FRIC, A_DAMP, A_BREAK, A_WPRED = range(9)
N_ACC = 9
# obs (float64) observables of the last step
O_KE_NORM, O_MAXNR, O_BAD, O_DISP, O_DEPS0, O_DEPS1, O_DEPS2 = range(7)
N_OBS = 8
# per-bond-chunk partial columns: stress 0..8, stored 9, fric 10, maxNR 11, nflag 12, bad 13, release 14
NB_PART = 15
# per-particle-chunk partial columns: kin trans 0, kin rot 1, damp 2, ext work 3, max disp^2 4,
# predictor work 5
NP_PART = 6


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _sgn(a):
    # branchless: velocity signs are random, a branch would be mispredicted half the time
    return (a > 0.0) * 1.0 - (a < 0.0) * 1.0


@numba.njit(cache=True, parallel=True, fastmath=FASTMATH, error_model=ERROR_MODEL)
def run_steps(nsteps, dt,
              x, v, w, m, inertia, radius, fixed, F, T, Fd, Td, Fext, Text, rot, drot, chi,
              pairs, params, history, load, broken, flag, bat,
              indptr, adj,
              cpairs, cparams, chistory, cload, fc, tc, cref, cref_eps,
              box0, eps, box, ctrl, ictrl, acc, stress, obs):
    """Advance up to `nsteps` steps of size dt [s]; all arrays are updated in place.

    Returns (code, steps done in this call). See the module docstring for the codes and
    `engine.simulation.Simulation` for the meaning of each array. Each stage of a step is an
    `inline="always"` function below: inlined before the parallel passes, so its prange loops are
    this kernel's own (and serial in `run_steps_serial`), at no call cost.
    """
    n = x.shape[0]
    nb = pairs.shape[0]
    nbc = (nb + BOND_CHUNK - 1) // BOND_CHUNK
    npc = (n + PARTICLE_CHUNK - 1) // PARTICLE_CHUNK
    bpart = np.zeros((max(nbc, 1), NB_PART))
    ppart = np.zeros((max(npc, 1), NP_PART))
    deps = np.zeros(3)
    scale = np.ones(3)
    nbox = np.empty(3)
    vir_old = np.empty(3)
    sig = np.zeros(9)
    axis = ictrl[I_AXIS]
    mu = ctrl[C_MU]
    moment = int(ctrl[C_MOMENT])
    normal_ref = int(ctrl[C_NORMAL_REF])
    bend_reset = int(ctrl[C_BEND_RESET])
    alpha = ctrl[C_DAMP]
    h = 0.5 * dt
    q = 0.25 * dt
    rmax = radius.max() if n > 0 else 0.0
    # half-kick factors dt/(2m), dt/(2I): once per call, not two divisions per particle per kick
    kick_v = np.empty(n)
    kick_w = np.empty(n)
    # the predictor's move of each particle in this step (engine.predictor)
    dq = np.zeros((n, 6))
    for p in range(n):
        kick_v[p] = h / m[p]
        kick_w[p] = h / inertia[p]
    lat_mode = ictrl[I_LATERAL]
    servo = _servo_axes(lat_mode, axis)
    for s in range(nsteps):
        # 1. control: strain increments of this step (Eq 8 criterion from the previous step)
        _strain_increments(deps, eps, stress, ctrl, ictrl, obs, servo, axis, lat_mode)
        for a in range(3):
            scale[a] = (1.0 + eps[a] + deps[a]) / (1.0 + eps[a])
            nbox[a] = box0[a] * (1.0 + eps[a] + deps[a])
            vir_old[a] = stress[4 * a] * box[0] * box[1] * box[2]
        obs[O_DEPS0] = deps[0]
        obs[O_DEPS1] = deps[1]
        obs[O_DEPS2] = deps[2]
        contacts = ictrl[I_CONTACTS]
        predict = ictrl[I_PREDICT] != 0 and (deps[0] != 0.0 or deps[1] != 0.0 or deps[2] != 0.0)
        # 2. first half kick, drift, affine move, rotation increments
        _drift(npc, n, dt, x, v, w, fixed, F, T, Fd, Td, Fext, Text, rot, drot, chi, kick_v, kick_w, dq, deps,
               scale, nbox, predict, contacts, cref, ppart)
        tot = _sum_particle_partials(ppart, npc)
        acc[A_DAMP] -= q * tot[2]
        acc[A_WFORCE] += q * tot[3]
        acc[A_WPRED] += 0.5 * tot[5]
        obs[O_DISP] = math.sqrt(tot[4])
        for a in range(3):
            box[a] = nbox[a]
            eps[a] += deps[a]
        # 3. bond pass: forces, moments, Rankine flag, chunk partials
        _bond_pass(nbc, nb, x, drot, pairs, params, history, load, broken, flag, nbox, mu, moment, normal_ref,
                   bpart)
        est, efr, mnr, nfl, bad = _sum_bond_partials(bpart, nbc, sig)
        if bad >= 0:
            obs[O_BAD] = bad
            ictrl[I_STEP] += 1
            return NONFINITE, s + 1
        # 4. apply the flagged breaks (second pass; each bond writes its own row)
        rel = 0.0
        if nfl > 0:
            rel = _apply_breaks(nbc, nb, params, history, broken, flag, bat, eps[axis], mu, moment, normal_ref,
                                bend_reset, bpart)
            ictrl[I_NBROKEN] += nfl
        acc[A_BREAK] += rel
        # 5. contacts between never-bonded particles (serial, fixed order)
        if contacts != 0:
            est, efr, mnr = _contact_pass(x, drot, cpairs, cparams, chistory, cload, fc, tc, nbox, mu, moment,
                                          normal_ref, sig, est, efr, mnr)
        acc[A_STORED] = est
        acc[A_FRIC] += efr
        # external work of the cell (trapezoid of the virial before and after the affine move)
        wc = 0.0
        for a in range(3):
            if deps[a] != 0.0:
                wc += 0.5 * (vir_old[a] + sig[4 * a]) * deps[a] / (1.0 + eps[a] - deps[a])
        acc[A_WCELL] += wc
        vol = nbox[0] * nbox[1] * nbox[2]
        for k in range(9):
            stress[k] = sig[k] / vol
        # 6. gather, damping, second half kick, kinetic energy
        _gather(npc, n, v, w, m, inertia, fixed, F, T, Fd, Td, Fext, Text, load, indptr, adj, fc, tc, dq, alpha,
                kick_v, kick_w, predict, contacts, ppart)
        tot = _sum_particle_partials(ppart, npc)
        acc[A_WPRED] += 0.5 * tot[5]
        acc[A_KT] = 0.5 * tot[0]
        acc[A_KR] = 0.5 * tot[1]
        acc[A_DAMP] -= q * tot[2]
        acc[A_WFORCE] += q * tot[3]
        ke = acc[A_KT] + acc[A_KR]
        # Eq 8: normalised kinetic energy E_kin/(n max |N| R*)
        obs[O_MAXNR] = mnr
        obs[O_KE_NORM] = ke / (n * mnr) if mnr > 0.0 else 0.0
        ictrl[I_STEP] += 1
        code = _end_of_step(ke, nfl, contacts, axis, rmax, eps, cref_eps, ctrl, ictrl, acc, stress, obs)
        if code != DONE:
            return code, s + 1
    return DONE, nsteps


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _servo_axes(lat_mode, axis):
    """Per-axis lateral servo flags: every axis but the loaded one (free_3d, shear), or only the
    in-plane lateral one (free_plane: y for x loading, x for y loading; z keeps eps_zz exactly)."""
    servo = np.zeros(3, np.int64)
    for a in range(3):
        if lat_mode != LAT_FIXED and a != axis and (lat_mode != LAT_FREE_PLANE or a + axis == 1):
            servo[a] = 1
    return servo


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _strain_increments(deps, eps, stress, ctrl, ictrl, obs, servo, axis, lat_mode):
    """Stage 1, the quasi-static control (Eq 8): this step's strain increments into deps."""
    deps[:] = 0.0
    if ictrl[I_LOADING] == 0:
        return
    ke = obs[O_KE_NORM]
    if ke > ctrl[C_TOL]:
        ictrl[I_HELD] += 1  # hold the loading while a burst decays
        # the increment is cut once per hold, on entering it (the previous step loaded): a cut per
        # held step would leave the loading at STRAIN_STEP_MIN after every hold and crawl back at
        # RATE_INCREASE per step (81 % of the steps of a 20,000-particle alumina run were at the
        # minimum increment)
        if ictrl[I_ADAPT] != 0 and obs[O_DEPS0 + axis] > 0.0:
            ctrl[C_RATE] = max(ctrl[C_RATE] * ctrl[C_DEC], ctrl[C_RATE_MIN])
    else:
        step = ctrl[C_RATE]
        room = ctrl[C_MAX_STRAIN] - eps[axis]
        if step > room:
            step = room
        if step < 0.0:
            step = 0.0
        deps[axis] = step
        if ictrl[I_ADAPT] != 0 and ke < 0.1 * ctrl[C_TOL]:
            ctrl[C_RATE] = min(ctrl[C_RATE] * ctrl[C_INC], ctrl[C_RATE_MAX])
    if lat_mode == LAT_FIXED:
        return
    lm = ctrl[C_LAT_MAX]
    partner = (axis + 1) % 3
    for a in range(3):
        if servo[a] != 0:
            # feed-forward: follow the lateral/axial strain ratio reached so far (the Poisson
            # contraction), so that the servo only corrects the residual stress
            ff = 0.0
            if eps[axis] > 0.0:
                ff = eps[a] / eps[axis] * deps[axis]
            # target lateral stress: 0 (free), or -Sigma_axial on the partner axis (pure shear:
            # Sigma = diag(tau, -tau, 0) is an xy shear tau on the 45-degree planes)
            target = 0.0
            if lat_mode == LAT_SHEAR and a == partner:
                target = -stress[4 * axis]
            d = ff - ctrl[C_LAT_GAIN] * (stress[4 * a] - target) / ctrl[C_LAT_MOD]
            if d > lm:
                d = lm
            if d < -lm:
                d = -lm
            deps[a] = d


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _drift(npc, n, dt, x, v, w, fixed, F, T, Fd, Td, Fext, Text, rot, drot, chi, kick_v, kick_w, dq, deps, scale,
           nbox, predict, contacts, cref, ppart):
    """Stage 2: first half kick, drift, the predictor's move, the affine move into the new cell and
    the rotation increments (prange over particle chunks); damping, external and predictor work and
    the largest displacement since the contact list was built, per chunk into ppart."""
    sx_ = scale[0]
    sy_ = scale[1]
    sz_ = scale[2]
    bx = nbox[0]
    by = nbox[1]
    bz = nbox[2]
    ibx = 1.0 / bx
    iby = 1.0 / by
    ibz = 1.0 / bz
    for c in numba.prange(npc):
        dmp = 0.0
        wex = 0.0
        dmax = 0.0
        wpr = 0.0
        for p in range(c * PARTICLE_CHUNK, min(n, (c + 1) * PARTICLE_CHUNK)):
            if fixed[p] != 0:
                drot[p, 0] = 0.0
                drot[p, 1] = 0.0
                drot[p, 2] = 0.0
                drot[p, 3] = 1.0
                drot[p, 4] = 0.5
                xn0 = x[p, 0] * sx_
                xn1 = x[p, 1] * sy_
                xn2 = x[p, 2] * sz_
            else:
                dmp, wex = _half_kick(p, v, w, F, T, Fd, Td, Fext, Text, kick_v[p], kick_w[p], dmp, wex)
                xn0 = x[p, 0] + v[p, 0] * dt
                xn1 = x[p, 1] + v[p, 1] * dt
                xn2 = x[p, 2] + v[p, 2] * dt
                px = w[p, 0] * dt
                py = w[p, 1] * dt
                pz = w[p, 2] * dt
                if predict:
                    # the quasi-static predictor: the linear fluctuation of this step's strain
                    # increment (chi per unit strain), moved kinematically, velocities untouched; its
                    # work is booked with the internal forces before and after the move (the move is
                    # kept in dq for the second half, in the gather pass)
                    for k in range(6):
                        dq[p, k] = chi[0, p, k] * deps[0] + chi[1, p, k] * deps[1] + chi[2, p, k] * deps[2]
                    for k in range(3):
                        wpr -= (F[p, k] - Fd[p, k] - Fext[p, k]) * dq[p, k]
                    for k in range(3):
                        wpr -= (T[p, k] - Td[p, k] - Text[p, k]) * dq[p, 3 + k]
                    xn0 += dq[p, 0]
                    xn1 += dq[p, 1]
                    xn2 += dq[p, 2]
                    px += dq[p, 3]
                    py += dq[p, 4]
                    pz += dq[p, 5]
                xn0 *= sx_
                xn1 *= sy_
                xn2 *= sz_
                c1, c2 = rotation_coefficients(px, py, pz)
                drot[p, 0] = px
                drot[p, 1] = py
                drot[p, 2] = pz
                drot[p, 3] = c1
                drot[p, 4] = c2
                rot[p, 0] += px
                rot[p, 1] += py
                rot[p, 2] += pz
            xn0 -= bx * math.floor(xn0 * ibx)
            xn1 -= by * math.floor(xn1 * iby)
            xn2 -= bz * math.floor(xn2 * ibz)
            if xn0 >= bx:
                xn0 -= bx
            if xn1 >= by:
                xn1 -= by
            if xn2 >= bz:
                xn2 -= bz
            x[p, 0] = xn0
            x[p, 1] = xn1
            x[p, 2] = xn2
            if contacts != 0:
                d0 = xn0 * ibx - cref[p, 0]
                d1 = xn1 * iby - cref[p, 1]
                d2 = xn2 * ibz - cref[p, 2]
                d0 = (d0 - math.floor(d0 + 0.5)) * bx
                d1 = (d1 - math.floor(d1 + 0.5)) * by
                d2 = (d2 - math.floor(d2 + 0.5)) * bz
                dd = d0 * d0 + d1 * d1 + d2 * d2
                if dd > dmax:
                    dmax = dd
        ppart[c, 2] = dmp
        ppart[c, 3] = wex
        ppart[c, 4] = dmax
        ppart[c, 5] = wpr


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _half_kick(p, v, w, F, T, Fd, Td, Fext, Text, im, ii, dmp, wex):
    """Half a velocity-Verlet kick of particle p (im = dt/(2m), ii = dt/(2I)); returns the damping
    and external work sums dmp, wex with this particle's terms added (in the order of the axes)."""
    for a in range(3):
        va = v[p, a]
        vb = va + im * F[p, a]
        v[p, a] = vb
        dmp += Fd[p, a] * (va + vb)
        wex += Fext[p, a] * (va + vb)
        wa = w[p, a]
        wb = wa + ii * T[p, a]
        w[p, a] = wb
        dmp += Td[p, a] * (wa + wb)
        wex += Text[p, a] * (wa + wb)
    return dmp, wex


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _sum_particle_partials(ppart, npc):
    """The particle passes' chunk partials summed in chunk order (NP_PART columns; column 4, the
    largest displacement², by max). Each pass reads the columns it wrote: 2-5 after `_drift`, 0-3
    and 5 after `_gather`."""
    out = np.zeros(NP_PART)
    for c in range(npc):
        for k in range(NP_PART):
            if k == 4:
                out[k] = max(out[k], ppart[c, k])
            else:
                out[k] += ppart[c, k]
    return out


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _bond_pass(nbc, nb, x, drot, pairs, params, history, load, broken, flag, nbox, mu, moment, normal_ref, bpart):
    """Stage 3 (prange over bond chunks): the bond law (Eqs 3-6, `beam_bond`), the Rankine flag
    (Eq 7), the Love stress sum (Eq 9), stored and friction energy, max |N| R*, the flag count and
    the first non-finite bond, per chunk into bpart."""
    bx = nbox[0]
    by = nbox[1]
    bz = nbox[2]
    ibx = 1.0 / bx
    iby = 1.0 / by
    ibz = 1.0 / bz
    for c in numba.prange(nbc):
        s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = 0.0
        est = 0.0
        efr = 0.0
        mnr = 0.0
        nfl = 0
        bad = -1
        for b in range(c * BOND_CHUNK, min(nb, (c + 1) * BOND_CHUNK)):
            i = pairs[b, 0]
            j = pairs[b, 1]
            lx, ly, lz = min_image_inv(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2], bx, by, bz,
                                       ibx, iby, ibz)
            N, T2, e, fr = beam_bond(b, lx, ly, lz, drot, i, j, params, history, load, broken[b], mu, moment,
                                     normal_ref)
            f0 = load[b, 0]
            f1 = load[b, 1]
            f2 = load[b, 2]
            # Eq 9: Sigma_ij V = sum F_i l_j (F: force on i, l = x_j - x_i)
            s0 += f0 * lx
            s1 += f0 * ly
            s2 += f0 * lz
            s3 += f1 * lx
            s4 += f1 * ly
            s5 += f1 * lz
            s6 += f2 * lx
            s7 += f2 * ly
            s8 += f2 * lz
            est += e
            efr += fr
            nr = abs(N) * params[b, P_RSTAR]
            if nr > mnr:
                mnr = nr
            if broken[b] == 0:
                # Eq 7 in force units, (N + sqrt(N^2 + 4 T^2))/2 >= B = sigma_Rc 4 pi R*^2, is
                # equivalent to T^2 >= B (B - N) (no square root)
                bf = params[b, P_BREAK]
                if T2 >= bf * (bf - N):
                    flag[b] = 1
                    nfl += 1
        if not math.isfinite(est + s0 + s4 + s8 + s1 + s2 + s3 + s5 + s6 + s7):
            # a non-finite force or energy in this chunk: find the first offending bond
            for b in range(c * BOND_CHUNK, min(nb, (c + 1) * BOND_CHUNK)):
                chk = 0.0
                for k in range(9):
                    chk += load[b, k]
                if not math.isfinite(chk):
                    bad = b
                    break
            if bad < 0:
                bad = c * BOND_CHUNK
        bpart[c, 0] = s0
        bpart[c, 1] = s1
        bpart[c, 2] = s2
        bpart[c, 3] = s3
        bpart[c, 4] = s4
        bpart[c, 5] = s5
        bpart[c, 6] = s6
        bpart[c, 7] = s7
        bpart[c, 8] = s8
        bpart[c, 9] = est
        bpart[c, 10] = efr
        bpart[c, 11] = mnr
        bpart[c, 12] = nfl
        bpart[c, 13] = bad


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _sum_bond_partials(bpart, nbc, sig):
    """Stage 3's chunk partials in chunk order: the stress sum into sig; (stored, friction, max |N| R*,
    flagged bonds, first non-finite bond or -1)."""
    sig[:] = 0.0
    est = 0.0
    efr = 0.0
    mnr = 0.0
    nfl = 0
    bad = -1
    for c in range(nbc):
        for k in range(9):
            sig[k] += bpart[c, k]
        est += bpart[c, 9]
        efr += bpart[c, 10]
        mnr = max(mnr, bpart[c, 11])
        nfl += int(bpart[c, 12])
        if bad < 0 and bpart[c, 13] >= 0:
            bad = int(bpart[c, 13])
    return est, efr, mnr, nfl, bad


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _apply_breaks(nbc, nb, params, history, broken, flag, bat, ea, mu, moment, normal_ref, bend_reset, bpart):
    """Stage 4 (prange over the chunks holding a flag): flagged bonds become broken at axial strain
    ea; returns the energy released [J] (`_release`), summed in chunk order."""
    for c in numba.prange(nbc):
        r_ = 0.0
        if bpart[c, 12] > 0:
            for b in range(c * BOND_CHUNK, min(nb, (c + 1) * BOND_CHUNK)):
                if flag[b] != 0:
                    flag[b] = 0
                    broken[b] = 1
                    bat[b] = ea
                    r_ += _release(b, params, history, mu, moment, normal_ref, bend_reset)
        bpart[c, 14] = r_
    rel = 0.0
    for c in range(nbc):
        if bpart[c, 12] > 0:
            rel += bpart[c, 14]
    return rel


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _contact_pass(x, drot, cpairs, cparams, chistory, cload, fc, tc, nbox, mu, moment, normal_ref, sig, est, efr,
                  mnr):
    """Stage 5 (serial, fixed order): contacts between never-bonded particles, with the broken-bond
    law; their forces into fc, tc, their stress into sig; (stored, friction, max |N| R*) updated."""
    bx = nbox[0]
    by = nbox[1]
    bz = nbox[2]
    ibx = 1.0 / bx
    iby = 1.0 / by
    ibz = 1.0 / bz
    for k in range(cpairs.shape[0]):
        i = cpairs[k, 0]
        j = cpairs[k, 1]
        lx, ly, lz = min_image_inv(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1], x[j, 2] - x[i, 2], bx, by, bz,
                                   ibx, iby, ibz)
        N, T2, e, fr = beam_bond(k, lx, ly, lz, drot, i, j, cparams, chistory, cload, 1, mu, moment, normal_ref)
        if N != 0.0:
            for a in range(3):
                fc[i, a] += cload[k, a]
                fc[j, a] -= cload[k, a]
                tc[i, a] += cload[k, 3 + a]
                tc[j, a] += cload[k, 6 + a]
            sig[0] += cload[k, 0] * lx
            sig[1] += cload[k, 0] * ly
            sig[2] += cload[k, 0] * lz
            sig[3] += cload[k, 1] * lx
            sig[4] += cload[k, 1] * ly
            sig[5] += cload[k, 1] * lz
            sig[6] += cload[k, 2] * lx
            sig[7] += cload[k, 2] * ly
            sig[8] += cload[k, 2] * lz
            est += e
            efr += fr
            nr = abs(N) * cparams[k, P_RSTAR]
            if nr > mnr:
                mnr = nr
    return est, efr, mnr


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _gather(npc, n, v, w, m, inertia, fixed, F, T, Fd, Td, Fext, Text, load, indptr, adj, fc, tc, dq, alpha,
            kick_v, kick_w, predict, contacts, ppart):
    """Stage 6 (prange over particle chunks): bond and contact forces gathered through the CSR
    adjacency, local non-viscous damping, the second half kick; kinetic energy, damping, external
    and predictor work per chunk into ppart."""
    for c in numba.prange(npc):
        kt_ = 0.0
        kr_ = 0.0
        dmp = 0.0
        wex = 0.0
        wpr = 0.0
        for p in range(c * PARTICLE_CHUNK, min(n, (c + 1) * PARTICLE_CHUNK)):
            f0 = Fext[p, 0]
            f1 = Fext[p, 1]
            f2 = Fext[p, 2]
            t0 = Text[p, 0]
            t1 = Text[p, 1]
            t2 = Text[p, 2]
            for e in range(indptr[p], indptr[p + 1]):
                code = adj[e]
                b = code >> 1
                if code & 1 == 0:
                    f0 += load[b, 0]
                    f1 += load[b, 1]
                    f2 += load[b, 2]
                    t0 += load[b, 3]
                    t1 += load[b, 4]
                    t2 += load[b, 5]
                else:
                    f0 -= load[b, 0]
                    f1 -= load[b, 1]
                    f2 -= load[b, 2]
                    t0 += load[b, 6]
                    t1 += load[b, 7]
                    t2 += load[b, 8]
            if contacts != 0:
                f0 += fc[p, 0]
                f1 += fc[p, 1]
                f2 += fc[p, 2]
                t0 += tc[p, 0]
                t1 += tc[p, 1]
                t2 += tc[p, 2]
                fc[p, 0] = 0.0
                fc[p, 1] = 0.0
                fc[p, 2] = 0.0
                tc[p, 0] = 0.0
                tc[p, 1] = 0.0
                tc[p, 2] = 0.0
            if fixed[p] != 0:
                F[p, 0] = f0
                F[p, 1] = f1
                F[p, 2] = f2
                T[p, 0] = t0
                T[p, 1] = t1
                T[p, 2] = t2
                for a in range(3):
                    Fd[p, a] = 0.0
                    Td[p, a] = 0.0
                    v[p, a] = 0.0
                    w[p, a] = 0.0
                continue
            if predict:
                # the predictor's work, second half: internal forces after the move
                wpr -= ((f0 - Fext[p, 0]) * dq[p, 0] + (f1 - Fext[p, 1]) * dq[p, 1] + (f2 - Fext[p, 2]) * dq[p, 2]
                        + (t0 - Text[p, 0]) * dq[p, 3] + (t1 - Text[p, 1]) * dq[p, 4]
                        + (t2 - Text[p, 2]) * dq[p, 5])
            # local non-viscous damping: -alpha |F| sign(v) per component
            d0 = -alpha * abs(f0) * _sgn(v[p, 0])
            d1 = -alpha * abs(f1) * _sgn(v[p, 1])
            d2 = -alpha * abs(f2) * _sgn(v[p, 2])
            e0 = -alpha * abs(t0) * _sgn(w[p, 0])
            e1 = -alpha * abs(t1) * _sgn(w[p, 1])
            e2 = -alpha * abs(t2) * _sgn(w[p, 2])
            Fd[p, 0] = d0
            Fd[p, 1] = d1
            Fd[p, 2] = d2
            Td[p, 0] = e0
            Td[p, 1] = e1
            Td[p, 2] = e2
            F[p, 0] = f0 + d0
            F[p, 1] = f1 + d1
            F[p, 2] = f2 + d2
            T[p, 0] = t0 + e0
            T[p, 1] = t1 + e1
            T[p, 2] = t2 + e2
            dmp, wex = _half_kick(p, v, w, F, T, Fd, Td, Fext, Text, kick_v[p], kick_w[p], dmp, wex)
            for a in range(3):
                kt_ += m[p] * v[p, a] * v[p, a]
                kr_ += inertia[p] * w[p, a] * w[p, a]
        ppart[c, 0] = kt_
        ppart[c, 1] = kr_
        ppart[c, 2] = dmp
        ppart[c, 3] = wex
        ppart[c, 5] = wpr


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _end_of_step(ke, nfl, contacts, axis, rmax, eps, cref_eps, ctrl, ictrl, acc, stress, obs):
    """After a step: track the axial stress peak (the finishing rule), then the return code that
    ends the call (RUNAWAY, FIRST_BREAK, REBUILD, MAX_STRAIN) or DONE to go on."""
    sa = stress[4 * axis]
    if sa > ctrl[C_PEAK]:
        ctrl[C_PEAK] = sa
        ctrl[C_PEAK_STRAIN] = eps[axis]
    bound = ctrl[C_RUNAWAY] * (abs(ctrl[C_E0]) + abs(acc[A_WCELL]) + abs(acc[A_WFORCE]) + acc[A_STORED]) + 1e-300
    if not math.isfinite(ke) or ke > bound:
        # the bond with the largest force magnitude is reported as the offender
        obs[O_BAD] = -1.0
        return RUNAWAY
    if nfl > 0 and ictrl[I_CONTACTS] == 0:
        return FIRST_BREAK
    if contacts != 0:
        strain_move = 0.0
        for a in range(3):
            strain_move = max(strain_move, abs(eps[a] - cref_eps[a]))
        # a pair's gap closes by at most 2 max|u| + |d eps| (2 R_max + skin)
        if 2.0 * obs[O_DISP] + strain_move * (2.0 * rmax + ctrl[C_SKIN]) > 0.9 * ctrl[C_SKIN]:
            return REBUILD
    if ictrl[I_LOADING] != 0 and eps[axis] >= ctrl[C_MAX_STRAIN]:
        return MAX_STRAIN
    return DONE


def _serial_clone(f, name):
    """A copy of a kernel's Python function under another name, compiled without threads: small
    systems (chains, two-particle tests) skip the thread launches of prange. Same code, same
    chunked reductions, hence the same results as the parallel kernel."""
    code = f.__code__.replace(co_name=name, co_qualname=name)
    g = types.FunctionType(code, f.__globals__, name, f.__defaults__, f.__closure__)
    g.__qualname__ = name
    g.__module__ = f.__module__
    g.__doc__ = f.__doc__
    return g


run_steps_serial = numba.njit(cache=True, parallel=False, fastmath=FASTMATH, error_model=ERROR_MODEL)(
    _serial_clone(run_steps.py_func, "run_steps_serial"))


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL)
def _release(b, params, history, mu, moment, normal_ref, bend_reset):
    """Energy released [J] when bond b breaks: its intact stored energy minus what the broken law
    (`engine.bond_law.ContactLaw`: moment, normal_ref, bend_reset codes) keeps (compressive normal
    part, Coulomb-capped tangential spring, bending); the history is brought to the broken state
    accordingly. Negative where the broken law stores more (compression from R1 + R2 on a bond
    bonded overlapping, a stiffer tangential spring)."""
    kn = params[b, P_KN]
    kt = params[b, P_KT]
    kb = params[b, P_KB]
    dist = history[b, H_DIST]
    dN = dist - params[b, P_L0]
    s2 = history[b, 3] ** 2 + history[b, 4] ** 2 + history[b, 5] ** 2
    t2 = history[b, 6] ** 2 + history[b, 7] ** 2 + history[b, 8] ** 2
    before = 0.5 * (kn * dN * dN + kt * s2 + params[b, P_KTW] * history[b, 9] ** 2 + kb * t2)
    history[b, 9] = 0.0
    if normal_ref == NORMAL_RADII_SUM:
        f = params[b, P_FRAC]
        dN = dist - params[b, P_RSTAR] / (f * (1.0 - f))  # from R1 + R2
    if dN >= 0.0:
        for k in range(3, 9):
            history[b, k] = 0.0
        return before
    kt = params[b, P_KTC]
    s2 = _cap_history(history, b, 3, s2, -mu * kn * dN / kt)  # Coulomb: |k_t s| <= mu |N|
    if bend_reset != 0 or moment == MOMENT_NONE:
        t2 = _cap_history(history, b, 6, t2, 0.0)
    elif moment == MOMENT_CAPPED:
        t2 = _cap_history(history, b, 6, t2, -mu * kn * dN * params[b, P_RSTAR] / kb)  # |M_T| <= mu |N| R*
    return before - 0.5 * (kn * dN * dN + kt * s2 + kb * t2)


@numba.njit(cache=True, fastmath=FASTMATH, error_model=ERROR_MODEL, inline="always")
def _cap_history(history, b, k0, v2, vmax):
    """Scale the 3-vector history[b, k0:k0 + 3] (squared norm v2) to norm vmax at most; its new v2."""
    if v2 <= vmax * vmax:
        return v2
    sc = vmax / math.sqrt(v2) if v2 > 0.0 else 0.0
    for k in range(k0, k0 + 3):
        history[b, k] *= sc
    return vmax * vmax


def stability_bound(pairs: np.ndarray, params: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
                    fixed: np.ndarray | None = None) -> float:
    """Upper bound of omega_max^2 [1/s^2] of the bonded packing, translations and rotations included.

    For each bond the mass-normalised 12x12 stiffness splits into a normal 2x2, a twist 2x2 and
    two identical shear-bending 4x4 blocks (rank 2); lambda_b is the largest eigenvalue of these.
    Since x^T K_b x <= lambda_b (|x_i|_M^2 + |x_j|_M^2), omega_max^2 <= max_p sum_{b at p} lambda_b.
    The bound is exact for one bond and for a uniform chain's normal modes.
    """
    i, j = pairs[:, 0], pairs[:, 1]
    mi, mj, Ii, Ij = mass[i], mass[j], inertia[i], inertia[j]
    if fixed is not None:
        # a clamped particle has infinite mass for the bound's purpose
        mi = np.where(fixed[i] != 0, np.inf, mi)
        mj = np.where(fixed[j] != 0, np.inf, mj)
        Ii = np.where(fixed[i] != 0, np.inf, Ii)
        Ij = np.where(fixed[j] != 0, np.inf, Ij)
    # a broken bond in contact may be stiffer tangentially than intact (ContactLaw 'mindlin')
    kn, kt, ktw, kb = params[:, P_KN], np.maximum(params[:, P_KT], params[:, P_KTC]), params[:, P_KTW], params[:, P_KB]
    L = params[:, P_L0]
    f = params[:, 0]
    ai, aj = f * L, (1 - f) * L
    lam_n = kn * (1 / mi + 1 / mj)
    lam_tw = ktw * (1 / Ii + 1 / Ij)
    # shear-bending: q = (u_i, th_i, u_j, th_j), c = (-1, -a_i, 1, -a_j), b = (0, -1, 0, 1)
    dm = np.stack([1 / np.sqrt(mi), 1 / np.sqrt(Ii), 1 / np.sqrt(mj), 1 / np.sqrt(Ij)], axis=1)
    c = np.stack([-np.ones_like(ai), -ai, np.ones_like(ai), -aj], axis=1) * dm
    bb = np.stack([np.zeros_like(ai), -np.ones_like(ai), np.zeros_like(ai), np.ones_like(ai)], axis=1) * dm
    g11 = kt * np.sum(c * c, axis=1)
    g22 = kb * np.sum(bb * bb, axis=1)
    g12 = np.sqrt(kt * kb) * np.sum(c * bb, axis=1)
    lam_sb = 0.5 * (g11 + g22) + np.sqrt(0.25 * (g11 - g22) ** 2 + g12 * g12)
    lam = np.maximum(np.maximum(lam_n, lam_tw), lam_sb)
    n = len(mass)
    tot = np.bincount(i, weights=lam, minlength=n) + np.bincount(j, weights=lam, minlength=n)
    return float(tot.max()) if len(tot) else 0.0
