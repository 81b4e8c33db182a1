"""engine.spec: defaults, range errors that name field, value and range, studies, hashing."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys

import pytest

from engine.spec import (
    MAX_STUDY_JOBS,
    Spec,
    SpecError,
    canonical_json,
    expand_study,
    spec_hash,
    validate_spec,
    validate_study,
)

EXAMPLE = {  # DESIGN.md's example, verbatim
    "name": "nacre-like alumina",
    "geometry": {"type": "brick_and_mortar", "aspect_ratio": 14, "overlap_ratio": 0.25,
                 "tablet_fraction": 0.90, "thickness_layers": 4},
    "tablet": {"young_modulus": 4.0e11, "poisson_ratio": 0.2, "strength": 5.3e9},
    "interface": {"young_modulus": 4.0e10, "poisson_ratio": 0.2, "strength": 5.3e8},
    "friction": 0.5,
    "loading": {"directions": ["axial", "transverse"], "max_strain": None},
    "discretization": {"particles": 20000, "seed": 1, "interaction_range": 1.075, "radius_dispersion": 0.05},
    "solver": {"kinetic_energy_tolerance": 1e-7},
}


def errors_of(data):
    with pytest.raises(SpecError) as info:
        validate_spec(data)
    assert info.value.errors, "SpecError without errors"
    return info.value.errors


def test_defaults_are_the_design_example():
    """Every default is DESIGN.md's example, except the Eq 8 tolerance: the example asks for the
    paper's 1e-7, the default is 1e-6 (issue 8: within 2 % of 1e-7 at 5x fewer steps)."""
    full = validate_spec({"name": "nacre-like alumina"})
    example = validate_spec(EXAMPLE)
    assert full.solver.kinetic_energy_tolerance == 1e-6 and example.solver.kinetic_energy_tolerance == 1e-7
    assert full == validate_spec({**EXAMPLE, "solver": {}})
    assert isinstance(full, Spec)
    assert full.geometry.type == "brick_and_mortar"
    assert full.interface.young_modulus == 4.0e10 and full.solver.init_broken_bonds == 50


def test_partial_interface_is_completed_with_interface_defaults():
    spec = validate_spec({"name": "x", "interface": {"strength": 2e8}})
    assert spec.interface.young_modulus == 4.0e10 and spec.interface.strength == 2e8
    assert validate_spec({"name": "x", "tablet": {"strength": 4e9}}).tablet.young_modulus == 4.0e11


def test_json_schema_lists_allowed_ranges():
    from engine.spec import spec_json_schema

    text = json.dumps(spec_json_schema())
    assert '"allowed": "(0, 0.5]"' in text and "reachable" in text


def test_geometry_without_type_is_brick_and_mortar_and_bulk_defaults():
    assert validate_spec({"name": "a", "geometry": {"aspect_ratio": 10}}).geometry.type == "brick_and_mortar"
    bulk = validate_spec({"name": "b", "geometry": {"type": "bulk"}, "discretization": {"particles": 7000}})
    assert bulk.geometry.box_aspect == [10.0, 1.0, 1.0]


def test_name_is_required():
    (err,) = errors_of({})
    assert err["field"] == "name"


@pytest.mark.parametrize("path,value,range_text", [
    ("geometry.aspect_ratio", 0.5, "[1, 100]"),
    ("geometry.overlap_ratio", 0.0, "(0, 0.5]"),
    ("geometry.overlap_ratio", 0.6, "(0, 0.5]"),
    ("geometry.tablet_fraction", 1.0, "(0, 1)"),
    ("geometry.tablet_fraction", 0.0, "(0, 1)"),
    ("geometry.thickness_layers", 2, "[3, 32]"),
    ("geometry.end_gap_width", 0.0, "(0, 2]"),
    ("geometry.end_gap_width", 2.5, "(0, 2]"),
    ("tablet.young_modulus", 1.0, "[1e+06, 1e+13]"),
    ("tablet.poisson_ratio", 0.33, "[0, 0.3]"),
    ("interface.poisson_ratio", -0.1, "[0, 0.3]"),
    ("interface.strength", 10.0, "[1000, 1e+12]"),
    ("friction", 3.0, "[0, 2]"),
    ("loading.max_strain", 0.0, "(0, 1]"),
    ("discretization.particles", 50, "[100, 2000000]"),
    ("discretization.seed", -1, "[0, 2147483647]"),
    ("discretization.interaction_range", 1.5, "[1, 1.25]"),
    ("discretization.radius_dispersion", 0.5, "[0, 0.3]"),
    ("solver.kinetic_energy_tolerance", 1.0, "[1e-12, 0.001]"),
    ("solver.time_step_factor", 1.0, "[0.01, 0.95]"),
    ("solver.init_broken_bonds", 0, "[1, 1000000]"),
])
def test_range_errors_name_field_value_and_range(path, value, range_text):
    data = copy.deepcopy(EXAMPLE)
    section, _, key = path.rpartition(".")
    (data[section] if section else data)[key] = value
    errs = errors_of(data)
    assert [e["field"] for e in errs] == [path]
    msg = errs[0]["message"]
    assert path in msg and repr(value) in msg and range_text in msg, msg
    assert errs[0]["value"] == value


