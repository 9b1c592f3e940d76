"""Sequences: the pose lists a run can follow (GET /api/sequences, /api/sequences/{name})."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Query, Request

from rig.plans import sequences
from server.auth import Principal, require
from server.errors import ApiError, declared
from server.models import SequenceDetail, SequenceSummary
from server.permissions import READ

router = APIRouter(tags=["sequences"])


@router.get("/sequences", response_model=list[SequenceSummary], responses=declared(401, 403, 422),
            summary="List sequences (purpose=calibration for what a run can start with)")
def list_sequences(purpose: str | None = Query(None, pattern="^(calibration|verification)$"),
                   principal: Principal = Depends(require(READ))) -> list[dict]:
    found = []
    for name in sequences.available():
        try:
            summary = sequences.load(name).summary()
        except sequences.SequenceError:
            continue  # a broken file is reported when someone asks for it by name
        if purpose is None or summary["purpose"] == purpose:
            found.append(summary)
    return found


@router.get("/sequences/{name}", response_model=SequenceDetail, responses=declared(401, 403, 404),
            summary="One sequence with its poses")
def sequence(name: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    if name not in sequences.available():
        raise ApiError(404, "sequence_not_found", name=name)
    data = sequences.load(name).to_dict()
    data["pose_list"] = [dict(zip(("position", "inclination_deg", "toolface_deg", "azimuth_deg"), pose))
                         for pose in data["pose_list"]]
    return data
