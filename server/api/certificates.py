"""Certificates: search, JSON, PDF, coefficient file, verify; reissue and revoke with a reason (qa).

A certificate never changes: a reissue is a new certificate naming the one it supersedes, a
revocation is a row. The PDF and the firmware file are renderings of the signed JSON, made on
request by rig.certificates.
"""

from __future__ import annotations

import datetime as dt
import json
import re

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.responses import JSONResponse, PlainTextResponse, Response
from starlette.concurrency import run_in_threadpool

from rig.certificates import signing
from rig.certificates.content import CertificateContentError
from rig.certificates.firmware import certificate_coefficient_file
from rig.certificates.pdf import pdf_stamp
from rig.certificates.render import to_json
from rig.errors import InvalidInput
from rig.runner.certificate_files import render_pdf
from rig.runner.certify import reissue_certificate, trusted_keys_for
from rig.store import (chain_numbers, find_certificates, get_certificate, list_stands, revoke_certificate,
                       stored_certificate)
from server.auth import Principal, record, require
from server.db import request_db
from server.downloads import content_disposition
from server.errors import ApiError, declared
from server.models import (CertificateDetail, CertificateSummary, FileVerification, Reason, Reissued, Revoked,
                           Verification)
from server.permissions import CERTIFY, EXPORT, READ

router = APIRouter(tags=["certificates"])

def _checked_id(certificate_id: str) -> str:
    """The id or number as given; ids SQLite cannot hold (too large, non-ASCII digits) answered as 404."""
    ascii_number = re.fullmatch(r"[0-9]+", certificate_id) is not None
    if (ascii_number and int(certificate_id) >= 2**63) or (certificate_id.isdigit() and not ascii_number):
        raise ApiError(404, "certificate_not_found", certificate_id=certificate_id)
    return certificate_id


def fetch(db, certificate_id: str) -> dict:
    """get_certificate of an id or number from a URL (404 for one that cannot exist)."""
    return get_certificate(db, _checked_id(certificate_id))


def _iso_date(value: str | None, name: str) -> str | None:
    if value is None or value == "":
        return None
    try:
        return dt.date.fromisoformat(value).isoformat()
    except ValueError:
        raise ApiError(422, "date_invalid", name=name) from None


def date_range(date_from: str | None, date_to: str | None) -> tuple[str | None, str | None]:
    """The two ISO dates of a filter, checked: 422 for a bad date or a range that ends before it starts."""
    start, end = _iso_date(date_from, "date_from"), _iso_date(date_to, "date_to")
    if start and end and end < start:
        raise HTTPException(422, f"date_to {end} is before date_from {start}: the range is reversed; "
                                 "swap the two dates")
    return start, end


def stand_ids_named(db, names: list[str] | None) -> list[str] | None:
    """The ids of the stands named (by name or id, any case); 422 naming every name that matches no stand."""
    wanted = [n.strip() for n in names or [] if n and n.strip()]
    if not wanted:
        return None
    stands = list_stands(db)
    ids, unknown = [], []
    for name in wanted:
        found = [s["id"] for s in stands if name.casefold() in (s["name"].casefold(), s["id"].casefold())]
        if found:
            ids += found
        else:
            unknown.append(name)
    if unknown:
        raise HTTPException(422, f"no stand named {', '.join(repr(n) for n in unknown)}; the stands are "
                                 f"{', '.join(s['name'] for s in stands) or 'none'}")
    return ids


@router.get("/certificates", response_model=list[CertificateSummary], responses=declared(401, 403, 422),
            summary="Search certificates by number or serial, issue date, stands, result and status (newest first)")
