// The spec of DESIGN.md as form fields: display units a materials scientist uses (GPa, MPa, %),
// converted to the SI units of the API. Ranges and defaults mirror engine/spec.py; at start-up they
// are refreshed from the API's OpenAPI schema (refreshFromSchema), so the form follows the models.

export const GPA = 1e9;
export const MPA = 1e6;

// kind: "number" | "int" | "select" | "directions" | "triple" | "text"
// scale: SI value = display value × scale. lo/hi in SI; loOpen/hiOpen for open bounds.
// only: "brick_and_mortar" | "bulk" shows the field for that geometry only.
export const FIELDS = [
  { group: "Scene", path: "name", label: "Name", kind: "text", def: "nacre-like alumina", allowed: "1 to 200 characters" },
  { group: "Geometry", path: "geometry.type", label: "Geometry", kind: "select",
    options: [["brick_and_mortar", "brick and mortar RVE (Fig. 5)"], ["bulk", "bulk, one phase (calibration)"]],
    def: "brick_and_mortar" },
  { group: "Geometry", path: "geometry.aspect_ratio", label: "Aspect ratio ρ = L/t", sym: "ρ", kind: "number",
    lo: 1, hi: 100, def: 14, only: "brick_and_mortar" },
  { group: "Geometry", path: "geometry.overlap_ratio", label: "Overlap ratio k = L0/L", sym: "k", kind: "number",
    lo: 0, hi: 0.5, loOpen: true, def: 0.25, only: "brick_and_mortar", help: "ρ0 = kρ" },
  { group: "Geometry", path: "geometry.tablet_fraction", label: "Tablet fraction φ = t/(t + t_i)", sym: "φ",
    kind: "number", lo: 0, hi: 1, loOpen: true, hiOpen: true, def: 0.9, only: "brick_and_mortar" },
  { group: "Geometry", path: "geometry.thickness_layers", label: "Particle layers through z", kind: "int",
    lo: 3, hi: 32, def: 4, only: "brick_and_mortar" },
  { group: "Geometry", path: "geometry.end_gap_width", label: "End gap width g/t", kind: "number",
    lo: 0, hi: 2, loOpen: true, def: null, nullable: true, placeholder: "one particle diameter",
    only: "brick_and_mortar", advanced: true, help: "fixes the gap at every resolution (≥ 1 diameter)" },
  { group: "Geometry", path: "geometry.box_aspect", label: "Box aspect x, y, z", kind: "triple",
    def: [10, 1, 1], only: "bulk", allowed: "3 numbers in [0.01, 100]" },
  { group: "Tablet", path: "tablet.young_modulus", label: "Young's modulus E_t", sym: "E_t", kind: "number",
    unit: "GPa", scale: GPA, lo: 1e6, hi: 1e13, def: 4.0e11 },
  { group: "Tablet", path: "tablet.poisson_ratio", label: "Poisson's ratio ν_t", sym: "ν_t", kind: "number",
    lo: 0, hi: 0.3, def: 0.2 },
  { group: "Tablet", path: "tablet.strength", label: "Strength Σ_t", sym: "Σ_t", kind: "number", unit: "MPa",
    scale: MPA, lo: 1e3, hi: 1e12, def: 5.3e9, help: "Σ_t/E_t ≤ 0.25" },
  { group: "Interface", path: "interface.young_modulus", label: "Young's modulus E_i", sym: "E_i", kind: "number",
    unit: "GPa", scale: GPA, lo: 1e6, hi: 1e13, def: 4.0e10, only: "brick_and_mortar",
    help: "E_i/E_t in [1e-4, 10]" },
  { group: "Interface", path: "interface.poisson_ratio", label: "Poisson's ratio ν_i", sym: "ν_i", kind: "number",
    lo: 0, hi: 0.3, def: 0.2, only: "brick_and_mortar" },
  { group: "Interface", path: "interface.strength", label: "Strength Σ_i", sym: "Σ_i", kind: "number",
    unit: "MPa", scale: MPA, lo: 1e3, hi: 1e12, def: 5.3e8, only: "brick_and_mortar", help: "Σ_i/E_i ≤ 0.25" },
  { group: "Loading", path: "friction", label: "Friction μ of broken bonds", sym: "μ", kind: "number",
    lo: 0, hi: 2, def: 0.5 },
  { group: "Loading", path: "loading.directions", label: "Directions", kind: "directions",
    def: ["axial", "transverse"], allowed: "axial (x, along the tablets) and/or transverse (y)" },
  { group: "Loading", path: "loading.max_strain", label: "Max strain", kind: "number", unit: "%", scale: 0.01,
    lo: 0, hi: 1, loOpen: true, def: null, nullable: true, placeholder: "until failure" },
  { group: "Discretization", path: "discretization.particles", label: "Particles n", sym: "n", kind: "int",
    lo: 100, hi: 2000000, def: 20000 },
  { group: "Discretization", path: "discretization.seed", label: "Packing seed", kind: "int", lo: 0,
    hi: 2147483647, def: 1 },
  { group: "Discretization", path: "discretization.interaction_range", label: "Interaction range κ", sym: "κ",
    kind: "number", lo: 1, hi: 1.25, def: 1.075, advanced: true },
  { group: "Discretization", path: "discretization.radius_dispersion", label: "Radius dispersion δ", sym: "δ",
    kind: "number", lo: 0, hi: 0.3, def: 0.05, advanced: true },
  { group: "Solver", path: "solver.mode", label: "Mode", kind: "select",
    options: [["auto", "auto: the cheapest route for what the spec asks"], ["full", "full: explicit, load to failure"],
              ["moduli", "moduli only (static solve)"],
              ["sequential_linear", "initiation (sequential linear, no time stepping)"]], def: "auto" },
  { group: "Solver", path: "solver.kinetic_energy_tolerance", label: "Kinetic energy tolerance Ẽ", kind: "number",
    lo: 1e-12, hi: 1e-3, def: 1e-6, advanced: true },
  { group: "Solver", path: "solver.time_step_factor", label: "Time step factor", kind: "number", lo: 0.01,
    hi: 0.95, def: 0.5, advanced: true },
  { group: "Solver", path: "solver.damping", label: "Damping", kind: "number", lo: 0, hi: 1, def: 0.7,
    advanced: true },
  { group: "Solver", path: "solver.particle_density", label: "Particle density", kind: "number", unit: "kg/m³",
    lo: 1, hi: 1e5, def: 3950, advanced: true },
  { group: "Solver", path: "solver.max_breaks", label: "Max bond breaks (sequential linear)", kind: "int", lo: 1,
    hi: 1000000, def: 1000, advanced: true },
  { group: "Solver", path: "solver.init_broken_bonds", label: "N of Σ_init (broken bonds)", kind: "int", lo: 1,
    hi: 1000000, def: 50, advanced: true },
  { group: "Solver", path: "solver.max_steps", label: "Max steps per direction", kind: "int", lo: 1, hi: 1e10,
    def: null, nullable: true, placeholder: "no cap", advanced: true },
  { group: "Solver", path: "solver.elastic_check", label: "Check explicit moduli by a static solve", kind: "select",
    options: [["static", "static: report the explicit moduli's error"], ["none", "none"]], def: "static",
    advanced: true },
  { group: "Solver", path: "solver.strain_step_max", label: "Max strain step per time step", kind: "number",
    lo: 1e-10, hi: 1e-4, def: 2e-6, advanced: true },
  { group: "Solver", path: "solver.arrest_strain_fraction", label: "Crack arrest (× strain at peak)", kind: "number",
    lo: 0.05, hi: 100, def: 1.0, nullable: true, placeholder: "off", advanced: true },
];

