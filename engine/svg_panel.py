"""One hand-written SVG plot panel (frame, ticks, series, legend), with no plotting library: the
plotting helper of the calibration report (`engine.calibration_report`) and of the bench's
validation plots (`bench/validation_plots.py`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def panel(x0: float, y0: float, w: float, h: float, xr: tuple[float, float], yr: tuple[float, float],
           title: str, xlabel: str, ylabel: str, series: list[dict[str, Any]], logx: bool = False,
           legend_left: bool = False) -> str:
    """One plot panel as SVG elements: the frame at (x0, y0) of size w × h, ranges xr and yr (x on a
    log scale with logx), title, axis labels, ticks, and the legend (top right; top left with
    legend_left).

    Each series is a dict with "x", "y", "label" and optionally "color"; "kind": "line" draws a
    polyline ("dash": dashed), any other kind markers ("symbol": "circle" (default), "circle-open",
    "square" or "star") with optional error bars "err".
    """
    def X(v: float) -> float:
        f = (math.log(v) - math.log(xr[0])) / (math.log(xr[1]) - math.log(xr[0])) if logx else \
            (v - xr[0]) / (xr[1] - xr[0])
        return x0 + f * w

    def Y(v: float) -> float:
        return y0 + h - (v - yr[0]) / (yr[1] - yr[0]) * h

    out = [f'<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="#444"/>',
           f'<text x="{x0 + w / 2}" y="{y0 - 8}" text-anchor="middle" font-size="13">{title}</text>',
           f'<text x="{x0 + w / 2}" y="{y0 + h + 34}" text-anchor="middle" font-size="12">{xlabel}</text>',
           f'<text x="{x0 - 42}" y="{y0 + h / 2}" text-anchor="middle" font-size="12" '
           f'transform="rotate(-90 {x0 - 42} {y0 + h / 2})">{ylabel}</text>']
    xt = [0.002, 0.01, 0.1, 1] if logx else list(np.linspace(xr[0], xr[1], 6))
    for v in xt:
        if xr[0] <= v <= xr[1]:
            out.append(f'<line x1="{X(v):.1f}" y1="{y0 + h}" x2="{X(v):.1f}" y2="{y0 + h + 4}" stroke="#444"/>'
                       f'<text x="{X(v):.1f}" y="{y0 + h + 16}" text-anchor="middle" font-size="10">{v:g}</text>')
    for v in np.linspace(yr[0], yr[1], 6):
        out.append(f'<line x1="{x0 - 4}" y1="{Y(v):.1f}" x2="{x0}" y2="{Y(v):.1f}" stroke="#444"/>'
                   f'<text x="{x0 - 6}" y="{Y(v) + 3:.1f}" text-anchor="end" font-size="10">{v:.3g}</text>')
    ly = y0 + 14
    for sr in series:
        col = sr.get("color", "#000")
        xs, ys = sr["x"], sr["y"]
        if sr.get("kind") == "line":
            pts = " ".join(f"{X(a):.1f},{Y(b):.1f}" for a, b in zip(xs, ys, strict=True))
            dash = ' stroke-dasharray="5,3"' if sr.get("dash") else ""
            out.append(f'<polyline points="{pts}" fill="none" stroke="{col}" stroke-width="1.6"{dash}/>')
        else:
            err = sr.get("err") or [0.0] * len(xs)
            sym = sr.get("symbol", "circle")
            for a, b, e in zip(xs, ys, err, strict=True):
                if e:
                    out.append(f'<line x1="{X(a):.1f}" y1="{Y(b - e):.1f}" x2="{X(a):.1f}" y2="{Y(b + e):.1f}" '
                               f'stroke="{col}"/>')
                if sym == "star":
                    out.append(f'<text x="{X(a):.1f}" y="{Y(b) + 6:.1f}" text-anchor="middle" font-size="18" '
                               f'fill="{col}">&#9733;</text>')
                elif sym == "square":
                    out.append(f'<rect x="{X(a) - 4:.1f}" y="{Y(b) - 4:.1f}" width="8" height="8" fill="{col}"/>')
                elif sym == "circle-open":
                    out.append(f'<circle cx="{X(a):.1f}" cy="{Y(b):.1f}" r="3.5" fill="none" stroke="{col}"/>')
                else:
                    out.append(f'<circle cx="{X(a):.1f}" cy="{Y(b):.1f}" r="3.5" fill="{col}"/>')
        lx, anchor = (x0 + 6, "start") if legend_left else (x0 + w - 6, "end")
        out.append(f'<text x="{lx}" y="{ly}" text-anchor="{anchor}" font-size="10" fill="{col}">'
                   f'{sr["label"]}</text>')
        ly += 13
    return "\n".join(out)
