"""The markdown tables of docs/validation.md: the cached rows read into flat records
(`fracture_rows`, `initiation_rows`) and grouped into one table per study, with the acceptance
columns of issue 5 (the tolerances of `validation_specs`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from validation_cache import Cache, fe_reference
from validation_specs import (
    ALUMINA,
    DAMPING,
    DEFAULT_FRICTION,
    E_T,
    ELASTIC_PHI,
    ELASTIC_RHO0,
    NU,
    PLATEAU,
    SOFT_BAND,
    TOL_CONV,
    TOL_EX,
    TOL_EY,
    TOL_INIT,
    TOL_ROUTES,
    cell_geometry,
    modulus_contrast,
    strength_contrast,
)


def _rel(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or not b:
        return None
    return a / b - 1.0


def _pct(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:+.1f} %"


def _ok(v: bool | None) -> str:
    return "n/a" if v is None else ("yes" if v else "**no**")


def _rows_for(cache: Cache, pred: Callable[[dict[str, Any]], bool]) -> list[dict[str, Any]]:
    return [r for r in cache.data.values() if r["spec"]["geometry"]["type"] != "fe" and pred(r["spec"])]


def _sd(v: np.ndarray) -> str:
    return f" ± {v.std(ddof=1):.4f}" if len(v) > 1 else ""


def bulk_summary(bulk: dict[str, Any] | None) -> str:
    """The calibration check line: the bulk sample's plane-strain modulus against E_t/(1 − ν²)."""
    if bulk is None:
        return "_not run_"
    pe = bulk["E_x"] / (E_T / (1 - NU**2))
    return (f"bulk sample (box 10:1:1, {bulk['particles']} particles, seed 101, not a calibration seed; "
            f"table measured at n = {bulk['tablet_calibration']['table_n']}): plane-strain modulus "
            f"E_x = {bulk['E_x'] / E_T:.4f} E_t, E_y = {bulk['E_y'] / E_T:.4f} E_t against "
            f"E_t/(1 − ν²) = {1 / (1 - NU**2):.4f} E_t: ratio {pe:.4f} ({_pct(pe - 1)})")



def _default_cell(s: dict[str, Any]) -> bool:
    """4 particle layers in z and the default one-diameter end gap: the cells of the elastic table
    (the convergence study's other layer counts and fixed gaps are its own tables)."""
    return s["geometry"].get("thickness_layers", 4) == 4 and s["geometry"].get("end_gap_width") is None


def elastic_table(cache: Cache) -> tuple[str, list[dict[str, Any]]]:
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in _rows_for(cache, lambda s: s["geometry"]["type"] == "brick_and_mortar" and s["solver"]["mode"] ==
                       "moduli" and s["geometry"]["aspect_ratio"] == 20.0 and abs(modulus_contrast(s) - 0.1) < 1e-12
                       and s["loading"]["max_strain"] is None and _default_cell(s)):
        rho, k, phi = cell_geometry(r["spec"])
        if phi not in ELASTIC_PHI or not any(abs(k * rho - x) < 1e-9 for x in ELASTIC_RHO0):
            continue
        groups.setdefault((phi, k * rho, r["spec"]["discretization"]["particles"]), []).append(r)
    lines = ["| φ | ρ0 | n | seeds | t_i [d] | E_x/E_t DEM | Eq 24 cons. | Eq 24 printed | err | ≤ 15 % | "
             "E_x/E_t FE | DEM vs FE | Eq 24 vs FE | "
             "E_y/E_t DEM | Eq 27 corr. | Eq 27 printed | err | ≤ 10 % |", "|" + "---|" * 18]
    out = []
    for (phi, rho0, n), rs in sorted(groups.items()):
        et = rs[0]["spec"]["tablet"]["young_modulus"]
        ex = np.array([r["E_x"] for r in rs]) / et
        ey = np.array([r["E_y"] for r in rs]) / et
        an = rs[0]["analytic"]
        ex_a, ey_a = an["E_x_barthelat_normalized"], an["E_y_bertoldi_normalized"]
        ex_e, ey_e = _rel(ex.mean(), ex_a), _rel(ey.mean(), ey_a)
        fe = fe_reference(cache, 20.0, rho0 / 20.0, phi, 0.1, n, rs[0]["spec"]["geometry"]["thickness_layers"])
        lines.append(f"| {phi:g} | {rho0:g} | {n} | {len(rs)} | {rs[0]['interface_thickness_diameters']:.2f} | "
                     f"{ex.mean():.4f}{_sd(ex)} | {ex_a:.4f} | {an['E_x_barthelat_printed_normalized']:.4f} | "
                     f"{_pct(ex_e)} | {_ok(abs(ex_e) <= TOL_EX)} | {fe:.4f} | {_pct(_rel(ex.mean(), fe))} | "
                     f"{_pct(_rel(ex_a, fe))} | {ey.mean():.4f}{_sd(ey)} | {ey_a:.4f} | "
                     f"{an['E_y_bertoldi_printed_normalized']:.4f} | {_pct(ey_e)} | {_ok(abs(ey_e) <= TOL_EY)} |")
        out.append({"phi": phi, "rho0": rho0, "n": n, "seeds": len(rs), "Ex": float(ex.mean()),
                    "Ex_sd": float(ex.std(ddof=1)) if len(ex) > 1 else 0.0, "Ey": float(ey.mean()),
                    "Ey_sd": float(ey.std(ddof=1)) if len(ey) > 1 else 0.0, "Ex_a": ex_a, "Ey_a": ey_a,
                    "Ex_err": ex_e, "Ey_err": ey_e, "Ex_fe": fe})
    return "\n".join(lines) + "\n", out


