"""Certificates: content (17025 §7.8), Ed25519 signing and checking, renderings (JSON, PDF, firmware file).

    content.build(...)          -> body dict (schema: docs/certificate-schema.md)
    signing.sign(body, key)     -> signed dict; signing.verify(cert, trusted_public_keys) -> (ok, reason)
    issue.issue_certificate(db, run_id, verification, authorised_by) -> {"id", "number", "certificate"}
    render.to_json(cert), pdf.render_pdf(cert, path), firmware.coefficient_file(cert)

signing.py needs nothing of rig: `python -m rig.certificates.signing CERT.json` checks a file offline.
"""

from rig.certificates.content import (CERTIFICATE_FORMAT, CERTIFICATE_FORMAT_VERSION, CertificateContentError,
                                      build, expanded_uncertainty_deg)
from rig.certificates.signing import (canonical_bytes, key_id, load_or_create_key, public_key_pem, sign,
                                      verify, verify_file)

__all__ = ["CERTIFICATE_FORMAT", "CERTIFICATE_FORMAT_VERSION", "CertificateContentError", "build",
           "expanded_uncertainty_deg", "canonical_bytes", "key_id", "load_or_create_key", "public_key_pem",
           "sign", "verify", "verify_file"]
