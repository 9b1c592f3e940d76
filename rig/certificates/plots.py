"""Fig. 4-style error plots from a certificate's verification points, as PNG bytes (matplotlib, Agg).

Left: inclination error against stand inclination; right: toolface error against stand toolface
(points where toolface is not verified, |inclination| > 80°, are left out). The decision rule's
limits are drawn as dashed lines, so the plot shows the pass/fail margin at a glance.
Uses matplotlib's object API with the Agg canvas, never pyplot: safe in server threads.
"""

from __future__ import annotations

import io

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def error_plots_png(verification: dict, dpi: int = 150, size_in: tuple[float, float] = (7.2, 3.0)) -> bytes:
    points = verification.get("points") or []
    rule = verification.get("decision_rule") or {}
    figure = Figure(figsize=size_in, dpi=dpi)
    FigureCanvasAgg(figure)
    left, right = figure.subplots(1, 2)
    panels = (
        (left, "inclination_deg", "inclination_error_deg", rule.get("max_inclination_error_deg"),
         "stand inclination (deg)", "inclination error (deg)", (-90, 90)),
        (right, "toolface_deg", "toolface_error_deg", rule.get("max_toolface_error_deg"),
         "stand toolface (deg)", "toolface error (deg)", (0, 360)),
    )
    for axes, x_key, y_key, limit, x_label, y_label, x_range in panels:
        xs = [p[x_key] for p in points if p.get(y_key) is not None]
        ys = [p[y_key] for p in points if p.get(y_key) is not None]
        axes.scatter(xs, ys, s=14, color="#1f5fa8", zorder=3)
        if limit:
            for sign in (1, -1):
                axes.axhline(sign * limit, color="#b22222", linestyle="--", linewidth=0.9)
            span = max([limit * 1.3] + [abs(y) * 1.15 for y in ys])
            axes.set_ylim(-span, span)
        axes.axhline(0.0, color="0.6", linewidth=0.6)
        axes.set_xlim(*x_range)
        axes.set_xlabel(x_label, fontsize=8)
        axes.set_ylabel(y_label, fontsize=8)
        axes.tick_params(labelsize=7)
        axes.grid(True, linewidth=0.3, color="0.85")
    left.set_title("a) inclination error", fontsize=9)
    right.set_title("b) toolface error", fontsize=9)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
