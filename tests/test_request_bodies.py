"""Every request body refuses fields it does not know (422 naming them), never drops them silently.

A field a client believes it sent and the server ignored is how an option that matters (a procedure, a
limit, an operator) goes missing without a word; so the rule is checked over the whole API, route by
route, and once over the wire.
"""

from __future__ import annotations

from server.app import create_app
from server.config import ServerSettings
from tests.api_fixtures import server  # noqa: F401


def _refs(schema, components: dict, seen: set) -> None:
    """Every component schema a request body uses, following $ref, anyOf and the properties' schemas."""
    if isinstance(schema, dict):
        ref = schema.get("$ref")
        if ref:
            name = ref.rsplit("/", 1)[-1]
            if name not in seen:
                seen.add(name)
                _refs(components[name], components, seen)
        for value in schema.values():
            _refs(value, components, seen)
    elif isinstance(schema, list):
        for value in schema:
            _refs(value, components, seen)


def test_every_request_body_forbids_unknown_fields(tmp_path):
    """Checked on the OpenAPI schema: a model with extra="forbid" says additionalProperties: false."""
    spec = create_app(ServerSettings(db_path=str(tmp_path / "rig.db"))).openapi()
    components = spec["components"]["schemas"]
    bodies: dict[str, set] = {}
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            content = (operation.get("requestBody") or {}).get("content") or {}
            if "application/json" in content:
                seen: set = set()
                _refs(content["application/json"]["schema"], components, seen)
                bodies[f"{method.upper()} {path}"] = seen
    assert "POST /api/runs" in bodies and "POST /api/procedures" in bodies
    lenient = sorted({f"{route}: {name}" for route, names in bodies.items() for name in names
                      if components[name].get("type") == "object" and components[name].get("additionalProperties")
                      is not False})
    assert lenient == []


def test_an_unknown_field_is_named_in_the_answer(server):
    for path, body in [("/api/runs", {"stand_id": "sim-1", "probe_serial": "X", "procedur": "yan2017-fast"}),
                       ("/api/certificates/1/revoke", {"reason": "a typo in the serial", "by": "someone else"})]:
        answer = server.post(path, "admin", json=body)
        assert answer.status_code == 422, answer.text
        assert ("procedur" if "runs" in path else "by") in answer.json()["detail"]