def test_poisson_error_names_the_reachable_range():
    msg = errors_of({"name": "x", "tablet": {"poisson_ratio": 0.34}})[0]["message"]
    assert "reachable" in msg and "[0, 0.3]" in msg


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_rejected(bad):
    (err,) = errors_of({"name": "x", "tablet": {"young_modulus": bad}})
    assert err["field"] == "tablet.young_modulus" and "finite" in err["message"]
    (err,) = errors_of({"name": "x", "loading": {"max_strain": bad}})
    assert err["field"] == "loading.max_strain"


def test_nan_from_json_text_rejected():
    data = json.loads('{"name": "x", "friction": NaN}')
    assert errors_of(data)[0]["field"] == "friction"


@pytest.mark.parametrize("data,field", [
    ({"name": "x", "colour": "red"}, "colour"),
    ({"name": "x", "tablet": {"hardness": 1.0}}, "tablet.hardness"),
    ({"name": "x", "geometry": {"type": "bulk", "aspect_ratio": 3}}, "geometry.aspect_ratio"),
    ({"name": "x", "solver": {"tolerance": 1e-7}}, "solver.tolerance"),
])
def test_unknown_fields_rejected(data, field):
    errs = errors_of(data)
    assert errs[0]["field"] == field and "not a known field" in errs[0]["message"]


@pytest.mark.parametrize("data,field", [
    ({"name": "x", "friction": True}, "friction"),
    ({"name": "x", "discretization": {"seed": False}}, "discretization.seed"),
    ({"name": "x", "geometry": {"type": "bulk", "box_aspect": [True, 1, 1]}}, "geometry.box_aspect"),
])
def test_booleans_are_not_numbers(data, field):
    (err,) = errors_of(data)
    assert err["field"] == field and "boolean" in err["message"]


def test_unknown_direction_and_geometry_type():
    (err,) = errors_of({"name": "x", "loading": {"directions": ["shear"]}})
    assert err["field"].startswith("loading.directions") and "'shear'" in err["message"]
    (err,) = errors_of({"name": "x", "loading": {"directions": ["axial", "axial"]}})
    assert err["field"] == "loading.directions"
    (err,) = errors_of({"name": "x", "geometry": {"type": "honeycomb"}})
    assert err["field"] == "geometry.type" and "'honeycomb'" in err["message"]


def test_too_thin_interface_rejected_with_the_particles_needed():
    # 2,000 particles at φ = 0.9, ρ = 14, 4 layers: the interface is ~0.4 diameter thick.
    (err,) = errors_of({"name": "x", "discretization": {"particles": 2000}})
    assert err["field"] == "discretization.particles" and "2000" in err["message"]
    assert "particles >=" in err["message"]
    # 20,000 (the paper's resolution) passes: ~1.3 diameters (PHYSICS.md).
    validate_spec({"name": "x"})


def test_cross_field_limits():
    (err,) = errors_of({"name": "x", "tablet": {"strength": 2e11}})  # Σ/E = 0.5 > 0.25
    assert err["field"] == "tablet.strength" and "0.25" in err["message"]
    (err,) = errors_of({"name": "x", "interface": {"young_modulus": 1e7, "strength": 1e5}})  # E_i/E_t 2.5e-5
    assert err["field"] == "interface.young_modulus" and "E_i/E_t" in err["message"]
    (err,) = errors_of({"name": "x", "geometry": {"overlap_ratio": 0.01}})  # overlap < 3 diameters
    assert err["field"] == "geometry.overlap_ratio"
    # a fixed end gap under one particle diameter at this resolution (t is ~12 diameters at 20,000)
    (err,) = errors_of({"name": "x", "geometry": {"end_gap_width": 0.02}})
    assert err["field"] == "geometry.end_gap_width" and "at least 1 diameter" in err["message"]
    validate_spec({"name": "x", "geometry": {"end_gap_width": 0.2}})  # ~2.4 diameters: accepted
    (err,) = errors_of({"name": "x", "geometry": {"type": "bulk", "box_aspect": [100, 1, 1]},
                        "discretization": {"particles": 1000}})  # y, z sides under 2 diameters
    assert err["field"] == "discretization.particles"
    (err,) = errors_of({"name": "x", "geometry": {"type": "bulk", "box_aspect": [10, 1, 0]}})
    assert err["field"] == "geometry.box_aspect" and "[0.01, 100]" in err["message"]


def test_study_expansion_count_and_values():
    study = validate_study({**EXAMPLE, "sweep": {"interface.strength": [5e7, 2e8, 1.3e9, 4e9],
                                                  "discretization.seed": [1, 2, 3]}})
    specs = expand_study(study)
    assert len(specs) == 12
    assert {(s.interface.strength, s.discretization.seed) for s in specs} == {
        (a, b) for a in (5e7, 2e8, 1.3e9, 4e9) for b in (1, 2, 3)}
    assert len({spec_hash(s, "0") for s in specs}) == 12
    assert len(expand_study({"name": "x"})) == 1  # no sweep: the spec itself


