"""The fleet of a probe model: its bias, scale and misalignment coefficients over the model's valid
certificates, outliers marked (GET /api/fleet, read). The math is rig.calibration.fleet.

A certificate's model is its item's model (`item.model`); certificates that name none are the fleet
"unknown". Only valid certificates count: a superseded one is replaced by its reissue, a revoked one withdrawn.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from pydantic import BaseModel

from rig.calibration.fleet import BIAS, MISALIGNMENT, SCALE, distribution
from server.auth import Principal, require
from server.db import request_db
from server.errors import declared
from server.permissions import READ

router = APIRouter(tags=["fleet"])
UNKNOWN = "unknown"
_VALID = ("SELECT c.id, c.number, c.probe_serial, c.issued_at, c.body, "
          "coalesce(json_extract(c.body, '$.item.model'), ?) AS model "
          "FROM certificate_status s JOIN certificates c ON c.id = s.id WHERE s.status = 'valid'")


class Fleet(BaseModel):
    models: list[dict[str, Any]]
    model: str | None
    certificates: list[dict[str, Any]]
    groups: dict[str, list[str]]
    coefficients: dict[str, dict[str, Any]]


@router.get("/fleet", response_model=Fleet, responses=declared(401, 403, 404, 422),
            summary="A probe model's coefficients over its valid certificates, with outliers (median, MAD)")
def fleet(request: Request, model: str | None = Query(None, max_length=100, description="the probe model "
                                                                                         f"({UNKNOWN!r}: none named)"),
          principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        counts = [{"model": m, "certificates": n} for m, n in db.execute(
            f"SELECT model, COUNT(*) FROM ({_VALID}) GROUP BY model ORDER BY COUNT(*) DESC, model", [UNKNOWN])]
        if not counts:
            return {"models": [], "model": None, "certificates": [], "groups": {}, "coefficients": {}}
        chosen = model or counts[0]["model"]
        if chosen not in {c["model"] for c in counts}:
            raise HTTPException(404, f"no valid certificates of probe model {chosen!r}; models: "
                                     f"{', '.join(c['model'] for c in counts)}")
        rows = list(db.query(
            f"SELECT id, number, probe_serial, issued_at, json_extract(body, '$.coefficients.coefficients') AS "
            f"coefficients FROM ({_VALID}) WHERE model = ? ORDER BY issued_at, id", [UNKNOWN, chosen]))
    certificates = [{key: row[key] for key in ("id", "number", "probe_serial", "issued_at")} for row in rows]
    parsed = [json.loads(row["coefficients"] or "{}") or {} for row in rows]
    coefficients = {}
    for name in BIAS + SCALE + MISALIGNMENT:
        values, owners = [], []
        for index, row_coefficients in enumerate(parsed):
            entry = row_coefficients.get(name)
            if isinstance(entry, dict) and isinstance(entry.get("value"), (int, float)):
                values.append(float(entry["value"]))
                owners.append(index)
        stats = distribution(values)
        coefficients[name] = {**{k: stats[k] for k in ("count", "median", "mad", "min", "max")},
                              "values": [{"certificate_id": rows[i]["id"], "value": v, "z": z,
                                          "outlier": j in stats["outliers"]}
                                         for j, (i, v, z) in enumerate(zip(owners, values, stats["z"]))]}
    return {"models": counts, "model": chosen, "certificates": certificates,
            "groups": {"bias": list(BIAS), "scale": list(SCALE), "misalignment": list(MISALIGNMENT)},
            "coefficients": coefficients}