def soft_table(cache: Cache) -> str:
    rs = _rows_for(cache, lambda s: s["geometry"]["type"] == "brick_and_mortar"
                   and abs(modulus_contrast(s) - 1e-3) < 1e-15 and s["solver"]["mode"] == "moduli")
    if not rs:
        return "_not run_\n"
    lines = ["| end gap | n | seeds | t_i [d] | E_x/E_t DEM (per seed) | mean | Eq 24 cons. | FE continuum | "
             "DEM vs FE | in [0.045, 0.065] |", "|---|---|---|---|---|---|---|---|---|---|"]

    def gap_of(r: dict[str, Any]) -> float | None:
        return r["spec"]["geometry"].get("end_gap_width")

    for gap, n in sorted({(gap_of(r), r["spec"]["discretization"]["particles"]) for r in rs},
                         key=lambda gn: (gn[0] is not None, gn[0] or 0.0, gn[1])):
        g = sorted([r for r in rs if r["spec"]["discretization"]["particles"] == n and gap_of(r) == gap],
                   key=lambda r: r["spec"]["discretization"]["seed"])
        ex = np.array([r["E_x"] / r["spec"]["tablet"]["young_modulus"] for r in g])
        inside = SOFT_BAND[0] <= ex.mean() <= SOFT_BAND[1]
        fe = fe_reference(cache, 10.0, 0.5, 0.87, 1e-3, n, g[0]["spec"]["geometry"]["thickness_layers"], gap_t=gap)
        label = "1 d" if gap is None else f"{gap:g} t"
        lines.append(f"| {label} | {g[0]['particles']} | {len(g)} | {g[0]['interface_thickness_diameters']:.2f} | "
                     f"{', '.join(f'{v:.4f}' for v in ex)} | {ex.mean():.4f} | "
                     f"{g[0]['analytic']['E_x_barthelat_normalized']:.4f} | {fe:.4f} | {_pct(_rel(ex.mean(), fe))} | "
                     f"{_ok(inside)} |")
    return "\n".join(lines) + "\n"


def routes_table(cache: Cache) -> str:
    rs = _rows_for(cache, lambda s: s["geometry"]["type"] == "brick_and_mortar" and
                   s["loading"]["max_strain"] is not None and s["solver"]["mode"] in ("moduli", "full")
                   and len(s["loading"]["directions"]) == 2)
    st = [r for r in rs if r["spec"]["solver"]["mode"] == "moduli"]
    ex = sorted([r for r in rs if r["spec"]["solver"]["mode"] == "full"],
                key=lambda r: -r["spec"]["solver"]["kinetic_energy_tolerance"])
    if not st or not ex:
        return "_not run_\n"
    a = st[0]
    et = a["spec"]["tablet"]["young_modulus"]
    lines = ["| route | n | E_x/E_t | E_y/E_t | E_x vs static | E_y vs static | within 1 % | steps | wall [s] |",
             "|---|---|---|---|---|---|---|---|---|",
             f"| static solve (`mode = \"moduli\"`) | {a['particles']} | {a['E_x'] / et:.5f} | "
             f"{a['E_y'] / et:.5f} | | | | 0 | {a['wall_s']:.1f} |"]
    for b in ex:
        ox, oy = _rel(b["E_x"], a["E_x"]), _rel(b["E_y"], a["E_y"])
        lines.append(f"| explicit (`mode = \"full\"`, max_strain {b['spec']['loading']['max_strain']:g}, KE tolerance "
                     f"{b['spec']['solver']['kinetic_energy_tolerance']:g}) | {b['particles']} | {b['E_x'] / et:.5f} | "
                     f"{b['E_y'] / et:.5f} | {_pct(ox)} | {_pct(oy)} | "
                     f"{_ok(abs(ox) <= TOL_ROUTES and abs(oy) <= TOL_ROUTES)} | {b['steps']} | {b['wall_s']:.1f} |")
    return "\n".join(lines) + "\n"


def convergence_table(cache: Cache, phi: float, rho: float = 20.0, k: float = 0.25) -> str:
    """One table per (particle layers in z, end-gap rule): one particle diameter (the default; the
    geometry changes with n) and each fixed `geometry.end_gap_width` run (one geometry at every n).
    Fewer layers through the pseudo-2D cell put the same particle count into the plane, so the
    interface is resolved by more diameters at each n."""
    rs = _rows_for(cache, lambda s: s["geometry"]["type"] == "brick_and_mortar" and s["solver"]["mode"] == "moduli"
                   and cell_geometry(s) == (rho, k, phi) and abs(modulus_contrast(s) - 0.1) < 1e-12
                   and s["loading"]["max_strain"] is None)
    out = []
    keys = {(r["spec"]["geometry"].get("thickness_layers", 4), r["spec"]["geometry"].get("end_gap_width"))
            for r in rs}
    for layers, gap in sorted(keys, key=lambda lg: (lg[0] != 4, lg[0], lg[1] is not None, lg[1] or 0.0)):
        table = _convergence_group(cache, [r for r in rs if r["spec"]["geometry"].get("end_gap_width") == gap
                                           and r["spec"]["geometry"].get("thickness_layers", 4) == layers],
                                   phi, gap, layers, rho, k)
        if table:
            label = ("end gap one particle diameter (the default)" if gap is None else
                     f"end gap fixed at {gap:g} t (`geometry.end_gap_width`)")
            out.append(f"{layers} particle layers in z, {label}:\n\n{table}")
    return "\n".join(out) if out else "_not run_\n"