def search(request: Request,
           q: str | None = Query(None, max_length=64, description="part of the certificate number or probe serial, "
                                                                  "any case (sim0 finds SIM00001)"),
           serial: str | None = Query(None, max_length=64, description="the probe's serial, exactly"),
           date_from: str | None = Query(None, description="issued on or after (YYYY-MM-DD)"),
           date_to: str | None = Query(None, description="issued on or before (YYYY-MM-DD)"),
           stand: list[str] | None = Query(None, description="a stand's name (repeat for several)"),
           stand_id: str | None = Query(None, max_length=100),
           result: str | None = Query(None, pattern="^(pass|fail)$"),
           status: str | None = Query(None, pattern="^(valid|superseded|revoked)$"),
           run_id: int | None = Query(None, ge=1, le=2**62),
           limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0, le=2**62),
           principal: Principal = Depends(require(READ))) -> list[dict]:
    start, end = date_range(date_from, date_to)
    if stand and any(len(name) > 200 for name in stand):
        raise HTTPException(422, "a stand name is at most 200 characters")
    with request_db(request) as db:
        return find_certificates(db, serial or None, start, end, stand_id or None, result, status=status,
                                 run_id=run_id, q=(q or "").strip() or None, stand_ids=stand_ids_named(db, stand),
                                 limit=limit, offset=offset)


@router.get("/certificates/{certificate_id}", response_model=CertificateDetail, responses=declared(401, 403, 404),
            summary="A certificate as JSON: its status and the signed document")
def certificate(certificate_id: str, request: Request, principal: Principal = Depends(require(READ))) -> Response:
    with request_db(request) as db:
        status, body, signature = stored_certificate(db, _checked_id(certificate_id))
        status = chain_numbers(db, status)
    return Response(_detail_json(status, body, signature), media_type="application/json")


def _detail_json(status: dict, body: str, signature: dict) -> str:
    """CertificateDetail as JSON text, with the stored body put in as it is.

    Why not return the dict: parsing the 170 kB body and serialising it again through the response model
    was most of this request's time under load. The body is the canonical JSON of an object (never empty:
    a certificate has its fields), so the signature goes in before its closing brace.
    """
    summary = CertificateSummary.model_validate(status).model_dump_json()
    document = body[:-1] + ',"signature":' + json.dumps(signature, ensure_ascii=False) + "}"
    return summary[:-1] + ',"certificate":' + document + "}"


def _document(request: Request, certificate_id: str) -> dict:
    with request_db(request) as db:
        return fetch(db, certificate_id)["certificate"]


_PDF = {200: {"content": {"application/pdf": {}}, "description": "the certificate as an A4 PDF"}}
_TEXT = {200: {"content": {"text/plain": {}}, "description": "the firmware coefficient file (RIGCOEF 1)"}}
_JSON_FILE = {200: {"content": {"application/json": {}}, "description": "the signed certificate as a file"}}


@router.get("/certificates/{certificate_id}/pdf", response_class=Response,
            responses={**_PDF, **declared(401, 403, 404, 422)},
            summary="The certificate as PDF, in Chinese or English, stamped REVOKED or SUPERSEDED BY when it is")
def pdf(certificate_id: str, request: Request, download: bool = False,
        lang: str = Query("en", pattern="^(zh|en)$", description="zh: the Chinese certificate (校准证书); en"),
        principal: Principal = Depends(require(READ))) -> Response:
    with request_db(request) as db:
        row = chain_numbers(db, fetch(db, certificate_id))
    document = row.pop("certificate")
    disposition = "attachment" if download else "inline"
    # The stamp says what the certificate is now; the signed JSON it renders stays as issued.
    return Response(render_pdf(document, lang=lang, stamp=pdf_stamp(row)), media_type="application/pdf",
                    headers={"Content-Disposition": content_disposition(f"{document['number']}.pdf", disposition)})


@router.get("/certificates/{certificate_id}/coefficients", response_class=PlainTextResponse,
            responses={**_TEXT, **declared(401, 403, 404, 422)},
            summary="The coefficient file for the probe's firmware (qa, admin)")
def coefficients(certificate_id: str, request: Request, principal: Principal = Depends(require(EXPORT))) -> Response:
    document = _document(request, certificate_id)
    text = certificate_coefficient_file(document)
    with request_db(request) as db:
        record(db, principal, "certificate.export_coefficients", document["number"])
    return PlainTextResponse(text, headers={
        "Content-Disposition": content_disposition(f"{document['probe_serial']}-{document['number']}.coef")})


@router.get("/certificates/{certificate_id}/export", response_class=JSONResponse,
            responses={**_JSON_FILE, **declared(401, 403, 404)},
            summary="The signed certificate as a JSON file, checkable offline (qa, admin)")
