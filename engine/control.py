"""Quasi-static control (Sec. 2.3, Eq 8) and the mixed strain/stress control of the cell.

The compiled step loop (`engine.integrate.run_steps`) applies the rules each step:

- normalised kinetic energy E~ = E_kin/(n max |N| R*) (Eq 8) of the previous step;
- E~ > tol: the loading is held (no strain increment this step) until E~ falls below tol: a
  fracture burst decays before loading on; on entering a hold the strain increment per step is
  reduced once by RATE_DECREASE (down to STRAIN_STEP_MIN), so that loading resumes a little slower
  than it was when E~ crossed the tolerance;
- E~ < tol/10: the increment grows by RATE_INCREASE, up to STRAIN_STEP_MAX;
- lateral = "fixed": the lateral strains stay 0 (plane strain for the RVE);
- lateral = "free_3d" (alias "free", the name of the first checkpoints): both axes other than the
  loaded one are servoed to zero stress; each lateral strain follows d eps_a = (eps_a/eps_axial)
  d eps_axial - g Sigma_aa / C_aa: a feed-forward on the lateral/axial strain ratio reached so far
  (the Poisson contraction, so that a steady loading leaves no lag) plus a proportional servo with
  C_aa the affine (Voigt) estimate of the lateral modulus (the mean over the servoed axes), an upper
  bound of the true one (so the servo under-corrects and is stable), until Sigma_aa = 0;
- lateral = "free_plane": the same servo on the in-plane lateral axis only (y under x loading, x
  under y loading), with C_aa that axis's affine modulus (and, by default, the higher gain
  config.LATERAL_GAIN_PLANE: see `engine.loading.LoadingRun`); eps_zz is never incremented, so it
  stays exactly 0 (the RVE's plane strain, Sec. 3.1, with a free in-plane lateral stress). x or y only;
- lateral = "shear": as "free_3d", but the partner axis b = (a + 1) mod 3 of the loaded axis a is
  servoed to Sigma_bb = -Sigma_aa: the stress state diag(tau, -tau, 0) is a pure shear tau on the
  planes at 45 degrees (Sec. 2.5's xy pure shear, rotated into the orthorhombic cell; for x loading
  the shear strain is gamma = eps_xx - eps_yy).

This module sets the controller's slots from Python.
"""

from __future__ import annotations

import numpy as np

from engine import config
from engine import integrate as K
from engine.errors import SetupError

AXES = {"x": 0, "y": 1, "z": 2, "axial": 0, "transverse": 1}
#: lateral mode -> kernel code (engine.integrate LAT_*); "free" is the old name of "free_3d"
LATERAL = {"fixed": K.LAT_FIXED, "free": K.LAT_FREE_3D, "free_3d": K.LAT_FREE_3D, "shear": K.LAT_SHEAR,
           "free_plane": K.LAT_FREE_PLANE}


def affine_modulus(branch: np.ndarray, k_n: np.ndarray, k_t: np.ndarray, axis: int, volume: float) -> float:
    """Affine (Voigt) estimate of C_aaaa [Pa]: (1/V) sum (k_n n_a^4 + k_t n_a^2 (1 - n_a^2)) |l|^2."""
    l2 = np.sum(branch**2, axis=1)
    na2 = branch[:, axis] ** 2 / np.where(l2 > 0, l2, 1.0)
    return float(np.sum((k_n * na2**2 + k_t * na2 * (1 - na2)) * l2) / volume)


def configure(sim, direction: str, lateral: str, max_strain: float, ke_tolerance: float, step_max: float,
              step_min: float, step_initial: float | None, lateral_gain: float, adaptive: bool = True) -> None:
    """Write the loading controller into `sim.ctrl` / `sim.ictrl` (validated)."""
    if direction not in AXES:
        raise SetupError(f"direction: {direction!r} is not one of {sorted(AXES)}")
    if lateral not in LATERAL:
        raise SetupError(f"lateral: {lateral!r} is not one of {sorted(LATERAL)}")
    for name, v in (("ke_tolerance", ke_tolerance), ("strain_step_max", step_max), ("strain_step_min", step_min)):
        if not (np.isfinite(v) and v > 0):
            raise SetupError(f"{name}: must be > 0, got {v}")
    if not (max_strain > 0):
        raise SetupError(f"max_strain: must be > 0, got {max_strain}")
    axis = AXES[direction]
    if lateral == "free_plane" and axis not in (0, 1):
        raise SetupError(f"lateral: 'free_plane' frees the in-plane lateral axis of an x or y loading; "
                         f"direction {direction!r} has none (allowed: 'x', 'y', 'axial', 'transverse')")
    c, ic = sim.ctrl, sim.ictrl
    ic[K.I_AXIS] = axis
    ic[K.I_LATERAL] = LATERAL[lateral]
    ic[K.I_LOADING] = 1
    ic[K.I_ADAPT] = 1 if adaptive else 0
    c[K.C_TOL] = ke_tolerance
    c[K.C_RATE_MAX] = step_max
    c[K.C_RATE_MIN] = min(step_min, step_max)
    c[K.C_RATE] = step_max * 0.1 if step_initial is None else step_initial
    c[K.C_INC] = config.RATE_INCREASE
    c[K.C_DEC] = config.RATE_DECREASE
    c[K.C_LAT_GAIN] = lateral_gain
    c[K.C_LAT_MAX] = 10.0 * step_max
    c[K.C_MAX_STRAIN] = max_strain
    c[K.C_PEAK] = -np.inf
    c[K.C_PEAK_STRAIN] = 0.0
    b = sim.bonds
    vol = float(np.prod(sim.box))
    # the servoed axes (all but the loaded one; free_plane: the in-plane one): their mean affine
    # modulus scales the servo; for fixed it is unused (kept as it was)
    lat = [1 - axis] if lateral == "free_plane" else [a for a in range(3) if a != axis]
    mods = [affine_modulus(b.branch, b.k_n, b.k_t, a, vol) for a in lat] if sim.nb else [1.0]
    c[K.C_LAT_MOD] = max(float(np.mean(mods)), np.finfo(float).tiny)