def _convergence_group(cache: Cache, rs: list[dict[str, Any]], phi: float, gap: float | None,
                       layers: int = 4, rho: float = 20.0, k: float = 0.25) -> str:
    groups: dict[int, list[dict[str, Any]]] = {}
    for r in rs:
        groups.setdefault(r["spec"]["discretization"]["particles"], []).append(r)
    if len(groups) < 2:
        return ""
    et = rs[0]["spec"]["tablet"]["young_modulus"]
    n_ref = max(groups)
    ref = float(np.mean([r["E_x"] for r in groups[n_ref]]))
    # FE continuum of the same cell at each n: with a one-diameter end gap the continuum itself changes
    # with n, and its change is the part of the DEM's that is geometry, not discretization
    fe = {n: fe_reference(cache, rho, k, phi, 0.1, n, layers, gap_t=gap) for n in groups}
    lines = ["| n | seeds | t_i [d] | E_x/E_t (mean ± std) | E_y/E_t | E_x vs largest n | within 3 % | "
             "FE continuum (same gap) | FE vs largest n | DEM vs FE | wall [s] |", "|" + "---|" * 11]
    for n in sorted(groups):
        g = groups[n]
        ex = np.array([r["E_x"] for r in g]) / et
        ey = np.array([r["E_y"] for r in g]) / et
        d = _rel(float(ex.mean()) * et, ref)
        lines.append(f"| {g[0]['particles']} | {len(g)} | {g[0]['interface_thickness_diameters']:.2f} | "
                     f"{ex.mean():.4f}{_sd(ex)} | {ey.mean():.4f} | {_pct(d)} | "
                     f"{_ok(abs(d) <= TOL_CONV) if n != n_ref else ''} | {fe[n]:.4f} | "
                     f"{_pct(_rel(fe[n], fe[n_ref]))} | {_pct(_rel(float(ex.mean()), fe[n]))} | "
                     f"{np.mean([r['wall_s'] for r in g]):.0f} |")
    return "\n".join(lines) + "\n"


def fracture_convergence_table(rows: list[dict[str, Any]], phi: float) -> str:
    """One table per (Σ_t/E_t, KE tolerance) group: different strength scalings are different experiments."""
    rs = [r for r in rows if convergence_cell(r, phi) and not _predicted(r)]  # the predictor's: `predictor_table`
    out = []
    for som, ke in sorted({(r["som"], r["ke"]) for r in rs}, key=lambda g: (-g[0], g[1])):
        table = _fracture_convergence_group([r for r in rs if (r["som"], r["ke"]) == (som, ke)])
        if table:
            out.append(f"Σ_t/E_t = {som:.4g}, KE tolerance {ke:g}:\n\n{table}")
    return "\n".join(out) if out else "_not run_\n"


def _fracture_convergence_group(rs: list[dict[str, Any]]) -> str:
    groups: dict[int, list[dict[str, Any]]] = {}
    for r in rs:
        groups.setdefault(r["n_req"], []).append(r)
    if len(groups) < 2:
        return ""
    n_ref = max(groups)
    ref = float(np.mean([r["max"] for r in groups[n_ref]]))
    lines = ["| n | seeds | t_i [d] | Σ_max/Σ_t (mean ± std) | Σ_max vs largest n | within 7 % | Σ_init/Σ_t | "
             "W/(Σ_t²/E_t) | regimes | end | wall [s] |", "|" + "---|" * 11]
    for n in sorted(groups):
        g = sorted(groups[n], key=lambda r: r["seed"])
        mx = np.array([r["max"] for r in g])
        ini = np.array([r["init"] for r in g if r["init"] is not None])
        w = np.array([r["W"] for r in g])
        d = _rel(float(mx.mean()), ref)
        lines.append(f"| {g[0]['n']} | {len(g)} | {g[0]['ti']:.2f} | {mx.mean():.3f}{_sd(mx)} | {_pct(d)} | "
                     f"{_ok(abs(d) <= 0.07) if n != n_ref else ''} | "
                     f"{(f'{ini.mean():.3f}' + _sd(ini)) if len(ini) else 'n/a'} | {w.mean():.3g}{_sd(w)} | "
                     f"{', '.join(str(r['regime']) for r in g)} | {', '.join(r['reason'] for r in g)} | "
                     f"{np.mean([r['wall'] for r in g]):.0f} |")
    return "\n".join(lines) + "\n"


#: the contact-column label of a row run with the static predictor
PREDICTOR_TAG = "static predictor"
#: ... and of one run with the Eq 8 tolerance schedule (its near-peak tolerance follows)
SCHEDULE_TAG = "schedule"


def _peak_tol(s: dict[str, Any]) -> float | None:
    """The near-peak Eq 8 tolerance of a row's spec where it ran a schedule (None: one tolerance)."""
    p = s["solver"].get("peak_kinetic_energy_tolerance")
    return None if p is None or p == s["solver"]["kinetic_energy_tolerance"] else float(p)


def fracture_rows(cache: Cache) -> list[dict[str, Any]]:
    out = []
    for r in _rows_for(cache, lambda s: s["solver"]["mode"] == "full" and s["loading"]["directions"] == ["axial"]
                       and s["geometry"]["type"] == "brick_and_mortar"):
        s = r["spec"]
        rho, k, phi = cell_geometry(s)
        st, et = s["tablet"]["strength"], s["tablet"]["young_modulus"]
        out.append({"rho": rho, "k": k, "phi": phi, "rho0": rho * k, "Ei": modulus_contrast(s),
                    "Si": strength_contrast(s), "n": r["particles"], "ti": r["interface_thickness_diameters"],
                    "init": None if r["sigma_init"] is None else r["sigma_init"] / st,
                    "max": r["sigma_max"] / st, "init_a": r["analytic"]["sigma_init_shear_lag_normalized"],
                    "init_u": r["analytic"]["sigma_init_uniform_normalized"], "regime": r["regime"],
                    "W": r["dissipated_energy"] / (st * st / et), "broken": r["broken_bonds"],
                    "steps": r["steps"], "wall": r["wall_s"], "Si_abs_paper": strength_contrast(s) * ALUMINA["S_t"],
                    "som": st / et, "ke": s["solver"]["kinetic_energy_tolerance"],
                    "layers": s["geometry"].get("thickness_layers", 4),
                    "damp": s["solver"].get("damping", DAMPING),
                    "N": s["solver"].get("init_broken_bonds", 50), "cap": s["loading"]["max_strain"],
                    "seed": s["discretization"]["seed"], "reason": (r.get("reason") or {}).get("axial") or "n/a",
                    "n_req": s["discretization"]["particles"],
                    "span": (r.get("tablet_span_share") or {}).get("axial"),
                    "mu": s.get("friction", DEFAULT_FRICTION),
                    # no lateral key: a row from before 'auto' meant plane-strain free, when it meant ε = 0
                    "lateral": s["loading"].get("lateral", "fixed"),
                    # the conditions beyond boundary and μ: the contact law where not the default, and the
                    # static predictor (engine/predictor.py) where the row ran with it
                    "contact": ", ".join([f"{k} {v}" for k, v in sorted((s.get("contact") or {}).items())]
                                         + ([PREDICTOR_TAG] if s["solver"].get("predictor") == "static" else [])
                                         + ([f"{SCHEDULE_TAG} {_peak_tol(s):g}"] if _peak_tol(s) else [])),
                    "fw": (r.get("friction_work") or {}).get("axial"),
                    "lat_at_max": (r.get("lateral_stress_at_max") or {}).get("axial")})
    return out