export const FIELD_BY_PATH = Object.fromEntries(FIELDS.map((f) => [f.path, f]));

// Numeric fields that a study may sweep (seeds are chosen apart).
export const SWEEPABLE = FIELDS.filter((f) => (f.kind === "number" || f.kind === "int") && f.path !== "discretization.seed");

/** SI → display value, rounded to 12 significant digits so 0.4 GPa does not show as 0.40000000000000002. */
export function toDisplay(f, si) {
  if (si === null || si === undefined) return "";
  const v = si / (f.scale || 1);
  return String(Number(v.toPrecision(12)));
}

/** display → SI, rounded the same way (a stable spec keeps the API's deduplication hash stable). */
export function toSI(f, display) {
  const v = Number(display) * (f.scale || 1);
  return f.kind === "int" ? Math.round(v) : Number(v.toPrecision(12));
}

/** A number for people: 12 significant digits at most, exponent only when needed. */
export function fmtNum(v, digits = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "–";
  if (typeof v !== "number") return String(v);
  if (v === 0) return "0";
  const a = Math.abs(v);
  if (Number.isInteger(v) && a < 1e7 && a >= 1000) return v.toLocaleString("en");
  if (a >= 1e6 || a < 1e-3) return Number(v.toPrecision(digits)).toExponential().replace("e+", "e");
  return String(Number(v.toPrecision(digits)));
}

/** "[0.001, 10000] GPa": the allowed range in the field's display unit. */
export function rangeText(f) {
  if (f.allowed) return f.allowed;
  if (f.kind === "select") return f.options.map((o) => o[0]).join(" | ");
  if (f.lo === undefined && f.hi === undefined) return "";
  const s = f.scale || 1;
  const lo = f.lo === undefined ? "−∞" : fmtNum(f.lo / s, 6);
  const hi = f.hi === undefined ? "∞" : fmtNum(f.hi / s, 6);
  const text = `${f.loOpen ? "(" : "["}${lo}, ${hi}${f.hiOpen ? ")" : "]"}${f.unit ? " " + f.unit : ""}`;
  return f.nullable ? `${text} or empty` : text;
}

