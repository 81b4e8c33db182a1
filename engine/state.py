"""Simulation state as NumPy struct-of-arrays (small dataclasses of arrays, after jax-md).

Shapes: n particles, nb bonds. SI units. Arrays are owned by the dataclass and updated in place by
the compiled kernels. Per-bond numbers are packed by row (`params`, `history`, `load`) so that one
bond's data sit in adjacent cache lines; named properties give views into them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

# Column layout of the packed per-bond arrays.
P_FRAC, P_L0, P_RSTAR, P_KN, P_KT, P_KTW, P_KB, P_BREAK, P_KTC = range(9)
N_PARAMS = 9
H_NORMAL, H_SHEAR, H_BEND, H_TWIST, H_DIST = 0, 3, 6, 9, 10
N_HISTORY = 11
L_FORCE, L_TORQUE_I, L_TORQUE_J = 0, 3, 6


@dataclass
class ParticleState:
    """Spheres with translation and rotation (n particles)."""

    position: np.ndarray  #: (n, 3) [m] centres, wrapped into [0, box)
    velocity: np.ndarray  #: (n, 3) [m/s] fluctuating velocity (the affine field is imposed apart)
    omega: np.ndarray  #: (n, 3) [rad/s] angular velocity
    radius: np.ndarray  #: (n,) [m]
    mass: np.ndarray  #: (n,) [kg] (mass scaling applied)
    inertia: np.ndarray  #: (n,) [kg m^2] 2/5 m R^2 (solid sphere)
    phase: np.ndarray  #: (n,) int8: 0 tablet, 1 interface
    fixed: np.ndarray  #: (n,) int8: 1 = clamped (no translation, no rotation)
    force: np.ndarray  #: (n, 3) [N] total force of the last step (damping included)
    torque: np.ndarray  #: (n, 3) [N m] total torque of the last step (damping included)
    damp_force: np.ndarray  #: (n, 3) [N] damping part of `force`
    damp_torque: np.ndarray  #: (n, 3) [N m] damping part of `torque`
    ext_force: np.ndarray  #: (n, 3) [N] external force (chains, tests)
    ext_torque: np.ndarray  #: (n, 3) [N m] external torque
    rotation: np.ndarray  #: (n, 3) [rad] accumulated rotation vector (sum of omega dt)
    drot: np.ndarray  #: (n, 5) rotation increment of the step phi = omega dt [rad] (3), c1, c2 of Q(phi)


@dataclass
class BondState:
    """Beam bonds (Eqs 1-7) and their per-bond history (nb bonds). Also used for contacts."""

    pairs: np.ndarray  #: (nb, 2) int64 particle indices i, j
    phase: np.ndarray  #: (nb,) int8: 0 tablet, 1 interface, 2 mixed
    sigma_n: np.ndarray  #: (nb,) [Pa] effective sigma_N* (Eq 2 applied)
    sigma_t: np.ndarray  #: (nb,) [Pa] effective sigma_T*
    strength: np.ndarray  #: (nb,) [Pa] sigma_Rc (Eq 7)
    #: (nb, 9) R_i/(R_i+R_j), rest length [m], R* [m], k_n, k_t [N/m], k_twist, k_bend [N m/rad], break force [N],
    #: tangential stiffness of the broken bond in contact [N/m] (`engine.bond_law.ContactLaw`)
    params: np.ndarray
    #: (nb, 11) unit normal n = l/|l| (3), tangential displacement [m] (3), bending rotation [rad] (3),
    #: twist [rad], |l| [m]; l = x_j - x_i (minimum image) of the last step
    history: np.ndarray
    load: np.ndarray  #: (nb, 9) force on i [N] (3), torque on i [N m] (3), torque on j [N m] (3)
    broken: np.ndarray  #: (nb,) int8: 1 once the Rankine stress reached sigma_Rc
    flag: np.ndarray  #: (nb,) int8: scratch of the two-pass break (flag, then apply)
    broken_at_strain: np.ndarray  #: (nb,) imposed axial strain at break, NaN while intact

    @property
    def rest_length(self) -> np.ndarray:
        """(nb,) [m] distance at bonding: the bond is stress-free when created."""
        return self.params[:, P_L0]

    @property
    def r_eff(self) -> np.ndarray:
        """(nb,) [m] R* = (1/R1 + 1/R2)^-1 (Eq 1)."""
        return self.params[:, P_RSTAR]

    @property
    def k_n(self) -> np.ndarray:
        """(nb,) [N/m] 4 sigma_N R* (Eq 3)."""
        return self.params[:, P_KN]

    @property
    def k_t(self) -> np.ndarray:
        """(nb,) [N/m] 4 sigma_T R* (Eq 4)."""
        return self.params[:, P_KT]

    @property
    def k_twist(self) -> np.ndarray:
        """(nb,) [N m/rad] 8 sigma_T R*^3 (Eq 5)."""
        return self.params[:, P_KTW]

    @property
    def k_bend(self) -> np.ndarray:
        """(nb,) [N m/rad] 4 sigma_N R*^3 (Eq 6)."""
        return self.params[:, P_KB]

    @property
    def branch(self) -> np.ndarray:
        """(nb, 3) [m] minimum-image branch vector x_j - x_i of the last step (a copy)."""
        return self.history[:, H_NORMAL:H_NORMAL + 3] * self.history[:, H_DIST:H_DIST + 1]

    @property
    def shear(self) -> np.ndarray:
        """(nb, 3) [m] tangential displacement of j relative to i, rotated with the bond."""
        return self.history[:, H_SHEAR:H_SHEAR + 3]

    @property
    def bend(self) -> np.ndarray:
        """(nb, 3) [rad] accumulated bending rotation theta_T of j relative to i."""
        return self.history[:, H_BEND:H_BEND + 3]

    @property
    def twist(self) -> np.ndarray:
        """(nb,) [rad] accumulated twist theta_N of j relative to i."""
        return self.history[:, H_TWIST]

    @property
    def force(self) -> np.ndarray:
        """(nb, 3) [N] force of the bond on particle i (the opposite acts on j)."""
        return self.load[:, L_FORCE:L_FORCE + 3]

    @property
    def torque_i(self) -> np.ndarray:
        """(nb, 3) [N m] torque of the bond on particle i."""
        return self.load[:, L_TORQUE_I:L_TORQUE_I + 3]

    @property
    def torque_j(self) -> np.ndarray:
        """(nb, 3) [N m] torque of the bond on particle j."""
        return self.load[:, L_TORQUE_J:L_TORQUE_J + 3]


def arrays_of(obj: object, prefix: str) -> dict[str, np.ndarray]:
    """Flatten a state dataclass into {prefix.field: array copy} (checkpoints)."""
    return {f"{prefix}.{f.name}": np.array(getattr(obj, f.name), copy=True) for f in fields(obj)}


def restore(cls: type, state: dict, prefix: str):
    """Rebuild a state dataclass from `arrays_of` output."""
    return cls(**{f.name: np.array(state[f"{prefix}.{f.name}"], copy=True) for f in fields(cls)})