def _cond(r: dict[str, Any]) -> str:
    """The μ column: friction, the lateral boundary when it is not the Sec. 3.2 one (ε = 0 across) and
    the contact law where it is not the default."""
    extra = [] if _boundary(r) == "fixed" else [f"lateral {_boundary(r)}"]
    extra += [r["contact"]] if r.get("contact") else []
    return f"{r['mu']:g}" + (f" ({'; '.join(extra)})" if extra else "")


def _span(r: dict[str, Any]) -> str:
    """Span share per tablet row at the end of the run (1 whole, 0 cut through); '–' for rows run before
    the tablet-cut rule (their regime is the older count rule's)."""
    return "–" if not r.get("span") else "/".join(f"{v:.2f}" for v in r["span"])


def _boundary(r: dict[str, Any]) -> str:
    """A row's lateral boundary: 'fixed' (ε = 0 across, Sec. 3.2), 'free' (plane strain, Σ_yy = 0 and
    ε_zz = 0; the spec's 'auto' on these cells) or 'free_3d' (both lateral stresses zero)."""
    return "free" if r["lateral"] == "auto" else r["lateral"]


def fig15_set(rows: list[dict[str, Any]], lateral: str = "fixed"
              ) -> tuple[list[dict[str, Any]], tuple[float, float, int]]:
    """The alumina rows of the Fig. 15 study that the plot shows: the (Σ_t/E_t, damping, n) group with the
    most runs (the groups are different experiments and are not mixed in one curve), under one lateral
    boundary (`_boundary`)."""
    al = [r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9 and _boundary(r) == lateral]
    if not al:
        return [], (0.0, 0.0, 0)
    groups: dict[tuple[float, float, int], list[dict[str, Any]]] = {}
    for r in al:
        groups.setdefault((r["som"], r["damp"], r["n_req"], _cond(r)), []).append(r)
    best = max(groups, key=lambda g: (len(groups[g]), g[2], g[0]))  # ties: the finer n, the paper's strengths
    return groups[best], best[:3]


def fig15_summary(rows: list[dict[str, Any]], values: tuple[float, ...]) -> str:
    """Mean ± std over seeds per Σ_i of the Fig. 15 study, with the regime of each seed."""
    lines = ["| Σ_i (paper units) | Σ_i/Σ_t | Σ_t/E_t | damping | μ | n | seeds | Σ_max/Σ_t (mean ± std) | "
             "W/(Σ_t²/E_t) (mean ± std) | regimes (per seed) |", "|" + "---|" * 10]
    got = False
    for v in values:
        g_all = [r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9 and abs(r["Si_abs_paper"] - v) / v < 1e-6]
        # one line per strength scaling, damping and resolution: they are different experiments
        for som, damp, n, mu in sorted({(r["som"], r["damp"], r["n_req"], _cond(r)) for r in g_all}):
            g = sorted([r for r in g_all if (r["som"], r["damp"], r["n_req"], _cond(r)) == (som, damp, n, mu)],
                       key=lambda r: r["seed"])
            got = True
            mx = np.array([r["max"] for r in g])
            w = np.array([r["W"] for r in g])
            lines.append(f"| {v / 1e6:.0f} MPa | {g[0]['Si']:.4f} | {som:.3g} | {damp:g} | {mu} | {n} | {len(g)} | "
                         f"{mx.mean():.3f}{_sd(mx)} | {w.mean():.3g}{_sd(w)} | "
                         f"{', '.join(str(r['regime']) for r in g)} |")
    return ("\n".join(lines) + "\n") if got else "_not run_\n"


def fig15_optimum(rows: list[dict[str, Any]], values: tuple[float, ...]) -> str:
    """Per Fig. 15 group (Σ_t/E_t, damping, n, μ and lateral boundary) with at least 5 Σ_i: where the
    regime changes from 1 (crack in the interfaces, tablets whole) to 2 (a tablet cut), by the majority
    regime of the seeds, and the strength and W there against the group's largest mean values. The
    paper puts its optimum at that threshold ("strength close to its maximum value and the crack still
    propagates mainly within the interface", Sec. 5), near Σ_i ≈ 0.1 Σ_t."""
    al = [r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9 and any(
        abs(r["Si_abs_paper"] - v) / v < 1e-6 for v in values)]
    lines = ["| Σ_t/E_t | damping | μ | n | Σ_i (seeds) | majority regimes, in Σ_i order | last regime 1 | "
             "first regime 2 | Σ_max there / largest mean Σ_max | W there / largest mean W | "
             "Σ_i of the largest mean W |",
             "|" + "---|" * 11]
    got = False
    for key in sorted({(r["som"], r["damp"], r["n_req"], _cond(r)) for r in al}):
        g = [r for r in al if (r["som"], r["damp"], r["n_req"], _cond(r)) == key]
        sig = sorted({r["Si_abs_paper"] for r in g})
        if len(sig) < 5:
            continue
        got = True
        per = []
        for v in sig:
            gv = [r for r in g if r["Si_abs_paper"] == v]
            regs = [r["regime"] for r in gv]
            top = sorted({x for x in regs if regs.count(x) == max(map(regs.count, regs))})
            major = top[0] if len(top) == 1 else "/".join(map(str, top))  # a tie (even seeds) is no majority
            per.append((v, len(gv), major, float(np.mean([r["max"] for r in gv])),
                        float(np.mean([r["W"] for r in gv]))))
        mx, wx = max(p[3] for p in per), max(p[4] for p in per) or 1.0
        ones = [p for p in per if p[2] == 1]
        twos = [p for p in per if p[2] == 2 and (not ones or p[0] > ones[-1][0])]
        last1, first2 = (ones[-1] if ones else None), (twos[0] if twos else None)
        there = "; ".join(f"{p[3] / mx:.2f} at {p[0] / 1e6:.0f} MPa" for p in (last1, first2) if p)
        w_there = "; ".join(f"{p[4] / wx:.2f} at {p[0] / 1e6:.0f} MPa" for p in (last1, first2) if p)
        best_w = max(per, key=lambda p: p[4])
        fmt = lambda p: "none" if p is None else f"{p[0] / 1e6:.0f} MPa ({p[0] / ALUMINA['S_t']:.3f} Σ_t)"  # noqa: E731
        lines.append(f"| {key[0]:.3g} | {key[1]:g} | {key[3]} | {key[2]} | "
                     f"{', '.join(f'{p[0] / 1e6:.0f} ({p[1]})' for p in per)} | {', '.join(str(p[2]) for p in per)} | "
                     f"{fmt(last1)} | {fmt(first2)} | {there or 'n/a'} | {w_there or 'n/a'} | {fmt(best_w)} |")
    return ("\n".join(lines) + "\n") if got else "_not run_\n"


