"""Certificates: content (17025 §7.8), Ed25519 signing and checking, renderings (JSON, PDF, firmware file).

    content.build(...)          -> body dict (schema: docs/certificate-schema.md)
    signing.sign(body, key)     -> signed dict; signing.verify(cert, trusted_public_keys) -> (ok, reason)
    issue.issue_certificate(db, run_id, verification, authorised_by) -> {"id", "number", "certificate"}
    render.to_json(cert), pdf.render_pdf(cert, path), firmware.certificate_coefficient_file(cert)

signing.py needs nothing of rig: `python -m rig.certificates.signing CERT.json` checks a file offline.
The names below are loaded on first use, so importing this package stays cheap (no reportlab or
matplotlib until a PDF is made) and `python -m rig.certificates.signing` runs cleanly.
"""

from importlib import import_module

_EXPORTS = {
    "CERTIFICATE_FORMAT": "content", "CERTIFICATE_FORMAT_VERSION": "content", "CertificateContentError": "content",
    "build": "content", "expanded_uncertainty_deg": "content",
    "canonical_bytes": "signing", "key_id": "signing", "load_or_create_key": "signing", "public_key_pem": "signing",
    "sign": "signing", "verify": "signing", "verify_file": "signing",
    "issue_certificate": "issue", "reissue_certificate": "issue",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'rig.certificates' has no attribute {name!r}")
    return getattr(import_module(f"rig.certificates.{module}"), name)
