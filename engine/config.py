"""Every tunable of the engine core and every `fastmath` choice, in one place (after stumpy's config).

Changing a value here changes the compiled kernels (they are cached per source, so the next run
recompiles).
"""

from __future__ import annotations

import os

# Idle OpenMP threads spin briefly (GOMP_SPINCOUNT = 100,000 spins, tens of microseconds) between
# the four parallel regions of a step, then sleep. Measured at 20k particles on 2 idle cores
# (docs/benchmarks.md): PASSIVE (sleep at once) 16.2 M bond-steps/s with 2 threads, this setting
# 20.9 M, ACTIVE (spin forever) 21.3 M but burns a core whenever the worker is idle. Read when the
# OpenMP runtime starts (the first parallel kernel call), so it must be set before.
if "OMP_WAIT_POLICY" not in os.environ and "GOMP_SPINCOUNT" not in os.environ:
    os.environ["GOMP_SPINCOUNT"] = "100000"

#: Bonds per reduction chunk. Reductions (stress, energies, max |N|R*) are summed per fixed-size
#: chunk and then over chunks in index order, so results do not depend on the thread count.
BOND_CHUNK = 1024
#: Particles per reduction chunk (kinetic energy, external work, damping work).
PARTICLE_CHUNK = 1024

#: Systems with fewer particles run the serial build of the step kernel (thread launches would
#: dominate; results are identical by construction).
SERIAL_BELOW = 4096

#: NumPy error model in the kernels: a float division by zero gives inf/NaN (caught by the
#: non-finite check of the step) instead of a per-division branch raising ZeroDivisionError.
ERROR_MODEL = "numpy"

#: fastmath is off everywhere: the serial == parallel and resume tests require strict IEEE
#: semantics, and no measured gain justified it (the step is memory bound).
FASTMATH = False

#: Default time step as a fraction of the stability limit 2/omega_max (rigorous upper bound on
#: omega_max, translations and rotations included). Contacts formed after breakage add springs
#: that the setup bound does not see: the margin covers them.
DT_SAFETY = 0.5

#: Local non-viscous (Cundall) damping coefficient for quasi-static loading: each force and torque
#: component is reduced by alpha*|F| opposing the velocity. It does not change static equilibria
#: and needs no mass or time scale. 0 gives undamped dynamics (conservation tests).
DEFAULT_DAMPING = 0.7

#: Default particle density [kg/m^3] (alumina). Mass scaling multiplies it (Sec. 2.3).
DEFAULT_DENSITY = 3950.0
#: Default Coulomb friction of broken bonds and new contacts (the paper gives none).
DEFAULT_FRICTION = 0.5

#: Verlet skin of the contact neighbour list, as a fraction of the mean radius.
CONTACT_SKIN = 0.2

#: Quasi-static controller (Eq 8): normalised kinetic energy tolerance, the strain increment per
#: step limits, and the multiplicative adaptation factors.
KE_TOLERANCE = 1e-6
#: The default route's Eq 8 tolerance while the loaded stress is near its running peak (initiation and
#: the peak decide Σ_init and Σ_max) and the loaded-stress fraction of the running peak below which
#: the post-peak tail takes KE_TOLERANCE (engine.loading.LoadingRun; docs/benchmarks.md, the
#: tolerance schedule): the paper's 1e-7 where the strengths are read, the cheaper one where the
#: crack runs on.
PEAK_KE_TOLERANCE = 1e-7
TAIL_STRESS_FRACTION = 0.8
STRAIN_STEP_MAX = 2e-6
STRAIN_STEP_MIN = 1e-9
RATE_INCREASE = 1.02
RATE_DECREASE = 0.8
#: Lateral stress servo gain (fraction of the affine estimate of the lateral correction per step).
LATERAL_GAIN = 0.05
#: The same gain for lateral = "free_plane" (one servoed axis, scaled by that axis's own affine
#: modulus). The servo's lag is ~1/gain: on a 2,000-particle RVE (ρ = 6, φ = 0.75, E_i/E_t = 0.1)
#: cracking along x, 0.05 left a compressive in-plane lateral stress of up to 5 % of the peak (a
#: spurious confinement of the crack); 1.0 keeps it below 0.5 % of the peak (about 0.1 % of the
#: axial stress up to the peak). An affine lateral increment's stress is the affine modulus times it,
#: so the loop gain on the instantaneous response is about this value: stable below 2 (1.9 was).
#: "free_3d", "shear" keep LATERAL_GAIN (the trajectories of earlier versions).
LATERAL_GAIN_PLANE = 1.0

#: Kinetic-energy runaway: a run stops when E_kin exceeds this multiple of the energy put in
#: (initial energy + external work) plus a floor; a stable integrator can never reach it.
KE_RUNAWAY_FACTOR = 10.0

#: Finishing rule: failure is complete when, after the peak, the axial stress falls below this
#: fraction of its peak.
FINISH_FRACTION = 0.05
#: Crack arrest: after the peak, the run ends once no bond has broken while the imposed strain grew
#: by this multiple of the strain at the peak (the broken-bond count has capped; regime 1 keeps a
#: frictional residual stress and would otherwise be strained to the cap). None: off.
ARREST_STRAIN_FRACTION = 1.0
#: N of Σ_init: the axial stress when N bonds have broken (Sec. 4.2: 50).
INIT_BROKEN_BONDS = 50
#: Sequential-linear route: largest number of bond-break events per direction.
MAX_BREAKS = 1000

#: Implicit route (engine.implicit): largest strain step between solved states, bonds broken per
#: solve inside an avalanche, and the equilibrium tolerance (particle force residual over the
#: largest bond force; issue 23's criterion).
IMPLICIT_STRAIN_INCREMENT = 1e-4
BREAKS_PER_SOLVE = 1
#: the contact law of broken bonds the implicit route has (engine.spec.Contact fields; `tangential`
#: it takes as given): the others at these values
IMPLICIT_CONTACT_LAW = {"moment": "elastic", "bending_history": "kept", "normal_reference": "bond_length"}
EQUILIBRIUM_TOLERANCE = 1e-6

#: Default cap on the imposed strain when max_strain is None.
SAFE_MAX_STRAIN = 0.1
