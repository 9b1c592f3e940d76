"""The one way the ASGI middlewares (body limit, request timeout) answer a request they refuse."""

from __future__ import annotations


async def send_json_and_close(send, status: int, body: bytes) -> None:
    """A complete JSON response that also closes the connection: the request's body, whole or not,
    is not read any further, so the connection cannot be reused for a next request."""
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})
