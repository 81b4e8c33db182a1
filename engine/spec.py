"""The simulation spec of DESIGN.md as pydantic v2 models (a light module: pydantic and stdlib only).

One definition validates for the CLI, the worker and the API. SI units throughout. Every field but
`name` (the scene's own) has a default: the DESIGN.md example values for a `brick_and_mortar` scene,
and `box_aspect` [10, 1, 1] for `bulk`. Every field has a documented allowed range (its
`description` and the `allowed` entry of its JSON schema); a violation raises `SpecError` whose
`errors` list holds one ``{"field", "value", "message"}`` per problem, the message naming the field,
the value and the allowed range. NaN and infinities are rejected; unknown fields are rejected.

Models: Spec (name, geometry = BrickAndMortar | Bulk on `type`, tablet: Material, interface:
InterfaceMaterial, friction, loading: Loading, discretization: Discretization, solver: Solver) and
StudySpec (Spec + sweep).

Public API::

    validate_spec(data: dict) -> Spec                 # raises SpecError
    validate_study(data: dict) -> StudySpec           # a spec plus "sweep"
    expand_study(study: StudySpec | dict) -> list[Spec]
    canonical_json(spec: Spec | dict) -> str          # sorted keys, defaults filled
    spec_hash(spec: Spec | dict, engine_version: str) -> str   # sha256 hex, deduplicates jobs

Physics limits (PHYSICS.md): ν must be reachable by the bond model. Eq 13, α = (1 - b2 ν)/(b1 + b3 ν)
with b1 = 0.55, b2 = 3.02, b3 = 5.75, is positive only for -b1/b3 < ν < 1/b2 ≈ 0.331; Kumar et al.
(2016) report 0 ≤ ν ≤ 0.35 reachable with κ = 1.075. The spec accepts ν in [0, 0.3]
(`POISSON_RANGE`), inside both. A `brick_and_mortar` interface must be at least one particle
diameter thick at the requested particle count (`engine.rve.rve_sizing`).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from engine import config  # light: the engine's tunables, stdlib only

# ---- ranges, one place ------------------------------------------------------------------------
POISSON_RANGE = (0.0, 0.3)  # [-]; Eq 13 gives α > 0 for ν < 1/b2 = 0.331 (PHYSICS.md, issue 4)
EQ13_NU_LIMITS = (-0.55 / 5.75, 1.0 / 3.02)  # open interval where Eq 13 gives a finite α > 0
YOUNG_RANGE = (1.0e6, 1.0e13)  # [Pa]
STRENGTH_RANGE = (1.0e3, 1.0e12)  # [Pa]
MAX_STRAIN_AT_STRENGTH = 0.25  # strength/young_modulus: the bond law is small-strain
MODULUS_RATIO_RANGE = (1.0e-4, 10.0)  # E_i/E_t: wider contrasts make the quasi-static solve stall
MAX_STUDY_JOBS = 500
MIN_INTERFACE_DIAMETERS = 1.0  # engine.rve.MIN_INTERFACE_DIAMETERS (duplicated to stay import-free)


class SpecError(ValueError):
    """An invalid spec. `errors`: list of {"field": dotted path, "value": the input, "message"}."""

    def __init__(self, errors: list[dict[str, Any]]):
        self.errors = errors
        super().__init__("; ".join(e["message"] for e in errors) or "invalid spec")


class _FieldError(ValueError):
    """Raised inside a validator to name a field (relative to the model being validated)."""

    def __init__(self, field: str, value: Any, message: str):
        self.field, self.value, self.message = field, value, message
        super().__init__(message)


def _fmt(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _range_text(lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> str:
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or hi is None else "]"
    return f"{left}{_fmt(lo) if lo is not None else '-inf'}, {_fmt(hi) if hi is not None else 'inf'}{right}"


def _f(default: Any, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
       hi_open: bool = False, unit: str = "", doc: str = "", allowed: str | None = None) -> Any:
    """A Field with bounds, a description that states them, and `allowed` in its JSON schema."""
    text = allowed or _range_text(lo, hi, lo_open, hi_open) + (f" {unit}" if unit else "")
    kwargs: dict[str, Any] = {}
    if lo is not None:
        kwargs["gt" if lo_open else "ge"] = lo
    if hi is not None:
        kwargs["lt" if hi_open else "le"] = hi
    return Field(default, description=f"{doc} Allowed: {text}.".strip(),
                 json_schema_extra={"allowed": text}, **kwargs)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)

    @model_validator(mode="before")
    @classmethod
    def _no_booleans(cls, data: Any) -> Any:
        # pydantic's lax mode reads true/false as 1/0 for numbers; no spec field is a boolean.
        if isinstance(data, dict):
            for key, v in data.items():
                if key in cls.model_fields and (
                        isinstance(v, bool) or (isinstance(v, list) and any(isinstance(x, bool) for x in v))):
                    extra = cls.model_fields[key].json_schema_extra
                    allowed = extra.get("allowed") if isinstance(extra, dict) else None
                    raise _FieldError(key, v, f"{key} = {v!r}: wrong type (a boolean); allowed: {allowed}")
        return data


# ---- geometry ---------------------------------------------------------------------------------
class BrickAndMortar(_Model):
    """The RVE of Fig. 5: two tablets and two interfaces in a periodic cell (Sec. 3.1)."""

    type: Literal["brick_and_mortar"] = "brick_and_mortar"
    aspect_ratio: float = _f(14.0, 1.0, 100.0, doc="Tablet aspect ratio ρ = L/t (Eq 19 with t, PHYSICS.md).")
    overlap_ratio: float = _f(0.25, 0.0, 0.5, lo_open=True,
                              doc="Overlap ratio k = L0/L = ρ0/ρ (Eq 21).")
    tablet_fraction: float = _f(0.90, 0.0, 1.0, lo_open=True, hi_open=True,
                                doc="Tablet volume fraction φ = t/(t + t_i) (Eq 18 read with t).")
    thickness_layers: int = _f(4, 3, 32, doc="Particle layers through z (pseudo-2D, plane strain); "
                               "3 is the least for which minimum-image bonding is unique.")
    end_gap_width: float | None = _f(None, 0.0, 2.0, lo_open=True,
                                     doc="Width g of the particle-free end gaps (the vertical interfaces of "
                                     "Fig. 5, no particle and no bond across) as a fraction of the tablet "
                                     "thickness t; null: one mean particle diameter, so the gap narrows as "
                                     "the particles shrink. Fix it to compare resolutions at one geometry.")


class Bulk(_Model):
    """One phase (the `tablet` material) in a periodic box: the calibration sample (Sec. 2.5)."""

    type: Literal["bulk"] = "bulk"
    box_aspect: list[float] = Field(
        default=[10.0, 1.0, 1.0], min_length=3, max_length=3,
        description="Box side ratios [x, y, z]; each in [0.01, 100], largest/smallest ≤ 1000. "
                    "Allowed: 3 numbers in [0.01, 100].",
        json_schema_extra={"allowed": "3 numbers in [0.01, 100], max/min <= 1000"})

    @field_validator("box_aspect")
    @classmethod
    def _aspect(cls, v: list[float]) -> list[float]:
        for a in v:
            if not (math.isfinite(a) and 0.01 <= a <= 100.0):
                raise _FieldError("box_aspect", v, "")
        if max(v) / min(v) > 1000.0:
            raise _FieldError("box_aspect", v, "")
        return v


Geometry = Annotated[BrickAndMortar | Bulk, Field(discriminator="type")]


# ---- materials, loading, discretization, solver -----------------------------------------------
class Material(_Model):
    """Macroscopic isotropic elastic-brittle phase: E [Pa], ν [-], tensile strength Σ [Pa]."""

    young_modulus: float = _f(4.0e11, *YOUNG_RANGE, unit="Pa", doc="Young's modulus E [Pa].")
    poisson_ratio: float = _f(
        0.2, *POISSON_RANGE, doc="Poisson's ratio ν; the bond model reaches ν in [0, 0.3] "
        "(Eq 13 needs ν < 1/b2 = 0.331 for α = σ_T/σ_N > 0; Kumar et al. 2016).",
        allowed=f"{_range_text(*POISSON_RANGE)} (reachable by the bond model, Eq 13)")
    strength: float = _f(5.3e9, *STRENGTH_RANGE, unit="Pa",
                         doc=f"Tensile strength Σ [Pa]; also Σ/E ≤ {MAX_STRAIN_AT_STRENGTH:g}.")

    @model_validator(mode="after")
    def _strain_at_strength(self) -> Material:
        if self.strength > MAX_STRAIN_AT_STRENGTH * self.young_modulus:
            raise _FieldError("strength", self.strength,
                              f"strength = {self.strength:g} Pa gives a failure strain Σ/E = "
                              f"{self.strength / self.young_modulus:.3g}; the small-strain bond law "
                              f"allows Σ/E in (0, {MAX_STRAIN_AT_STRENGTH:g}] (Σ ≤ "
                              f"{MAX_STRAIN_AT_STRENGTH * self.young_modulus:g} Pa for this E)")
        return self


class InterfaceMaterial(Material):
    """The interface (mortar) phase: same fields and ranges, DESIGN.md's interface defaults, so a
    partial `interface` object is completed with the interface's values, not the tablet's."""

    young_modulus: float = _f(4.0e10, *YOUNG_RANGE, unit="Pa", doc="Young's modulus E [Pa].")
    strength: float = _f(5.3e8, *STRENGTH_RANGE, unit="Pa",
                         doc=f"Tensile strength Σ [Pa]; also Σ/E ≤ {MAX_STRAIN_AT_STRENGTH:g}.")


Direction = Literal["axial", "transverse"]


class Loading(_Model):
    """Tensile loading (Secs. 3.2, 5): `axial` = ε_xx along the tablets, `transverse` = ε_yy. A
    brick_and_mortar cell stays in plane strain (ε_zz = 0, Sec. 3.1) under `lateral` 'fixed' and 'free'
    (the default, 'auto'); only 'free_3d' lets ε_zz move. The curves' `lateral_strain` holds the two
    other axes in x, y, z order."""

    directions: list[Direction] = Field(
        default=["axial", "transverse"], min_length=1, max_length=2,
        description="Loaded directions, each once. Allowed: a non-empty list of 'axial', 'transverse'.",
        json_schema_extra={"allowed": "non-empty list of distinct 'axial', 'transverse'"})
    max_strain: float | None = _f(None, 0.0, 1.0, lo_open=True,
                                  doc="Largest imposed strain; null loads until failure is complete "
                                      "(stress below a small fraction of its peak) or a safe cap.")
    lateral: Literal["auto", "fixed", "free", "free_3d"] = Field(
        "auto", description="Lateral boundary: 'fixed' (ε = 0 across, Sec. 3.2); 'free' (the in-plane "
        "lateral stress is zero: Σ_yy under axial, Σ_xx under transverse loading, with ε_zz = 0, the plane "
        "strain of Sec. 3.1, on a brick_and_mortar cell; both lateral stresses zero on bulk, the calibration's "
        "uniaxial tension); 'free_3d' (both lateral stresses zero on any cell, ε_zz free too: what 'free' "
        "meant on brick_and_mortar before, kept to reproduce past results). A free lateral boundary lets a "
        "cracked interface dilate, which changes the failure regime at low Σ_i and slows the pull-out: "
        "docs/validation.md. 'auto' = free for brick_and_mortar (Sec. 5's uniaxial tension in plane strain: the "
        "paper's failure regimes, docs/validation.md; 'fixed' on solver.mode 'sequential_linear', which has "
        "no other) and free for bulk. Allowed: 'auto', 'fixed', "
        "'free', 'free_3d'.", json_schema_extra={"allowed": "'auto', 'fixed', 'free', 'free_3d'"})

    @field_validator("directions")
    @classmethod
    def _distinct(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise _FieldError("directions", v, f"directions = {v!r} repeats a direction; allowed: a "
                                               "non-empty list of distinct 'axial', 'transverse'")
        return v


class Contact(_Model):
    """The law of a broken bond in contact, and of contacts between never-bonded particles (Sec. 2.2):
    the intact normal stiffness in compression only, a tangential spring capped by Coulomb μ|N|
    (`friction`), and the bending moment M_T. Sec. 2.2 keeps M_T; where it is silent these fields
    choose, and docs/validation.md measures what each choice does to the failure regime
    (`engine.bond_law.ContactLaw`)."""

    moment: Literal["elastic", "capped", "none"] = Field(
        "elastic", description="M_T of a broken bond in contact: 'elastic' (Eq 6, Sec. 2.2), 'capped' "
        "(‖M_T‖ ≤ μ‖N‖R*, the excess dissipated as friction), 'none'. Allowed: 'elastic', 'capped', 'none'.",
        json_schema_extra={"allowed": "'elastic', 'capped', 'none'"})
    bending_history: Literal["kept", "reset"] = Field(
        "kept", description="Bending rotation of a bond that breaks in compression: 'kept' (M_T goes on from "
        "the intact bond's bending) or 'reset' (M_T counts from the break). Allowed: 'kept', 'reset'.",
        json_schema_extra={"allowed": "'kept', 'reset'"})
    normal_reference: Literal["bond_length", "radii_sum"] = Field(
        "bond_length", description="Where a broken bond's compression starts: 'bond_length' (its rest length "
        "L0, where it was stress-free) or 'radii_sum' (R1 + R2, the spheres touching). Contacts between "
        "never-bonded particles always start at R1 + R2. 'radii_sum' is for packings bonded at contact: "
        "the generated packings are bonded about 8 % overlapped (D = 0.65, Sec. 2.4), so each break frees "
        "that overlap and the cell flies apart (docs/validation.md). Allowed: 'bond_length', 'radii_sum'.",
        json_schema_extra={"allowed": "'bond_length', 'radii_sum'"})
    tangential: Literal["bond", "mindlin"] = Field(
        "bond", description="Tangential stiffness in sticking: 'bond' (the intact k_t of Eq 4) or 'mindlin' "
        "(Hertz–Mindlin, k_t = 2(1 − ν)/(2 − ν) k_n with the bond's k_n and its phase's ν). "
        "Allowed: 'bond', 'mindlin'.", json_schema_extra={"allowed": "'bond', 'mindlin'"})

    def implicit_unsupported(self) -> dict[str, str]:
        """The fields whose value the implicit route does not have (`config.IMPLICIT_CONTACT_LAW`)."""
        return {k: getattr(self, k) for k, v in config.IMPLICIT_CONTACT_LAW.items() if getattr(self, k) != v}


class Discretization(_Model):
    """The particle mesh of Sec. 2.4."""

    particles: int = _f(20000, 100, 2_000_000, doc="Number of particles n in the sample.")
    seed: int = _f(1, 0, 2**31 - 1, doc="Seed of the packing generator (deterministic).")
    interaction_range: float = _f(1.075, 1.0, 1.25, doc="Bond interaction range κ of Eq 10.")
    radius_dispersion: float = _f(0.05, 0.0, 0.3,
                                  doc="Radii uniform in [R(1 - δ), R(1 + δ)]; δ is this value.")


class Solver(_Model):
    """Numerical controls of the quasi-static explicit solver (Sec. 2.3) and of the metrics."""

    kinetic_energy_tolerance: float = _f(config.KE_TOLERANCE, 1e-12, 1e-3,
                                         doc="Bound on the normalised kinetic energy Ẽ of Eq 8. 1e-6 is within "
                                             "2 % of 1e-7 (the paper's value) on E_x, E_y, Σ_init and Σ_max of "
                                             "the alumina RVE at 5x fewer steps (docs/benchmarks.md, speed "
                                             "against error; the explicit route without the predictor). On "
                                             "the default route to failure (the static predictor) it is the "
                                             "post-peak tail's tolerance, with "
                                             "solver.peak_kinetic_energy_tolerance where the strengths are "
                                             "read: at 1e-6 throughout that route biased the 4,000-particle "
                                             "nacre-like cell's Σ_max by +7.5 ± 3.8 % and Σ_init by +3.6 ± 0.7 % "
                                             "against 1e-7 (6 seeds); with the default schedule (1e-7 near the "
                                             "peak) by −0.2 ± 0.1 % and +0.2 ± 0.2 %, the dissipated energy by "
                                             "−2.0 ± 0.9 %, at 0.67x the steps of 1e-7 throughout "
                                             "(docs/benchmarks.md, the tolerance schedule).")
    peak_kinetic_energy_tolerance: float | None = _f(
        None, 1e-12, 1e-3,
        doc="Explicit route: the Eq 8 tolerance until solver.init_broken_bonds bonds have broken and while the "
            "loaded stress is at least solver.tail_stress_fraction of its running peak (where Σ_init and Σ_max "
            "are read); "
            "kinetic_energy_tolerance applies in the post-peak tail below it. null (default): "
            "min(1e-7, kinetic_energy_tolerance) with the static predictor (the default route to failure), "
            "one tolerance throughout without it (solver.mode 'full', the paper's loading).")
    tail_stress_fraction: float = _f(config.TAIL_STRESS_FRACTION, 0.05, 1.0,
                                     doc="Explicit route with solver.peak_kinetic_energy_tolerance: the fraction "
                                         "of the running peak stress below which the post-peak tail begins.")
    time_step_factor: float = _f(config.DT_SAFETY, 0.01, 0.95,
                                 doc="Time step as a fraction of the stability limit 2/ω_max "
                                     "(translations and rotations).")
    damping: float = _f(config.DEFAULT_DAMPING, 0.0, 1.0,
                        doc="Local non-viscous (Cundall) damping coefficient of the particle "
                            "motion (0 = none). 0.7 reaches the quasi-static state 3.7x faster "
                            "than 0.05 with Σ_max within 1.6 % (docs/benchmarks.md, speed "
                            "against error).")
    particle_density: float = _f(config.DEFAULT_DENSITY, 1.0, 1.0e5, unit="kg/m^3",
                                 doc="Particle mass density [kg/m³] (quasi-static: scales time only).")
    init_broken_bonds: int = _f(config.INIT_BROKEN_BONDS, 1, 1_000_000,
                                doc="N of Σ_init: the axial stress when N bonds have broken (Sec. 4.2).")
    mode: Literal["auto", "full", "moduli", "sequential_linear", "implicit"] = Field(
        "auto", description="'auto' (default): the cheapest route that gives what the spec asks "
        "(engine.routes.choose; the summary's route and route_reason say which and why): the static solve "
        "when every loaded direction stays below the linear first-break strain (max_strain set); to failure "
        "the explicit route with the static predictor (solver.predictor); "
        "'full': load to failure (explicit, with friction and contact after breakage); "
        "'moduli': elastic moduli only, by the static solve of the intact bond network; 'sequential_linear': "
        "the elastic-brittle part without time stepping, one linear solve per bond break (initiation, "
        "Σ_init; no friction or contact; stops at failure or max_breaks); 'implicit': load to failure "
        "without time stepping, each quasi-static state by Newton's method (a damped relaxation where Newton "
        "finds none), breaks event by event, friction and contact of broken bonds kept (small strain; "
        "engine/implicit.py). Allowed: 'auto', 'full', "
        "'moduli', 'sequential_linear', 'implicit'.",
        json_schema_extra={"allowed": "'auto', 'full', 'moduli', 'sequential_linear', 'implicit'"})
    max_breaks: int = _f(config.MAX_BREAKS, 1, 1_000_000,
                         doc="mode 'sequential_linear': largest number of bond-break events per direction "
                             "(one linear solve each).")
    max_steps: int | None = _f(None, 1, 10**10, doc="Cap on time steps per direction (mode 'implicit': on "
                                                  "linear solves; null: none).")
    strain_increment: float = _f(config.IMPLICIT_STRAIN_INCREMENT, 1e-8, 1e-2,
                                 doc="mode 'implicit': largest imposed strain step between two solved states "
                                     "(breaks are located exactly inside a step; friction and contact changes "
                                     "are resolved at this step).")
    breaks_per_solve: int = _f(config.BREAKS_PER_SOLVE, 1, 10_000,
                               doc="mode 'implicit': bonds broken at once inside an avalanche (1: event by event, "
                                   "the most overstressed bond, then a new equilibrium).")
    equilibrium_tolerance: float = _f(config.EQUILIBRIUM_TOLERANCE, 1e-12, 1e-2,
                                      doc="mode 'implicit': largest residual force (moment) on a particle over the "
                                          "largest bond force (moment) at an accepted state.")
    arrest_strain_fraction: float | None = _f(
        config.ARREST_STRAIN_FRACTION, 0.05, 100.0,
        doc="Crack arrest: after the peak, a direction ends once no bond broke while the "
        "imposed strain grew by this multiple of the strain at the peak (the broken-bond count has capped: "
        "regime 1 keeps a frictional residual stress); null: load until the stress falls below 5 % of the "
        "peak or max_strain.")
    elastic_check: Literal["static", "none"] = Field(
        "static", description="mode 'full': 'static' also solves the intact bond network once (the moduli "
        "route) and reports the explicit moduli's error against it (summary E_x_static, E_y_static, "
        "elastic_route_error; one static solve more, docs/benchmarks.md); 'none' skips it. Allowed: "
        "'static', 'none'.", json_schema_extra={"allowed": "'static', 'none'"})
    predictor: Literal["auto", "static", "none"] = Field(
        "auto", description="Explicit route: 'static' moves each particle with every strain increment along "
        "the linear static solve's fluctuation per unit strain (engine/predictor.py), so that the time stepping "
        "relaxes only what the linear network does not know (breaks, contacts, friction); the quasi-static "
        "limit is unchanged and the loading reaches it in fewer steps (docs/benchmarks.md); 'none': the affine "
        "move only (the paper's loading); 'auto' (default): 'static' where solver.mode is 'auto', 'none' where "
        "it is 'full' (the paper's reference). Allowed: 'auto', 'static', 'none'.",
        json_schema_extra={"allowed": "'auto', 'static', 'none'"})
    strain_step_max: float = _f(config.STRAIN_STEP_MAX, 1e-10, 1e-4,
                                doc="Largest imposed strain increment per time step (the strain rate cap of the "
                                    "Eq 8 controller, which adapts below it).")


# ---- the spec ---------------------------------------------------------------------------------
class Spec(_Model):
    """One simulation: a scene, its two materials, the loading, the mesh and the solver controls."""

    name: str = Field(..., min_length=1, max_length=200,
                      description="Name of the scene. Allowed: 1 to 200 characters.",
                      json_schema_extra={"allowed": "1 to 200 characters"})
    geometry: Geometry = Field(default_factory=BrickAndMortar)
    tablet: Material = Field(default_factory=Material)
    interface: InterfaceMaterial = Field(default_factory=InterfaceMaterial)
    friction: float = _f(config.DEFAULT_FRICTION, 0.0, 2.0, doc="Coulomb friction μ of broken bonds (Sec. 2.2).")
    contact: Contact = Field(default_factory=Contact)
    loading: Loading = Field(default_factory=Loading)
    discretization: Discretization = Field(default_factory=Discretization)
    solver: Solver = Field(default_factory=Solver)

    @model_validator(mode="before")
    @classmethod
    def _geometry_type_default(cls, data: Any) -> Any:
        # `type` defaults to brick_and_mortar, like the whole geometry does.
        if isinstance(data, dict) and isinstance(data.get("geometry"), dict) and "type" not in data["geometry"]:
            data = {**data, "geometry": {"type": "brick_and_mortar", **data["geometry"]}}
        return data

    @model_validator(mode="after")
    def _contact_on_route(self) -> Spec:
        # the implicit route has some contact laws only; the sequential-linear and static routes
        # have no contact at all, so a contact law is no error there
        unsupported = self.contact.implicit_unsupported()
        if self.solver.mode == "implicit" and unsupported:
            name, value = next(iter(unsupported.items()))
            raise _FieldError(f"contact.{name}", value,
                              f"contact.{name} = {value!r}: solver.mode = 'implicit' does not have this contact "
                              f"law; allowed there: contact.{name} = {config.IMPLICIT_CONTACT_LAW[name]!r} "
                              "(or solver.mode = 'full' or 'auto' for this law)")
        return self

    @model_validator(mode="after")
    def _sequential_lateral(self) -> Spec:
        # the sequential-linear route holds the lateral strains at 0 (the RVE's Sec. 3.2 loading):
        # 'free' and 'free_3d' (and 'auto' on bulk, which means free) are refused there
        lateral = self.loading.lateral
        if lateral == "auto":  # engine.loading.kernel_lateral: 'fixed' on this route for brick_and_mortar
            lateral = "free" if isinstance(self.geometry, Bulk) else "fixed"
        if self.solver.mode == "sequential_linear" and lateral != "fixed":
            raise _FieldError("loading.lateral", self.loading.lateral,
                              f"loading.lateral = {self.loading.lateral!r} means free lateral faces here; "
                              "solver.mode = 'sequential_linear' holds the lateral strains at 0: allowed "
                              "loading.lateral = 'fixed' (or 'auto' on a brick_and_mortar scene)")
        return self

    @model_validator(mode="after")
    def _scene(self) -> Spec:
        from engine import rve  # light: math only at import time

        d = self.discretization
        g = self.geometry
        if isinstance(g, BrickAndMortar):
            ratio = self.interface.young_modulus / self.tablet.young_modulus
            lo, hi = MODULUS_RATIO_RANGE
            if not lo <= ratio <= hi:
                raise _FieldError("interface.young_modulus", self.interface.young_modulus,
                                  f"interface.young_modulus = {self.interface.young_modulus:g} Pa gives "
                                  f"E_i/E_t = {ratio:.3g}; allowed E_i/E_t in {_range_text(lo, hi)}")
            size = rve.rve_sizing(g.aspect_ratio, g.tablet_fraction, g.thickness_layers, d.particles,
                                  overlap_ratio=g.overlap_ratio, dispersion=d.radius_dispersion,
                                  gap_width_t=g.end_gap_width)
            if size.interface_thickness_d < MIN_INTERFACE_DIAMETERS:
                need = rve.min_particles_for_interface(g.aspect_ratio, g.tablet_fraction, g.thickness_layers,
                                                       dispersion=d.radius_dispersion)
                raise _FieldError(
                    "discretization.particles", d.particles,
                    f"discretization.particles = {d.particles} resolves the interface by only "
                    f"{size.interface_thickness_d:.2f} particle diameters (tablet_fraction = "
                    f"{g.tablet_fraction:g}, aspect_ratio = {g.aspect_ratio:g}, thickness_layers = "
                    f"{g.thickness_layers}); at least {MIN_INTERFACE_DIAMETERS:g} diameter is required: "
                    f"use particles >= {need} or a smaller tablet_fraction")
            if size.tablet_thickness_d < MIN_INTERFACE_DIAMETERS:
                raise _FieldError("geometry.tablet_fraction", g.tablet_fraction,
                                  f"geometry.tablet_fraction = {g.tablet_fraction:g} makes the tablets "
                                  f"{size.tablet_thickness_d:.2f} particle diameters thick; at least "
                                  f"{MIN_INTERFACE_DIAMETERS:g} is required (raise tablet_fraction or particles)")
            need_overlap = size.gap_width_d + 2.0
            if g.end_gap_width is not None and size.gap_width_d < 1.0:  # below a diameter bonds could span it
                raise _FieldError("geometry.end_gap_width", g.end_gap_width,
                                  f"geometry.end_gap_width = {g.end_gap_width:g} t is "
                                  f"{size.gap_width_d:.2f} particle diameters at discretization.particles = "
                                  f"{d.particles}; at least 1 diameter "
                                  f"({1.0 / size.tablet_thickness_d:.3g} t) is required: raise it or the particles")
            if size.overlap_length_d < need_overlap:
                raise _FieldError("geometry.overlap_ratio", g.overlap_ratio,
                                  f"geometry.overlap_ratio = {g.overlap_ratio:g} gives an overlap L0 = "
                                  f"{size.overlap_length_d:.2f} particle diameters; at least "
                                  f"{need_overlap:g} (end gap plus one diameter of tablet) is required: "
                                  f"raise overlap_ratio, aspect_ratio or particles")
            box = size.box_d
        else:
            box = rve.bulk_box_diameters(g.box_aspect, d.particles, dispersion=d.radius_dispersion)
        least = rve.min_box_diameters(d.interaction_range, d.radius_dispersion)
        if min(box) <= least:
            raise _FieldError("discretization.particles", d.particles,
                              f"discretization.particles = {d.particles} gives a cell side of "
                              f"{min(box):.2f} particle diameters; minimum-image bonding needs every side > "
                              f"{least:.2f} diameters (2κ(1 + δ)): use more particles or a less elongated box")
        return self


# ---- studies ----------------------------------------------------------------------------------
class StudySpec(Spec):
    """A spec plus `sweep`: {"dotted.path": [values...]}, expanded into the product of the lists."""

    sweep: dict[str, list[Any]] = Field(
        default_factory=dict,
        description=f"Dotted spec paths to lists of values; the product is at most {MAX_STUDY_JOBS} jobs. "
                    f"Allowed: non-empty lists, product <= {MAX_STUDY_JOBS}.",
        json_schema_extra={"allowed": f"non-empty lists, product <= {MAX_STUDY_JOBS}"})

    @field_validator("sweep")
    @classmethod
    def _sweep(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        total = 1
        for path, values in v.items():
            if path == "sweep" or path.startswith("sweep."):
                raise _FieldError(path, values, f"sweep path {path!r} is not a spec field")
            if not _path_exists(path):
                raise _FieldError(path, values, f"sweep path {path!r} is not a field of the spec")
            if len(values) == 0:
                raise _FieldError(path, values, f"sweep.{path} = [] is empty; allowed: a non-empty list")
            total *= len(values)
        if total > MAX_STUDY_JOBS:
            raise _FieldError("", {k: len(x) for k, x in v.items()},
                              f"sweep expands to {total} jobs; allowed: at most {MAX_STUDY_JOBS}")
        return v


def _path_exists(path: str) -> bool:
    """Whether a dotted path names a field of Spec (either geometry variant)."""
    models: list[type[BaseModel]] = [Spec]
    for part in path.split("."):
        nxt: list[type[BaseModel]] = []
        found = False
        for m in models:
            if part in m.model_fields:
                found = True
                ann = m.model_fields[part].annotation
                for cand in (BrickAndMortar, Bulk, Material, InterfaceMaterial, Loading, Discretization, Solver):
                    if ann is cand or (part == "geometry" and cand in (BrickAndMortar, Bulk)):
                        nxt.append(cand)
        if not found:
            return False
        models = nxt
    return True


# ---- validation entry points --------------------------------------------------------------------
_KIND_TEXT = {"extra_forbidden": "is not a known field", "missing": "is required",
              "finite_number": "must be a finite number (NaN and infinities are rejected)"}


def _field_info(loc: tuple[Any, ...], root: type[BaseModel]) -> Any:
    """The FieldInfo at a pydantic error location (discriminator tags skipped), or None."""
    model: Any = root
    info = None
    for part in loc:
        if not isinstance(part, str) or model is None:
            continue
        if part in ("brick_and_mortar", "bulk") and info is not None and info.annotation is not None:
            model = BrickAndMortar if part == "brick_and_mortar" else Bulk
            continue
        fields = getattr(model, "model_fields", None)
        if not fields or part not in fields:
            return None
        info = fields[part]
        model = None
        ann = info.annotation
        for cand in (BrickAndMortar, Bulk, Material, InterfaceMaterial, Loading, Discretization, Solver):
            if ann is cand:
                model = cand
        if part == "geometry":
            model = Spec  # placeholder: the next part is the discriminator tag
    return info


def _convert(exc: ValidationError, root: type[BaseModel], prefix: str = "") -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for err in exc.errors(include_url=False):
        loc = tuple(p for p in err["loc"] if p not in ("brick_and_mortar", "bulk"))
        path = ".".join(str(p) for p in loc)
        value = err.get("input")
        ctx_err = (err.get("ctx") or {}).get("error")
        if isinstance(ctx_err, _FieldError):
            sub = ctx_err.field
            if sub and not (path == sub or path.endswith("." + sub)):
                full = f"{path}.{sub}" if path else sub
            else:
                full = path
            full = prefix + full
            message = ctx_err.message
            if not message:
                info = _field_info(tuple(err["loc"]), root)
                allowed = (info.json_schema_extra or {}).get("allowed") if info is not None else None
                message = f"{full} = {ctx_err.value!r} is outside the allowed range: {allowed}"
            elif sub and message.startswith(sub + " ") and full != sub:
                message = full + message[len(sub):]
            elif not message.startswith(full):
                message = f"{full}: {message}"
            out.append({"field": full, "value": ctx_err.value, "message": message})
            continue
        full = prefix + path
        info = _field_info(tuple(err["loc"]), root)
        allowed = None
        if info is not None and isinstance(info.json_schema_extra, dict):
            allowed = info.json_schema_extra.get("allowed")
        kind = err["type"]
        if kind == "extra_forbidden":
            message = f"{full} = {value!r} is not a known field"
        elif kind == "missing":
            message = f"{full} is required" + (f"; allowed: {allowed}" if allowed else "")
        elif kind == "union_tag_invalid" or kind == "union_tag_not_found":
            message = f"{full}.type = {value.get('type') if isinstance(value, dict) else value!r} is not " \
                      "a known geometry; allowed: 'brick_and_mortar', 'bulk'"
            full = f"{full}.type"
        else:
            detail = _KIND_TEXT.get(kind, err["msg"])
            message = f"{full} = {value!r}: {detail}" + (f"; allowed range: {allowed}" if allowed else "")
        out.append({"field": full, "value": value, "message": message})
    return out


def validate_spec(data: dict[str, Any] | Spec) -> Spec:
    """Validate a spec dict (defaults filled); raise `SpecError` naming every bad field."""
    if isinstance(data, Spec) and not isinstance(data, StudySpec):
        return data
    if not isinstance(data, dict):
        raise SpecError([{"field": "", "value": repr(type(data)), "message": "a spec must be a JSON object"}])
    if "sweep" in data:
        raise SpecError([{"field": "sweep", "value": data["sweep"],
                          "message": "sweep = ... belongs to a study (POST /studies), not to a single spec"}])
    try:
        return Spec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(_convert(exc, Spec)) from None


def validate_study(data: dict[str, Any] | StudySpec) -> StudySpec:
    """Validate a study: a spec plus `sweep`. Each expanded spec is validated too (errors prefixed
    with the swept values)."""
    if isinstance(data, StudySpec):
        study = data
    else:
        if not isinstance(data, dict):
            raise SpecError([{"field": "", "value": repr(type(data)), "message": "a study must be a JSON object"}])
        try:
            study = StudySpec.model_validate(data)
        except ValidationError as exc:
            raise SpecError(_convert(exc, StudySpec)) from None
    expand_study(study)  # raises SpecError if a combination is invalid
    return study


def _set_path(d: dict[str, Any], path: str, value: Any) -> None:
    parts = path.split(".")
    for p in parts[:-1]:
        d = d.setdefault(p, {})
    d[parts[-1]] = value


def expand_study(study: StudySpec | dict[str, Any]) -> list[Spec]:
    """The product of the sweep lists, one validated Spec each (the sweep's key order, last fastest)."""
    if isinstance(study, dict):
        study = validate_study(study)
    base = study.model_dump(mode="json", exclude={"sweep"})
    keys = list(study.sweep)
    specs: list[Spec] = []
    errors: list[dict[str, Any]] = []
    for combo in itertools.product(*(study.sweep[k] for k in keys)):
        data = copy.deepcopy(base)
        for k, v in zip(keys, combo, strict=True):
            if k == "geometry.type":  # a new type starts from that type's defaults
                data["geometry"] = {"type": v}
            else:
                _set_path(data, k, v)
        try:
            specs.append(Spec.model_validate(data))
        except ValidationError as exc:
            label = ", ".join(f"{k}={v!r}" for k, v in zip(keys, combo, strict=True))
            for e in _convert(exc, Spec):
                e["message"] = f"sweep point ({label}): {e['message']}"
                errors.append(e)
    if errors:
        raise SpecError(errors)
    return specs


def canonical_json(spec: Spec | dict[str, Any]) -> str:
    """The spec as JSON with defaults filled, keys sorted, no whitespace (hash input)."""
    model = validate_study(spec) if isinstance(spec, dict) and "sweep" in spec else (
        validate_spec(spec) if isinstance(spec, dict) else spec)
    return json.dumps(model.model_dump(mode="json"), sort_keys=True, separators=(",", ":"), allow_nan=False)


def spec_hash(spec: Spec | dict[str, Any], engine_version: str, include_name: bool = True) -> str:
    """sha256 hex digest of the canonical JSON and the engine version: equal specs, equal hash.

    The name is part of the spec, so by default two specs that differ only by name hash apart;
    `include_name=False` hashes the physics alone (to reuse a result under another name).
    """
    data = json.loads(canonical_json(spec))
    if not include_name:
        data.pop("name", None)
    payload = json.dumps({"engine_version": str(engine_version), "spec": data},
                         sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(payload.encode("utf-8")).hexdigest()


def spec_json_schema() -> dict[str, Any]:
    """JSON schema of the spec (with each field's `allowed` range) for the API and the dashboard."""
    return Spec.model_json_schema()
