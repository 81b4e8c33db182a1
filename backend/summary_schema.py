"""The result summary's schema (DESIGN.md, "Result summary"; `engine.runner._summarize` writes it,
`engine.provenance` stamps it): every part typed, with its unit in the description, for the OpenAPI
document and the clients generated from it.

The schema documents and never reshapes: each model is an `OpenModel`, so a summary is answered
exactly as its worker stored it (keys never renamed, none added, numbers as written), and keys not
listed here pass through. Every key is optional: a `moduli` run has no fracture values, a bulk sample
no interface, an older result no provenance. Units: [Pa] stresses and moduli, [J/m³] energies per
volume of the reference cell, [s] times, [-] dimensionless (strains, ratios), [count] bond counts.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from backend.open_model import OpenModel


class BrokenBonds(OpenModel):
    """Bonds broken at the end of a loading run, by the phases they joined [count]."""

    interface: int | None = Field(None, description="interface-interface bonds [count]")
    tablet: int | None = Field(None, description="tablet-tablet bonds [count]")
    mixed: int | None = Field(None, description="tablet-interface bonds [count]")


class DirectionSummary(OpenModel):
    """The fracture values of one loading direction (the top-level ones are the axial direction's, or
    the first loaded); stresses are the loaded direction's normal stress, tension positive."""

    sigma_init: float | None = Field(None, description="stress when solver.init_broken_bonds bonds have broken "
                                                       "[Pa]; null if fewer broke")
    strain_at_init: float | None = Field(None, description="imposed strain at sigma_init [-]")
    sigma_max: float | None = Field(None, description="peak stress [Pa]")
    strain_at_max: float | None = Field(None, description="imposed strain at sigma_max [-]")
    dissipated_energy: float | None = Field(None, description="area under the curve during crack propagation "
                                                              "[J/m³]")
    residual_stress: float | None = Field(None, description="mean stress after propagation ended (friction, "
                                                            "interlocking) [Pa]")
    friction_work: float | None = Field(None, description="work dissipated by Coulomb sliding of broken bonds "
                                                          "and contacts [J/m³]; null where not computed")
    lateral_stress_at_max: float | None = Field(None, description="in-plane lateral normal stress at sigma_max "
                                                                  "[Pa], tension positive")
    lateral_stress_max: float | None = Field(None, description="the lateral stress of largest magnitude along "
                                                               "the curve [Pa], signed")
    slope: list[float] | None = Field(None, description="dΣ/dε of the linear part: the six Voigt components "
                                                        "(xx, yy, zz, yz, xz, xy) [Pa]")
    broken_bonds: BrokenBonds | None = Field(None, description="bonds broken in this direction's run [count]")
    steps: int | None = Field(None, description="steps (explicit route) or solves (static routes) [count]")
    tablet_span_share: list[float] | None = Field(None, description="per tablet row: the share of its gap-face "
                                                                    "particles still joined end to end [-] "
                                                                    "(1 whole, 0 cut); null for bulk")
    end_reason: str | None = Field(None, description="why the run stopped: failure complete, crack arrested, "
                                                     "max_strain, ...")


class Directions(OpenModel):
    """The loaded directions' values, keyed by direction (only those the spec loads)."""

    axial: DirectionSummary | None = Field(None, description="loaded along the tablets (x)")
    transverse: DirectionSummary | None = Field(None, description="loaded across the tablets (y)")


class Timings(OpenModel):
    """Wall-clock seconds of the stages of a run [s]."""

    packing: float | None = Field(None, description="building the sample (packing, carving, bonds) [s]")
    calibration: float | None = Field(None, description="bond parameters from the calibration table [s]")
    route_choice: float | None = Field(None, description="the static solve that chose the route [s]")
    static_check: float | None = Field(None, description="the elastic check of the static predictor [s]")
    compile: float | None = Field(None, description="Numba compilation (0 from a warm cache) [s]")
    solve: float | None = Field(None, description="the loading runs [s]")
    io: float | None = Field(None, description="writing the result file [s]")


class AnalyticValues(OpenModel):
    """The analytic model values for a spec (PHYSICS.md's consistent forms; `<name>_printed`: the
    paper's printed form; `<name>_normalized`: divided by the tablet's E or strength [-]). Moduli
    and stresses in Pa; null where a model does not apply."""

    E_x_barthelat: float | None = Field(None, description="[Pa]")
    E_x_begley: float | None = Field(None, description="[Pa]")
    E_y_bertoldi: float | None = Field(None, description="[Pa]")
    sigma_init_uniform: float | None = Field(None, description="[Pa]")
    sigma_init_shear_lag: float | None = Field(None, description="[Pa]")


class BondCalibration(OpenModel):
    """One phase's bond parameters, from its E, ν and strength through the measured calibration table."""

    sigma_n: float | None = Field(None, description="normal bond stiffness σ_N [Pa]")
    sigma_t: float | None = Field(None, description="tangential bond stiffness σ_T = α σ_N [Pa]")
    strength: float | None = Field(None, description="bond strength σ_Rc [Pa]")
    alpha: float | None = Field(None, description="σ_T / σ_N [-], from the phase's Poisson's ratio")
    E_over_sigma_n: float | None = Field(None, description="the table's E / σ_N at alpha [-]")
    strength_over_sigma_rc: float | None = Field(None, description="the table's Σ / σ_Rc at alpha [-]")
    source: str | None = Field(None, description="where the table came from (measured)")
    table_engine_version: str | None = Field(None, description="engine version that measured the table")
    table_Z_b_D: float | None = Field(None, description="Z_b·D of the table's packings [-]")
    table_n: float | None = Field(None, description="particles per packing of the table [count]")