REGIME_FACTOR_SI = (5.0e7, 2.0e8)


def regime_factor_table(rows: list[dict[str, Any]]) -> str:
    """Issue 20's one-factor-at-a-time table: the alumina cell at the paper's strengths (Σ_t/E_t =
    0.01325, damping 0.7) at Σ_i = 50 and 200 MPa, one line per (Σ_i, n, condition): the lateral
    boundary, μ and the contact law of broken bonds (`contact`, default: Sec. 2.2 as the spec reads
    it). The paper has regime 1 at both (Figs 14-15). W is the area under the curve (Σ_t²/E_t);
    friction its part spent in Coulomb slip (`friction_work`, rows run since it is recorded);
    Σ_yy at Σ_max the confining stress (tension positive)."""
    al = [r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9 and abs(r["som"] - 0.01325) < 1e-4
          and r["damp"] == 0.7 and any(abs(r["Si_abs_paper"] - v) / v < 1e-6 for v in REGIME_FACTOR_SI)]
    if not al:
        return "_not run_\n"
    lines = ["| Σ_i | n | boundary | μ | contact law | seeds | regimes | Σ_max/Σ_t (mean ± std) | "
             "W/(Σ_t²/E_t) | friction share of W | Σ_yy at Σ_max / Σ_max | tablets whole | wall [s] |",
             "|" + "---|" * 13]
    keys = sorted({(r["Si_abs_paper"], r["n_req"], _boundary(r), r["mu"], r.get("contact") or "")
                   for r in al}, key=lambda k: (k[0], k[1], k[2] != "fixed", k[2], -k[3], k[4]))
    for si, n, bnd, mu, law in keys:
        g = sorted([r for r in al if (r["Si_abs_paper"], r["n_req"], _boundary(r), r["mu"], r.get("contact") or "")
                    == (si, n, bnd, mu, law)], key=lambda r: r["seed"])
        mx = np.array([r["max"] for r in g])
        w = np.array([r["W"] for r in g])
        st2 = [(r, r["W"]) for r in g if r.get("fw") is not None and r["W"] > 0]
        fw = [r["fw"] / (r["W"] * (5.3e9 ** 2 / 4.0e11)) for r, _ in st2]  # the rows' strengths: 5.3 GPa, 400 GPa
        lat = [r["lat_at_max"] / (r["max"] * 5.3e9) for r in g if r.get("lat_at_max") is not None]
        whole = sum(1 for r in g if r.get("span") and min(r["span"]) >= 0.5)
        lines.append(f"| {si / 1e6:.0f} MPa | {n} | {bnd} | {mu:g} | {law or 'default'} | {len(g)} | "
                     f"{', '.join(str(r['regime']) for r in g)} | {mx.mean():.3f}{_sd(mx)} | {w.mean():.3g} | "
                     f"{(f'{np.mean(fw):.2f}' if fw else '–')} | {(f'{np.mean(lat):+.3f}' if lat else '–')} | "
                     f"{whole} of {len(g)} | {np.mean([r['wall'] for r in g]):.0f} |")
    return "\n".join(lines) + "\n"


def _predicted(r: dict[str, Any]) -> bool:
    """A row run with the static predictor (the default route to failure, issue 23)."""
    return PREDICTOR_TAG in (r.get("contact") or "")


def _same_case(r: dict[str, Any], label: Any) -> tuple:
    """What makes two rows the same case and packing, apart from the route's `label` (the contact
    and solver tags of `contact`): the old-and-new tables pair rows by it."""
    return (r["rho"], r["phi"], r["rho0"], r["Ei"], r["Si"], r["n_req"], r["seed"], r["som"], r["damp"],
            r["ke"], _boundary(r), r["mu"], label)


def _seq_index(seq_rows: list[dict[str, Any]] | None) -> dict[tuple, dict[str, Any]]:
    """The sequential-linear initiation rows usable as Σ_init's reference, by cell, seed and packing."""
    return {(s["rho0"], s["Ei"], s["seed"], s["n_req"], s["layers"]): s for s in (seq_rows or [])
            if s["max_breaks"] <= INITIATION_EVENTS_MAX and s["init"] is not None}


