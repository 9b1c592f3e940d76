"""docs/certificate.schema.json describes what build() makes (checked with a small validator of the
subset of JSON Schema the file uses, since jsonschema is not a dependency)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from rig.certificates import content, signing
from tests.certificate_demo import simulated_facts

SCHEMA = json.loads((Path(__file__).resolve().parents[1] / "docs" / "certificate.schema.json").read_text())
TYPES = {"object": dict, "array": list, "string": str, "integer": int, "number": (int, float), "null": type(None),
         "boolean": bool}


def problems(value, schema, where="$") -> list[str]:
    if "$ref" in schema:
        schema = SCHEMA["$defs"][schema["$ref"].rsplit("/", 1)[1]]
    found = []
    if "const" in schema and value != schema["const"]:
        return [f"{where}: {value!r} != {schema['const']!r}"]
    if "enum" in schema and value not in schema["enum"]:
        return [f"{where}: {value!r} not in {schema['enum']}"]
    types = schema.get("type")
    if types is not None:
        types = [types] if isinstance(types, str) else types
        ok = any(isinstance(value, TYPES[t]) and not (t in ("integer", "number") and isinstance(value, bool))
                 for t in types)
        if not ok:
            return [f"{where}: {type(value).__name__} is not {types}"]
    if isinstance(value, dict):
        found += [f"{where}: lacks {key}" for key in schema.get("required", []) if key not in value]
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                found += problems(value[key], sub, f"{where}.{key}")
        extra = schema.get("additionalProperties")
        if isinstance(extra, dict):
            for key in set(value) - set(schema.get("properties", {})):
                found += problems(value[key], extra, f"{where}.{key}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0):
            found.append(f"{where}: fewer than {schema['minItems']} items")
        if "items" in schema:
            for i, item in enumerate(value):
                found += problems(item, schema["items"], f"{where}[{i}]")
    if isinstance(value, str) and "pattern" in schema and not re.search(schema["pattern"], value):
        found.append(f"{where}: {value!r} does not match {schema['pattern']}")
    if isinstance(value, str) and len(value) < schema.get("minLength", 0):
        found.append(f"{where}: too short")
    return found


@pytest.mark.parametrize("verified", [True, False])
def test_built_certificates_match_the_schema(verified):
    facts = simulated_facts(11)
    if not verified:
        facts["verification"] = None
    body = content.build(number="RIG-2026-000042", authorised_by={"name": "qa", "role": "qa"},
                         result=None if verified else "fail", **facts)
    certificate = signing.sign(body, Ed25519PrivateKey.generate(), signed_at=body["issued_at"])
    assert problems(certificate, SCHEMA) == []


def test_the_validator_catches_a_bad_certificate():
    facts = simulated_facts(11)
    body = content.build(number="RIG-2026-000042", authorised_by="qa", **facts)
    body["result"] = "maybe"
    del body["readings"][0]["ax"]
    found = problems(body, SCHEMA)
    assert any("result" in p for p in found) and any("lacks ax" in p for p in found)
    assert any("lacks signature" in p for p in found)