def test_study_errors():
    with pytest.raises(SpecError) as info:
        validate_study({"name": "x", "sweep": {"interface.strenght": [1e8]}})
    assert info.value.errors[0]["field"] == "sweep.interface.strenght"
    with pytest.raises(SpecError) as info:
        validate_study({"name": "x", "sweep": {"discretization.seed": list(range(MAX_STUDY_JOBS + 1))}})
    assert info.value.errors[0]["field"] == "sweep" and str(MAX_STUDY_JOBS) in info.value.errors[0]["message"]
    with pytest.raises(SpecError) as info:  # a swept value out of range names the field and the point
        validate_study({"name": "x", "sweep": {"friction": [0.5, 5.0]}})
    err = info.value.errors[0]
    assert err["field"] == "friction" and "friction=5.0" in err["message"] and "[0, 2]" in err["message"]
    with pytest.raises(SpecError):
        validate_spec({"name": "x", "sweep": {"friction": [0.1]}})  # a single spec has no sweep


def test_hash_stable_under_key_order_and_defaults():
    a = spec_hash(EXAMPLE, "0.1.0")
    reordered = json.loads(json.dumps(EXAMPLE, sort_keys=True))
    reordered = {k: reordered[k] for k in reversed(list(reordered))}
    assert spec_hash(reordered, "0.1.0") == a
    # defaults filled before hashing
    assert spec_hash({"name": "nacre-like alumina", "solver": {"kinetic_energy_tolerance": 1e-7}}, "0.1.0") == a
    assert spec_hash(validate_spec(EXAMPLE), "0.1.0") == a
    assert canonical_json(EXAMPLE) == canonical_json(validate_spec(reordered))
    assert spec_hash(EXAMPLE, "0.2.0") != a
    renamed = {**EXAMPLE, "name": "other"}
    assert spec_hash(renamed, "0.1.0") != a
    assert spec_hash(renamed, "0.1.0", include_name=False) == spec_hash(EXAMPLE, "0.1.0", include_name=False)


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def test_hash_changes_with_any_value():
    base = validate_spec(EXAMPLE).model_dump(mode="json")
    h0 = spec_hash(base, "0")
    seen = {h0}
    for path, value in _leaves(base):
        if path == "geometry.type":
            continue
        changed = copy.deepcopy(base)
        node = changed
        *parents, key = path.split(".")
        for p in parents:
            node = node[p]
        if isinstance(value, bool) or value is None:
            node[key] = {"loading.max_strain": 0.1, "solver.max_steps": 1000, "geometry.end_gap_width": 0.2,
                         "solver.peak_kinetic_energy_tolerance": 3e-7}[path]
        elif isinstance(value, str):
            node[key] = {"name": "other", "loading.lateral": "free", "solver.mode": "moduli",
                         "solver.elastic_check": "none", "contact.moment": "none", "contact.bending_history": "reset",
                         "contact.normal_reference": "radii_sum", "contact.tangential": "mindlin",
                         "solver.predictor": "none"}[path]
        elif isinstance(value, list):
            node[key] = ["axial"]
        elif isinstance(value, int):
            node[key] = value + 1
        else:
            node[key] = value * 0.99
        h = spec_hash(changed, "0")
        assert h not in seen, path
        seen.add(h)


def test_spec_module_is_light():
    code = ("import sys, engine.spec as s; s.validate_spec({'name': 'x'}); "
            "print('numba' in sys.modules, 'numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_solver_strain_step_default_is_the_engine_default() -> None:
    """engine.spec stays import-light, so the default is written twice: they must agree."""
    from engine import config
    from engine.spec import Solver

    assert Solver().strain_step_max == config.STRAIN_STEP_MAX
    assert Solver().arrest_strain_fraction == config.ARREST_STRAIN_FRACTION
    assert Solver().damping == config.DEFAULT_DAMPING


@pytest.mark.parametrize("path,value,particles,field", [
    # the open ends of the ranges at the last representable float: the scene check must name a field
    # (the API fuzz found 5e-324 underflowing the RVE sizing to a division by zero)
    ("geometry.tablet_fraction", 5e-324, 100, "geometry.tablet_fraction"),
    ("geometry.tablet_fraction", math.nextafter(1.0, 0.0), 100, "discretization.particles"),
    ("geometry.overlap_ratio", 5e-324, 20000, "geometry.overlap_ratio"),
    ("geometry.end_gap_width", 5e-324, 20000, "geometry.end_gap_width"),
])
def test_smallest_floats_at_open_bounds_give_field_errors(path, value, particles, field):
    data = copy.deepcopy(EXAMPLE)
    data["discretization"]["particles"] = particles
    section, _, key = path.rpartition(".")
    data[section][key] = value
    errs = errors_of(data)
    assert [e["field"] for e in errs] == [field], errs