def predictor_table(rows: list[dict[str, Any]], select: Callable[[dict[str, Any]], bool] | None = None,
                    seq_rows: list[dict[str, Any]] | None = None) -> str:
    """Issue 23's old-and-new table: each row run with the static predictor (the default route to
    failure) beside the row of the same spec on the paper's loading (the explicit route without the
    predictor): steps, wall time, Σ_init, Σ_max, W, regime. `select`: which rows (default: the alumina
    cell, ρ = 14, φ = 0.9); `seq_rows`: sequential-linear initiation runs (`initiation_rows`), the
    quasi-static Σ_init of the same cell, packing and seed where one was run."""
    if select is None:
        def select(r: dict[str, Any]) -> bool:
            return r["rho"] == 14.0 and r["phi"] == 0.9
    new = [r for r in rows if select(r) and _predicted(r)]
    if not new:
        return "_not run_\n"

    def init(r: dict[str, Any]) -> str:
        return "n/a" if r["init"] is None else f"{r['init']:.3f}"

    old = {_same_case(r, r.get("contact") or ""): r for r in rows if select(r) and not _predicted(r)}
    lines = ["| case | n | seed | boundary | explicit: steps | wall [s] | Σ_init/Σ_t | Σ_max/Σ_t | W/(Σ_t²/E_t) | "
             "regime | predicted: steps | wall [s] | Σ_init/Σ_t | Σ_max/Σ_t | W/(Σ_t²/E_t) | regime | "
             "steps new/old | Σ_init new/old | Σ_max new/old | W new/old | Σ_init seq.-lin. | "
             "explicit vs seq.-lin. | predicted vs seq.-lin. |", "|" + "---|" * 23]
    seq = _seq_index(seq_rows)
    for r in sorted(new, key=lambda r: (r["rho"], r["Ei"], r["rho0"], r["Si_abs_paper"], r["som"], r["n_req"],
                                        r["seed"])):
        label = ", ".join(p for p in (r.get("contact") or "").split(", ") if p != PREDICTOR_TAG)
        o = old.get(_same_case(r, label))
        if o is None:
            continue
        case = (f"Σ_i = {r['Si_abs_paper'] / 1e6:.0f} MPa" if r["rho"] == 14.0
                else f"E_i/E_t = {r['Ei']:g}, ρ0 = {r['rho0']:g}, Σ_t/E_t = {r['som']:.3g}")
        w_rel = _pct(_rel(r["W"], o["W"])) if o["W"] else "–"
        i_rel = _pct(_rel(r["init"], o["init"])) if (r["init"] is not None and o["init"]) else "–"
        lines.append(f"| {case} | {r['n_req']} | {r['seed']} | {_boundary(r)} | "
                     f"{o['steps']:,} | {o['wall']:.0f} | {init(o)} | {o['max']:.3f} | {o['W']:.4g} | {o['regime']} | "
                     f"{r['steps']:,} | {r['wall']:.0f} | {init(r)} | {r['max']:.3f} | {r['W']:.4g} | {r['regime']} | "
                     f"{r['steps'] / o['steps']:.2f} | {i_rel} | {_pct(_rel(r['max'], o['max']))} | {w_rel} | "
                     + _seq_cells(seq.get((r["rho0"], r["Ei"], r["seed"], r["n_req"], r["layers"])), o, r))
    return "\n".join(lines) + "\n"


def schedule_table(rows: list[dict[str, Any]], select: Callable[[dict[str, Any]], bool],
                   seq_rows: list[dict[str, Any]] | None = None) -> str:
    """The rows run with the Eq 8 tolerance schedule (the default route since it, `--predictor static`)
    beside the same spec with the predictor at one tolerance (the default route before it) and on the
    paper's loading (no predictor): steps, Σ_init, Σ_max, W, regime, and Σ_init against the
    sequential-linear route of the same cell and seed where one was run."""
    def parts(r: dict[str, Any]) -> list[str]:
        return [p for p in (r.get("contact") or "").split(", ") if p]

    new = [r for r in rows if select(r) and any(p.startswith(SCHEDULE_TAG + " ") for p in parts(r))]
    if not new:
        return "_not run_\n"
    by = {_same_case(r, tuple(parts(r))): r for r in rows if select(r)}
    seq = _seq_index(seq_rows)
    lines = ["| case | n | seed | explicit: steps | Σ_init/Σ_t | Σ_max/Σ_t | W/(Σ_t²/E_t) | predicted, one tolerance: "
             "steps | Σ_init/Σ_t | Σ_max/Σ_t | W/(Σ_t²/E_t) | schedule: steps | Σ_init/Σ_t | Σ_max/Σ_t | "
             "W/(Σ_t²/E_t) | regimes (explicit, one, schedule) | Σ_init seq.-lin. | explicit vs seq.-lin. | "
             "one tolerance vs seq.-lin. | schedule vs seq.-lin. |", "|" + "---|" * 20]
    for r in sorted(new, key=lambda r: (r["rho"], r["Ei"], r["rho0"], r["som"], r["n_req"], r["seed"])):
        rest = tuple(p for p in parts(r) if not p.startswith(SCHEDULE_TAG + " "))
        one = by.get(_same_case(r, rest))
        plain = by.get(_same_case(r, tuple(p for p in rest if p != PREDICTOR_TAG)))
        sq = seq.get((r["rho0"], r["Ei"], r["seed"], r["n_req"], r["layers"]))

        def cells(x: dict[str, Any] | None) -> str:
            if x is None:
                return "– | – | – | –"
            init = "n/a" if x["init"] is None else f"{x['init']:.3f}"
            return f"{x['steps']:,} | {init} | {x['max']:.3f} | {x['W']:.4g}"

        def err(x: dict[str, Any] | None, sq: dict[str, Any] | None = sq) -> str:
            return "–" if x is None or x["init"] is None or sq is None else _pct(_rel(x["init"], sq["init"]))

        regimes = ", ".join("–" if x is None else str(x["regime"]) for x in (plain, one, r))
        case = f"E_i/E_t = {r['Ei']:g}, ρ0 = {r['rho0']:g}, Σ_t/E_t = {r['som']:.3g}"
        lines.append(f"| {case} | {r['n_req']} | {r['seed']} | {cells(plain)} | {cells(one)} | {cells(r)} | "
                     f"{regimes} | {'–' if sq is None else format(sq['init'], '.3f')} | "
                     f"{err(plain)} | {err(one)} | {err(r)} |")
    return "\n".join(lines) + "\n"


