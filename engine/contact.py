"""New contacts between particles that were never bonded (after breakage).

A contact obeys the broken-bond law of Sec. 2.2 with rest length R_i + R_j: compression only with
the normal stiffness of a bond between the two phases (Eq 2, Eq 3), tangential force incremental
(Mindlin sticking) capped by Coulomb mu |N|, bending moment M_T only. It reuses `beam_bond` with
broken = 1. The contact list is kept in a `BondState` whose rows are candidate pairs; the history of
a pair that stays a candidate across a rebuild is carried over.
"""

from __future__ import annotations

import numpy as np

from engine.bond_law import series, stiffnesses
from engine.cell import branch_vectors
from engine.neighbors import contact_candidates, pair_keys
from engine.state import (
    H_BEND,
    H_DIST,
    H_NORMAL,
    H_SHEAR,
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
)


def empty_contacts() -> BondState:
    """A contact list with no rows."""
    return make_contacts(np.zeros((0, 2), np.int64), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int8),
                         np.zeros(3), np.ones(2), np.ones(2))


def make_contacts(pairs: np.ndarray, position: np.ndarray, radius: np.ndarray, phase: np.ndarray,
                  box: np.ndarray, sigma_n_phase: np.ndarray, sigma_t_phase: np.ndarray,
                  tangential_ratio: np.ndarray | None = None) -> BondState:
    """Contact rows for `pairs` (m, 2): stiffness from the phases' sigma values [Pa] (Eq 2);
    `tangential_ratio` (3,) k_t/k_n per pair phase (tablet, interface, mixed) of
    `ContactLaw.tangential_ratio_phase`, None for the bond's k_t."""
    m = len(pairs)
    ri, rj = radius[pairs[:, 0]], radius[pairs[:, 1]]
    pi, pj = phase[pairs[:, 0]].astype(int), phase[pairs[:, 1]].astype(int)
    sn = series(sigma_n_phase[pi], sigma_n_phase[pj])
    st = series(sigma_t_phase[pi], sigma_t_phase[pj])
    rs = ri * rj / (ri + rj) if m else np.zeros(0)
    kn, kt, _ktw, kb = stiffnesses(sn, st, rs)
    params = np.zeros((m, N_PARAMS))
    params[:, P_FRAC] = ri / (ri + rj) if m else 0.0
    params[:, P_L0] = ri + rj
    params[:, P_RSTAR] = rs
    params[:, P_KN] = kn
    params[:, P_KT] = kt
    params[:, P_KTW] = 0.0
    params[:, P_KB] = kb
    params[:, P_BREAK] = np.inf
    pair_phase = np.where(pi == pj, pi, 2)
    params[:, P_KTC] = kt if tangential_ratio is None else tangential_ratio[pair_phase] * kn
    history = np.zeros((m, N_HISTORY))
    if m:
        l = branch_vectors(position, pairs, box)
        d = np.linalg.norm(l, axis=1)
        history[:, H_NORMAL:H_NORMAL + 3] = l / d[:, None]
        history[:, H_DIST] = d
    return BondState(
        pairs=np.ascontiguousarray(pairs, dtype=np.int64), phase=pair_phase.astype(np.int8),
        sigma_n=sn, sigma_t=st, strength=np.full(m, np.inf), params=params, history=history,
        load=np.zeros((m, 9)), broken=np.ones(m, np.int8), flag=np.zeros(m, np.int8),
        broken_at_strain=np.full(m, np.nan),
    )


def rebuild_contacts(old: BondState, position: np.ndarray, radius: np.ndarray, phase: np.ndarray,
                     box: np.ndarray, skin: float, bonded_keys: np.ndarray, sigma_n_phase: np.ndarray,
                     sigma_t_phase: np.ndarray, tangential_ratio: np.ndarray | None = None) -> BondState:
    """New candidate list; pairs already in `old` keep their tangential and bending history."""
    n = len(position)
    pairs = contact_candidates(position, radius, box, skin, bonded_keys)
    new = make_contacts(pairs, position, radius, phase, box, sigma_n_phase, sigma_t_phase, tangential_ratio)
    if len(old.pairs) and len(pairs):
        ko = old.pairs[:, 0] * np.int64(n) + old.pairs[:, 1]
        kn_ = pairs[:, 0] * np.int64(n) + pairs[:, 1]
        k = np.searchsorted(ko, kn_)
        k = np.minimum(k, len(ko) - 1)
        hit = ko[k] == kn_
        new.history[hit, H_SHEAR:H_SHEAR + 3] = old.history[k[hit], H_SHEAR:H_SHEAR + 3]
        new.history[hit, H_BEND:H_BEND + 3] = old.history[k[hit], H_BEND:H_BEND + 3]
        new.history[hit, H_NORMAL:H_NORMAL + 3] = old.history[k[hit], H_NORMAL:H_NORMAL + 3]
        new.history[hit, H_DIST] = old.history[k[hit], H_DIST]
    return new


__all__ = ["empty_contacts", "make_contacts", "rebuild_contacts", "pair_keys"]