export function getPath(obj, path) {
  return path.split(".").reduce((o, k) => (o === undefined || o === null ? undefined : o[k]), obj);
}

export function setPath(obj, path, value) {
  const parts = path.split(".");
  let o = obj;
  for (const k of parts.slice(0, -1)) {
    if (typeof o[k] !== "object" || o[k] === null) o[k] = {};
    o = o[k];
  }
  o[parts[parts.length - 1]] = value;
}

/** The spec of defaults, in SI. */
export function defaultSpec() {
  const spec = {};
  for (const f of FIELDS) setPath(spec, f.path, structuredClone(f.def));
  return spec;
}

/** The spec to send: the fields of the chosen geometry only; undefined (empty) fields left to the API's defaults. */
export function specForApi(spec) {
  const geo = getPath(spec, "geometry.type");
  const out = {};
  for (const f of FIELDS) {
    if (f.only && f.only !== geo) continue;
    const v = getPath(spec, f.path);
    if (v === undefined) continue;
    setPath(out, f.path, structuredClone(v));
  }
  if (geo === "bulk") delete out.interface;
  return out;
}

// ---- ranges and defaults from the OpenAPI schema of the API ------------------------------------

function resolve(schema, root) {
  let s = schema;
  for (let i = 0; i < 10 && s; i++) {
    if (s.$ref) {
      s = s.$ref.replace(/^#\//, "").split("/").reduce((o, k) => (o ? o[k] : undefined), root);
      continue;
    }
    const alt = s.anyOf || s.oneOf || s.allOf;
    if (alt && !s.properties && s.type === undefined) {
      const pick = alt.find((x) => x.type !== "null") || alt[0];
      s = { ...s, ...pick, anyOf: undefined, oneOf: undefined, allOf: undefined, default: s.default ?? pick.default };
      continue;
    }
    break;
  }
  return s;
}

/** Refresh lo/hi/default from the Spec model of /openapi.json; silent when the schema is not there. */
export function refreshFromSchema(openapi) {
  const schemas = openapi?.components?.schemas || {};
  const spec = schemas.Spec || schemas.StudySpec;
  if (!spec) return 0;
  let n = 0;
  for (const f of FIELDS) {
    let s = spec;
    for (const part of f.path.split(".")) {
      s = resolve(s, openapi);
      if (!s) break;
      if (part !== "type" && s.discriminator && s.oneOf) {
        s = resolve(s.oneOf.find((x) => resolve(x, openapi)?.properties?.[part]), openapi);
      } else if (s.oneOf && s.discriminator) {
        s = resolve(s.oneOf[0], openapi);
      }
      s = s?.properties?.[part];
    }
    s = resolve(s, openapi);
    if (!s || f.kind === "text" || f.kind === "select") continue;
    if (typeof s.minimum === "number") { f.lo = s.minimum; f.loOpen = false; }
    if (typeof s.exclusiveMinimum === "number") { f.lo = s.exclusiveMinimum; f.loOpen = true; }
    if (typeof s.maximum === "number") { f.hi = s.maximum; f.hiOpen = false; }
    if (typeof s.exclusiveMaximum === "number") { f.hi = s.exclusiveMaximum; f.hiOpen = true; }
    n++;
  }
  return n;
}

// ---- presets -------------------------------------------------------------------------------------

const ALUMINA = {
  name: "nacre-like alumina",
  "geometry.type": "brick_and_mortar",
  "geometry.aspect_ratio": 14, "geometry.overlap_ratio": 0.25, "geometry.tablet_fraction": 0.9,
  "tablet.young_modulus": 400 * GPA, "tablet.strength": 5.3 * GPA,
  "interface.young_modulus": 40 * GPA, "interface.strength": 530 * MPA,
  "solver.mode": "auto", "loading.directions": ["axial", "transverse"],
};

export const PRESETS = [
  {
    id: "alumina", title: "Nacre-like alumina (Sec. 5)", kind: "job",
    text: "ρ = 14, k = 0.25, φ = 0.9, E_t = 400 GPa, E_i = 40 GPa, Σ_t = 5.3 GPa, Σ_i = 530 MPa.",
    values: ALUMINA,
  },
  {
    id: "fig8", title: "Fig. 8: stiffness vs overlap", kind: "study",
    text: "ρ = 20, E_i/E_t = 0.1; φ ∈ {0.5, 0.75, 0.9} × ρ0 = kρ ∈ {1, 2, 5, 10}; 3 seeds; elastic moduli only.",
    values: { ...ALUMINA, name: "Fig. 8 stiffness study", "geometry.aspect_ratio": 20, "solver.mode": "moduli",
      "interface.young_modulus": 40 * GPA },
    sweep: { "geometry.tablet_fraction": [0.5, 0.75, 0.9], "geometry.overlap_ratio": [0.05, 0.1, 0.25, 0.5] },
    seeds: [1, 2, 3],
  },
  {
    id: "fig11", title: "Fig. 11: initiation vs overlap", kind: "study",
    text: "ρ = 10, φ = 0.87, Σ_i/Σ_t = 100/600 MPa; E_i/E_t ∈ {1e-3, 0.1, 1} × ρ0 ∈ {1, 2, 3, 5}; axial; 3 seeds.",
    note: "Σ_t = 600 MPa and Σ_i = 100 MPa keep Σ_i/Σ_t = 1/6 within the bond law's limit Σ_i ≤ E_i/4 at "
      + "E_i/E_t = 1e-3; Σ_init/Σ_t does not depend on the scale of the strengths.",
    values: { ...ALUMINA, name: "Fig. 11 initiation study", "geometry.aspect_ratio": 10,
      "geometry.tablet_fraction": 0.87, "tablet.strength": 600 * MPA, "interface.strength": 100 * MPA,
      "loading.directions": ["axial"] },
    sweep: { "interface.young_modulus": [0.4 * GPA, 40 * GPA, 400 * GPA], "geometry.overlap_ratio": [0.1, 0.2, 0.3, 0.5] },
    seeds: [1, 2, 3],
  },
  {
    id: "fig15", title: "Fig. 15: interface strength", kind: "study",
    text: "Nacre-like alumina with Σ_i from 50 MPa to 4 GPa (10 values); axial; 3 seeds; plane strain with "
      + "the lateral stress free (Σ_yy = 0, ε_zz = 0).",
    note: "Lateral boundary 'free' (the default): Sec. 5's uniaxial tension of the plane-strain RVE. With ε_yy = 0 "
      + "('fixed') the cracked interfaces interlock and a tablet is cut at every Σ_i below 1.3 GPa, so the paper's "
      + "regime 1 at low Σ_i does not appear (docs/validation.md, issue 20).",
    values: { ...ALUMINA, name: "Fig. 15 interface-strength study", "loading.directions": ["axial"],
      "loading.lateral": "free" },
    sweep: { "interface.strength": [50, 100, 200, 300, 400, 530, 700, 1300, 2300, 4000].map((x) => x * MPA) },
    seeds: [1, 2, 3],
  },
];

// ---- reading the result summary ------------------------------------------------------------------

export const REGIME_TEXT = {
  1: "Regime 1: damage starts in the interfaces and stays there. The interfaces break, the tablets stay whole "
    + "and slide apart against friction (pull-out), as in natural nacre: the crack is deflected and the composite "
    + "dissipates energy as it fails.",
  2: "Regime 2: damage starts in the interfaces, then the crack cuts through a tablet (no chain of intact "
    + "tablet bonds joins its two ends any more): part pull-out, part tablet fracture.",
  3: "Regime 3: damage starts in the tablets themselves. The interface is strong enough that the tablets break "
    + "first and the crack runs straight across: brittle, like the monolithic ceramic.",
};

// summary key → [label, unit, scale (SI per display unit)]
export const SUMMARY_ROWS = [
  ["E_x", "Axial modulus E_x", "GPa", GPA],
  ["E_y", "Transverse modulus E_y", "GPa", GPA],
  ["E_x_static", "E_x, static solve of the intact network", "GPa", GPA],
  ["E_y_static", "E_y, static solve of the intact network", "GPa", GPA],
  ["E", "Young's modulus E", "GPa", GPA],
  ["nu", "Poisson's ratio ν", "", 1],
  ["sigma_init", "Initiation stress Σ_init", "MPa", MPA],
  ["sigma_max", "Strength Σ_max", "MPa", MPA],
  ["strain_at_max", "Strain at Σ_max", "%", 0.01],
  ["dissipated_energy", "Dissipated energy", "MJ/m³", 1e6],
  ["residual_stress", "Residual stress", "MPa", MPA],
  ["tablets_cut", "Tablets cut through (of 2)", "", 1],
];

// [simulated key, analytic key, label, unit, scale]
export const ANALYTIC_ROWS = [
  ["E_x", "E_x_barthelat", "E_x, Barthelat (Eq 24)", "GPa", GPA],
  ["E_x", "E_x_begley", "E_x, Begley / Ni (Eq 25)", "GPa", GPA],
  ["E_y", "E_y_bertoldi", "E_y, Bertoldi (Eq 27)", "GPa", GPA],
  ["sigma_init", "sigma_init_uniform", "Σ_init, uniform shear (Eq 29)", "MPa", MPA],
  ["sigma_init", "sigma_init_shear_lag", "Σ_init, shear lag (Eq 30)", "MPa", MPA],
];