def _seq_cells(s: dict[str, Any] | None, old: dict[str, Any], new: dict[str, Any]) -> str:
    """The sequential-linear Σ_init of a row's cell and the two routes' errors against it."""
    if s is None:
        return "– | – | – |"

    def err(r: dict[str, Any]) -> str:
        return "–" if r["init"] is None else _pct(_rel(r["init"], s["init"]))

    return f"{s['init']:.3f} | {err(old)} | {err(new)} |"


def fracture_cell(r: dict[str, Any]) -> bool:
    """The (d) cells: ρ = 10, φ = 0.87, Σ_i/Σ_t = 1/6."""
    return r["rho"] == 10.0 and abs(r["Si"] - 1 / 6) < 1e-9


def convergence_cell(r: dict[str, Any], phi: float) -> bool:
    """The (c) fracture convergence cells: ρ = 20, E_i/E_t = 0.1, at φ, n ≥ 5,000."""
    return r["rho"] == 20.0 and r["phi"] == phi and abs(r["Ei"] - 0.1) < 1e-12 and r["n_req"] >= 5000


def fracture_table(rows: list[dict[str, Any]]) -> str:
    """The (d) runs on the paper's loading (the predictor rows are in `predictor_table`)."""
    rs = [r for r in rows if fracture_cell(r) and not _predicted(r)]
    rs.sort(key=lambda r: (r["n_req"], r["som"], r["Ei"], r["rho0"], -r["ke"], r["N"], r["seed"]))
    if not rs:
        return "_not run_\n"
    lines = ["| E_i/E_t | ρ0 | seed | n | t_i [d] | Σ_t/E_t (damping) | N | Σ_init/Σ_t DEM | Eq 30 cons. | err | "
             "≤ 25 % | Eq 29 cons. | Σ_max/Σ_t DEM | vs 0.4 | regime | tablets whole (span share) | "
             "broken (int/tab/mixed) | KE tol | steps | wall [s] |", "|" + "---|" * 20]
    for r in rs:
        e = _rel(r["init"], r["init_a"])
        b = r["broken"]
        init = "n/a" if r["init"] is None else f"{r['init']:.3f}"
        lines.append(f"| {r['Ei']:g} | {r['rho0']:g} | {r['seed']} | {r['n']} | {r['ti']:.2f} | "
                     f"{r['som']:.3g} ({r['damp']:g}) | {r['N']} | {init} | "
                     f"{r['init_a']:.3f} | "
                     f"{_pct(e)} | {_ok(None if e is None else abs(e) <= TOL_INIT)} | {r['init_u']:.3f} | "
                     f"{r['max']:.3f} | {_pct(_rel(r['max'], PLATEAU))} | {r['regime']} | {_span(r)} | "
                     f"{b['interface']}/{b['tablet']}/{b['mixed']} | {r['ke']:g} | {r['steps']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"


def initiation_rows(cache: Cache) -> list[dict[str, Any]]:
    out = []
    for r in _rows_for(cache, lambda s: s["solver"]["mode"] == "sequential_linear"):
        s = r["spec"]
        rho, k, phi = cell_geometry(s)
        st = s["tablet"]["strength"]
        sl = (r.get("sequential_linear") or {}).get("axial") or {}
        out.append({"rho0": rho * k, "Ei": modulus_contrast(s), "seed": s["discretization"]["seed"],
                    "n": r["particles"], "n_req": s["discretization"]["particles"],
                    "ti": r["interface_thickness_diameters"],
                    "layers": s["geometry"]["thickness_layers"],
                    "init": None if r["sigma_init"] is None else r["sigma_init"] / st,
                    "first": None if sl.get("first_break_stress") is None else sl["first_break_stress"] / st,
                    "peak": r["sigma_max"] / st, "init_a": r["analytic"]["sigma_init_shear_lag_normalized"],
                    "init_u": r["analytic"]["sigma_init_uniform_normalized"], "regime": r["regime"],
                    "broken": r["broken_bonds"], "events": sl.get("events"), "cg": sl.get("cg_iterations"),
                    "max_breaks": int(s["solver"].get("max_breaks", 1000)), "end": sl.get("end_reason"),
                    "strain_at_max": r.get("strain_at_max"), "cut": r.get("tablets_cut"),
                    "E_x": r["E_x"] / s["tablet"]["young_modulus"], "wall": r["wall_s"]})
    return out


#: sequential-linear runs with at most this many break events are the initiation runs (60 events:
#: Σ_init at N = 50); longer ones run to failure for Σ_max (`sequential_failure_table`)
INITIATION_EVENTS_MAX = 100


def sequential_failure_table(cache: Cache) -> str:
    """Sequential-linear runs to failure: the elastic-brittle Σ_max (no friction or contact after a
    break), with the regime and the end reason of each run."""
    rows = sorted([r for r in initiation_rows(cache) if r["max_breaks"] > INITIATION_EVENTS_MAX],
                  key=lambda r: (r["n_req"], r["Ei"], r["rho0"], r["seed"]))
    if not rows:
        return "_not run_\n"
    lines = ["| E_i/E_t | ρ0 | seed | n | t_i [d] | E_x/E_t | Σ_init/Σ_t | Σ_max/Σ_t | vs 0.4 plateau | "
             "strain at Σ_max | regime | tablets cut | broken (int/tab/mixed) | events | end | "
             "CG iterations | wall [s] |", "|" + "---|" * 17]
    for r in rows:
        b = r["broken"]
        init = "n/a" if r["init"] is None else f"{r['init']:.3f}"
        eps = "n/a" if r["strain_at_max"] is None else f"{r['strain_at_max']:.3g}"
        # a run stopped by its event budget before failure has not necessarily passed its peak
        bound = "≥ " if r["end"] == "max_breaks" else ""
        lines.append(f"| {r['Ei']:g} | {r['rho0']:g} | {r['seed']} | {r['n']} | {r['ti']:.2f} | {r['E_x']:.4f} | "
                     f"{init} | {bound}{r['peak']:.3f} | {bound}{_pct(_rel(r['peak'], PLATEAU))} | {eps} | "
                     f"{r['regime']} | {r['cut']} | {b['interface']}/{b['tablet']}/{b['mixed']} | {r['events']} | "
                     f"{r['end']} | {r['cg']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"


def initiation_table(cache: Cache, fr: list[dict[str, Any]]) -> str:
    rows = sorted([r for r in initiation_rows(cache) if r["max_breaks"] <= INITIATION_EVENTS_MAX],
                  key=lambda r: (r["n_req"], r["Ei"], r["rho0"], r["seed"]))
    if not rows:
        return "_not run_\n"
    # the paper's loading only (no predictor, the default contact law, ε = 0 across): the predicted
    # rows of the same cells are in `predictor_table` and `schedule_table`
    plain = [r for r in fr if r["rho"] == 10.0 and abs(r["Si"] - 1 / 6) < 1e-9 and r["N"] == 50 and r["ke"] == 1e-6
             and not r.get("contact") and _boundary(r) == "fixed"]
    explicit = {(r["Ei"], r["rho0"], r["seed"], r["n_req"]): r for r in plain if abs(r["som"] - 2e-4) < 1e-12}
    paper = {(r["Ei"], r["rho0"], r["seed"], r["n_req"]): r for r in plain if abs(r["som"] - 0.01325) < 1e-9}
    lines = []
    for e in sorted({r["Ei"] for r in rows}):
        for n in sorted({r["n_req"] for r in rows}):
            sel = [r for r in rows if r["Ei"] == e and r["n_req"] == n and r["init"] is not None]
            if sel:
                ok = sum(abs(_rel(r["init"], r["init_a"])) <= TOL_INIT for r in sel)
                errs = [_rel(r["init"], r["init_a"]) for r in sel]
                lines.append(f"- E_i/E_t = {e:g}, {n} particles: **{ok} of {len(sel)} within 25 %** of consistent "
                             f"Eq 30 ({_pct(min(errs))} to {_pct(max(errs))}).")
    lines += ["", "| E_i/E_t | ρ0 | seed | n | t_i [d] | Σ_init/Σ_t (sequential linear) | Eq 30 cons. | err | ≤ 25 % | "
              "Eq 29 cons. | first break Σ/Σ_t | peak of the events run | regime | broken (int/tab/mixed) | "
              "explicit Σ_init (KE 1e-6, Σ_t/E_t = 2e-4) | explicit vs sequential | explicit Σ_init (KE 1e-6, "
              "Σ_t/E_t = 0.01325) | explicit vs sequential | events | CG iterations | wall [s] |",
              "|" + "---|" * 21]
    for r in rows:
        e = _rel(r["init"], r["init_a"])
        b = r["broken"]
        ex = explicit.get((r["Ei"], r["rho0"], r["seed"], r["n_req"]))
        ex_init = None if ex is None else ex["init"]
        pp = paper.get((r["Ei"], r["rho0"], r["seed"], r["n_req"]))
        pp_init = None if pp is None else pp["init"]
        f3 = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
        lines.append(f"| {r['Ei']:g} | {r['rho0']:g} | {r['seed']} | {r['n']} | {r['ti']:.2f} | {f3(r['init'])} | "
                     f"{r['init_a']:.3f} | {_pct(e)} | {_ok(None if e is None else abs(e) <= TOL_INIT)} | "
                     f"{r['init_u']:.3f} | {f3(r['first'])} | {r['peak']:.3f} | {r['regime']} | "
                     f"{b['interface']}/{b['tablet']}/{b['mixed']} | {f3(ex_init)} | "
                     f"{_pct(_rel(ex_init, r['init']))} | {f3(pp_init)} | {_pct(_rel(pp_init, r['init']))} | "
                     f"{r['events']} | {r['cg']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"


def alumina_table(rows: list[dict[str, Any]], values: tuple[float, ...], expect: dict[float, int]) -> str:
    rs = sorted([r for r in rows if r["rho"] == 14.0 and r["phi"] == 0.9],
                key=lambda r: (r["Si"], -r["som"], r["damp"], -r["mu"], r["n_req"], r["N"], r["seed"]))
    rs = [r for r in rs if any(abs(r["Si_abs_paper"] - v) / v < 1e-6 for v in values)]
    if not rs:
        return "_not run_\n"
    lines = ["| Σ_i (paper units) | Σ_i/Σ_t | Σ_t/E_t | damping | μ | seed | n | t_i [d] | N | Σ_init/Σ_t | "
             "Σ_max/Σ_t | W/(Σ_t²/E_t) | regime | paper | tablets whole (span share) | broken (int/tab/mixed) | KE tol "
             "| end | wall [s] |", "|" + "---|" * 19]
    for r in rs:
        want = next((v for k, v in expect.items() if abs(r["Si_abs_paper"] - k) / k < 1e-6), None)
        b = r["broken"]
        init = "n/a" if r["init"] is None else f"{r['init']:.3f}"
        cap = "" if r["cap"] is None else f" (max_strain {r['cap']:g})"
        lines.append(f"| {r['Si_abs_paper'] / 1e6:.0f} MPa | {r['Si']:.4f} | {r['som']:.3g} | {r['damp']:g} | "
                     f"{_cond(r)} | "
                     f"{r['seed']} | {r['n']} | {r['ti']:.2f} | "
                     f"{r['N']} | "
                     f"{init} | "
                     f"{r['max']:.3f} | {r['W']:.3g} | {r['regime']} | "
                     f"{'' if want is None else want} | {_span(r)} | {b['interface']}/{b['tablet']}/{b['mixed']} | "
                     f"{r['ke']:g}{cap} | {r['reason']} | {r['wall']:.0f} |")
    return "\n".join(lines) + "\n"