def export(certificate_id: str, request: Request, principal: Principal = Depends(require(EXPORT))) -> Response:
    document = _document(request, certificate_id)
    with request_db(request) as db:
        record(db, principal, "certificate.export_json", document["number"])
    return Response(to_json(document), media_type="application/json",
                    headers={"Content-Disposition": content_disposition(f"{document['number']}.json")})


@router.get("/certificates/{certificate_id}/verify", response_model=Verification, responses=declared(401, 403, 404),
            summary="Check the certificate's signature against this installation's key")
def verify(certificate_id: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        row, body, signature = stored_certificate(db, _checked_id(certificate_id))
        # The stored body is the canonical text that was signed: checked as it is, one byte changed fails.
        intact, trusted, reason = signing.check_signed(body.encode("utf-8"), signature, trusted_keys_for(db))
    return {"id": row["id"], "number": row["number"], "valid_signature": intact, "trusted_key": bool(trusted),
            "reason": reason, "status": row["status"]}


@router.post("/certificates/{certificate_id}/reissue", response_model=Reissued, status_code=201,
             responses=declared(401, 403, 404, 409, 422),
             summary="Issue a new certificate superseding this one, with the reason (qa, admin)")
def reissue(certificate_id: str, body: Reason, request: Request,
            principal: Principal = Depends(require(CERTIFY))) -> dict:
    with request_db(request) as db:
        old = fetch(db, certificate_id)
        if old["status"] != "valid":
            raise HTTPException(409, f"certificate {old['number']} is {old['status']}; only a valid certificate "
                                     "can be reissued (reissue the newest of its chain)")
        try:
            issued = reissue_certificate(db, old["id"], body.reason, principal.name)
        except (CertificateContentError, InvalidInput) as error:  # the facts cannot make a certificate (not a bug)
            raise HTTPException(422, str(error)) from None
        record(db, principal, "certificate.reissue", old["number"], new_number=issued["number"],
               new_id=issued["id"], reason=body.reason)
    return {"id": issued["id"], "number": issued["number"], "supersedes": old["id"]}


@router.post("/certificates/{certificate_id}/revoke", response_model=Revoked, responses=declared(401, 403, 404, 409, 422),
             summary="Revoke the certificate, with the reason (qa, admin); it stays on record")
def revoke(certificate_id: str, body: Reason, request: Request,
           principal: Principal = Depends(require(CERTIFY))) -> dict:
    with request_db(request) as db:
        old = fetch(db, certificate_id)
        revocation_id = revoke_certificate(db, old["id"], principal.name, body.reason)  # no reason: InvalidInput (422)
        record(db, principal, "certificate.revoke", old["number"], reason=body.reason)
    return {"id": old["id"], "revocation_id": revocation_id, "status": "revoked"}


_CERTIFICATE_FILE = {"required": True, "description": "the certificate file's bytes, exactly as received "
                                                      "(a rig JSON certificate, UTF-8)",
                     "content": {"application/json": {"schema": {"type": "object"}}}}


@router.post("/certificates/verify", response_model=FileVerification,
             responses={**declared(401, 403, 422),
                        413: {"description": "The file is larger than the server takes (--max-body-kib)"}},
             openapi_extra={"requestBody": _CERTIFICATE_FILE},
             summary="Check a certificate file (the request body) against the keys this installation trusts")
async def verify_file(request: Request, principal: Principal = Depends(require(READ))) -> dict:
    """The body is the file itself, read strictly: a key twice in an object or a NaN is an INVALID certificate
    (200, valid false), a body that is not a JSON object at all is 422."""
    data = await request.body()
    if not data.strip():
        raise HTTPException(422, "send the certificate file (its JSON) as the request body")
    try:
        certificate = signing.parse_certificate(data)
    except signing.UnsignableContent as error:
        return signing.Verdict(False, False, False, None, str(error)).as_dict()
    except signing.CertificateFormatError as error:
        raise HTTPException(422, f"the file is not a certificate: {error}") from None

    def judge() -> dict:
        with request_db(request) as db:
            trusted = trusted_keys_for(db)
        return signing.verdict(certificate, trusted).as_dict()

    return await run_in_threadpool(judge)