class Calibration(OpenModel):
    """The bond parameters used, per phase (a bulk sample has the tablet phase only)."""

    tablet: BondCalibration | None = None
    interface: BondCalibration | None = None


class CodeVersion(OpenModel):
    """Which code made the numbers (`engine.provenance.code_version`)."""

    package: str | None = Field(None, description="the package version")
    numbers_hash: str | None = Field(None, description="SHA-256 (hex) of the engine sources and the calibration "
                                                       "table: what decides the numbers")
    key: str | None = Field(None, description="<package>+<first 16 hex of numbers_hash>: the key of "
                                              "deduplication and checkpoints")
    commit: str | None = Field(None, description="the git commit of the worker's checkout; null without one")
    dirty: bool | None = Field(None, description="the engine's files differed from that commit; null where it "
                                                 "is unknown")


class Libraries(OpenModel):
    """Versions of the numerical libraries and Python that ran the job (null: not installed)."""

    numpy: str | None = None
    numba: str | None = None
    scipy: str | None = None
    pyamg: str | None = None
    h5py: str | None = None
    python: str | None = None


class ElasticRouteError(OpenModel):
    """The explicit run's elastic slopes against the static solve's moduli: slope / static - 1 [-]."""

    E_x: float | None = Field(None, description="[-]")
    E_y: float | None = Field(None, description="[-]")


class ResultSummary(OpenModel):
    """The result summary of DESIGN.md (SI units). Every part is typed; keys not listed here pass
    through unchanged."""

    # the moduli (Eqs 22-23: each needs both directions; bulk: E and nu of the axial test)
    E_x: float | None = Field(None, description="axial modulus [Pa] (Eq 22), the network's quasi-static value")
    E_y: float | None = Field(None, description="transverse modulus [Pa] (Eq 23)")
    E: float | None = Field(None, description="Young's modulus of a bulk sample [Pa]")
    nu: float | None = Field(None, description="Poisson's ratio of a bulk sample [-]")
    E_x_static: float | None = Field(None, description="E_x of the static solve [Pa]")
    E_y_static: float | None = Field(None, description="E_y of the static solve [Pa]")
    E_x_explicit: float | None = Field(None, description="E_x from the explicit run's slopes [Pa]")
    E_y_explicit: float | None = Field(None, description="E_y from the explicit run's slopes [Pa]")
    E_explicit: float | None = Field(None, description="E of a bulk sample from the explicit run's slope [Pa]")
    nu_explicit: float | None = Field(None, description="nu of a bulk sample from the explicit run [-]")
    moduli_source: str | None = Field(None, description="where E_x, E_y come from: static or slopes")
    elastic_route_error: ElasticRouteError | None = Field(None, description="the explicit slopes against the "
                                                                            "static moduli [-]")
    # fracture (the axial direction's, or the first loaded)
    sigma_init: float | None = Field(None, description="axial stress at 50 broken bonds [Pa]")
    sigma_max: float | None = Field(None, description="peak axial stress [Pa]")
    strain_at_max: float | None = Field(None, description="axial strain at sigma_max [-]")
    dissipated_energy: float | None = Field(None, description="[J/m³]")
    friction_work: float | None = Field(None, description="[J/m³]")
    residual_stress: float | None = Field(None, description="mean axial stress after propagation [Pa]")
    regime: int | None = Field(None, description="failure regime 1, 2 or 3 (null for bulk)")
    tablets_cut: int | None = Field(None, description="tablet rows cut through by the crack [count]")
    broken_bonds: BrokenBonds | None = Field(None, description="bonds broken, by phase [count]")
    directions: Directions | None = Field(None, description="the same values for each loaded direction")
    # the sample
    particles: int | None = None
    bonds: int | None = None
    bond_coordination: float | None = Field(None, description="bonds per particle Z_b [-]")
    density: float | None = Field(None, description="packing density D [-]")
    interface_thickness_diameters: float | None = Field(None, description="interface thickness [particle "
                                                                          "diameters]")
    end_gap_width_diameters: float | None = Field(None, description="tablet end gap width [particle diameters]")
    scene: dict[str, Any] | None = Field(None, description="the sample's packing statistics (keys vary with "
                                                           "the geometry)")
    calibration: Calibration | None = Field(None, description="the bond parameters used [Pa]")
    friction: float | None = Field(None, description="Coulomb friction coefficient of the spec [-]")
    # the run
    route: str | None = Field(None, description="the engine route that ran (solver.mode auto picks it)")
    route_reason: str | None = Field(None, description="why that route")
    predictor: str | None = Field(None, description="the explicit route's predictor: static or none")
    curves_route: str | None = Field(None, description="the route that made the curves, where another than route")
    static_residual: float | None = Field(None, description="worst relative residual of the static solves [-]")
    static_solver: str | None = Field(None, description="the static route's linear solver")
    steps: int | None = Field(None, description="steps (or solves) over all directions [count]")
    wall_time_s: float | None = Field(None, description="[s]")
    ns_per_bond_step: float | None = Field(None, description="solve time per bond and step [ns]")
    timings: Timings | None = Field(None, description="[s] per stage")
    energy_balance_error: float | None = Field(None, description="largest |energy residual| / |external work| "
                                                                 "over the runs [-]")
    resumed_from_checkpoint: bool | None = None
    analytic: AnalyticValues | None = Field(None, description="the analytic models for this spec [Pa]")
    # provenance
    engine_version: str | None = None
    code_version: CodeVersion | None = Field(None, description="which code made the numbers")
    libraries: Libraries | None = Field(None, description="library versions of the worker")
    threads: int | None = Field(None, description="Numba threads of the run [count]")
    host: str | None = Field(None, description="the worker's host name")
    spec_hash: str | None = Field(None, description="SHA-256 (hex) of the canonical spec, defaults filled, "
                                                    "without name")
