"""Certificates, pure: content (17025 §7.8), Ed25519 signing and checking, renderings (JSON, PDF, firmware file).

    content.build(...)          -> body dict (schema: docs/certificate-schema.md)
    signing.sign(body, key)     -> signed dict; signing.verify(cert, trusted_public_keys) -> (ok, reason)
    render.to_json(cert), pdf.render_pdf(cert) -> bytes, firmware.certificate_coefficient_file(cert)

No store and no file here: issuing (number, signature and row in one transaction) is rig.runner.certify,
the installation's keys and key folder rig.runner.keyring, the laboratory block rig.runner.laboratory, the
files (write_json, render_pdf to a path, the system's CJK font) rig.runner.certificate_files. The one
exception is signing.py as the standalone offline verifier: it reads the certificate and key files it is
given (docs/architecture.md).

Import the module you need (from rig.certificates import content, signing): this package imports
none of them, so importing it stays cheap (no reportlab or matplotlib until a PDF is made) and
`python -m rig.certificates.signing CERT.json` runs cleanly (signing.py needs nothing of rig).
"""
