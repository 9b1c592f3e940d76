"""Control charts of a stand's health: Shewhart individuals charts with upper-side run rules (no I/O).

ISO/IEC 17025 §7.7 asks a laboratory to monitor the validity of its results. Every run already
estimates the stand's pose error and the probe noise from its residuals (rig.calibration.outliers) and
measures its verification errors; charting them run after run shows a stand that wears before its
certificates start to fail. docs/stand-health.md explains the rule and why it was chosen.

The rule, in short:
- Baseline: the first BASELINE_RUNS points (of the stand, or after QA restarted the baseline). Centre line
  = their mean; sigma = mean moving range / d2 (d2 = 1.128 for ranges of two consecutive points), the
  individuals chart's estimate, which a slow drift inflates less than the plain standard deviation does.
- Every later point is judged, on the upper side only (a stand that got better is no risk to results):
  "3sigma"       the point is above centre + 3 sigma (Western Electric rule 1);
  "2of3_2sigma"  it and at least one of the two judged points before it are above centre + 2 sigma (rule 2);
  "8_above"      it and the seven judged points before it are all above the centre line (rule 4: drift).
- Judged metrics are the stand's: pose_error_deg and the verification RMS errors. probe_noise is charted
  with its limits but never judged: it belongs to whichever probe was on the stand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

BASELINE_RUNS = 5
#: d2 of the range of two consecutive points (ASTM / Montgomery table): sigma = mean moving range / d2.
D2_PAIRS = 1.128
METRICS = ("pose_error_deg", "probe_noise", "verification_rms_inclination_deg", "verification_rms_toolface_deg")
JUDGED_METRICS = ("pose_error_deg", "verification_rms_inclination_deg", "verification_rms_toolface_deg")
RULES = {
    "3sigma": "above centre + 3 sigma",
    "2of3_2sigma": "2 of the last 3 points above centre + 2 sigma",
    "8_above": "8 points in a row above the centre line (drift)",
}
RUN_LENGTH = 8


@dataclass(frozen=True)
class Limits:
    center: float
    sigma: float

    @property
    def ucl(self) -> float:
        return self.center + 3.0 * self.sigma

    @property
    def upper_2sigma(self) -> float:
        return self.center + 2.0 * self.sigma

    @property
    def lcl(self) -> float:
        return max(0.0, self.center - 3.0 * self.sigma)

    def as_dict(self) -> dict:
        return {"center": self.center, "sigma": self.sigma, "ucl": self.ucl, "upper_2sigma": self.upper_2sigma,
                "lcl": self.lcl}


def individuals_limits(values: list[float | None]) -> Limits | None:
    """Centre and sigma (mean moving range / d2) of the baseline's values; None with fewer than two values."""
    present = [float(v) for v in values if v is not None and math.isfinite(v)]
    if len(present) < 2:
        return None
    center = sum(present) / len(present)
    ranges = [abs(b - a) for a, b in zip(present, present[1:])]
    sigma = sum(ranges) / len(ranges) / D2_PAIRS
    if sigma <= 0.0:  # identical values: any rise is news, but not a division by zero
        sigma = max(abs(center) * 1e-6, 1e-12)
    return Limits(center, sigma)


def broken_rules(history: list[float | None], limits: Limits) -> list[str]:
    """The rules the last of ``history`` (the judged points so far, oldest first) breaks."""
    value = history[-1]
    if value is None or not math.isfinite(value):
        return []
    broken = []
    if value > limits.ucl:
        broken.append("3sigma")
    last3 = [v for v in history[-3:] if v is not None]
    if value > limits.upper_2sigma and sum(v > limits.upper_2sigma for v in last3) >= 2:
        broken.append("2of3_2sigma")
    last_run = history[-RUN_LENGTH:]
    if len(last_run) == RUN_LENGTH and all(v is not None and v > limits.center for v in last_run):
        broken.append("8_above")
    return broken


def judge(points: list[dict], baseline_start: int = 0, baseline_runs: int = BASELINE_RUNS) -> tuple[list[dict], dict]:
    """Mark each point (dicts with the METRICS) with ``out_of_control`` and ``rules``; return (points, limits).

    Points before ``baseline_start`` are history from before a restarted baseline: neither used nor
    judged. The baseline is the next ``baseline_runs`` points; every point after it is judged.
    """
    baseline = points[baseline_start:baseline_start + baseline_runs]
    complete = len(baseline) >= baseline_runs
    metric_limits = {name: individuals_limits([p.get(name) for p in baseline]) if complete else None
                     for name in METRICS}
    judged_history: dict[str, list] = {name: [] for name in JUDGED_METRICS}
    marked = []
    for index, point in enumerate(points):
        rules: list[str] = []
        if complete and index >= baseline_start + baseline_runs:
            for name in JUDGED_METRICS:
                judged_history[name].append(point.get(name))
                if metric_limits[name] is not None:
                    rules += [f"{name}:{rule}" for rule in broken_rules(judged_history[name], metric_limits[name])]
        marked.append({**point, "out_of_control": bool(rules), "rules": rules})
    limits = {
        "method": "Shewhart individuals chart (sigma = mean moving range / 1.128), upper side, Western Electric "
                  "rules 1, 2 and 4; baseline: the first runs of the stand (docs/stand-health.md)",
        "baseline_runs": baseline_runs,
        "baseline_run_ids": [p.get("run_id") for p in baseline],
        "status": "monitoring" if complete else "baseline",
        "rules": RULES,
        "judged": list(JUDGED_METRICS),
        "metrics": {name: (value.as_dict() if value else None) for name, value in metric_limits.items()},
    }
    return marked, limits
