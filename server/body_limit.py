"""A limit on request bodies: a body over max_bytes is refused with 413 and never read whole.

Pure ASGI, outside the routing: a Content-Length over the limit is answered at once, before the
body is read; a body without one (chunked) is counted as it arrives, and once it passes the limit
the application sees the client gone and the caller gets the 413. Nothing in this API takes more
than a few KiB (the largest body is a reason or a run's options), so 1 MiB is generous.
"""

from __future__ import annotations

import json

from server.asgi_replies import send_json_and_close


class BodySizeLimit:
    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = max_bytes

    async def _refuse(self, send, status: int = 413, detail: str | None = None) -> None:
        body = json.dumps({"detail": detail or f"the request body is larger than {self.max_bytes} bytes; "
                                               "send less (no request of this API needs that much)"}).encode()
        await send_json_and_close(send, status, body)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    length = int(value)
                except ValueError:
                    return await self._refuse(send, 400, "the Content-Length header is not a number")
                if length > self.max_bytes:
                    return await self._refuse(send)
        received = 0
        refused = False
        answered = False

        async def limited_receive():
            nonlocal received, refused
            if refused:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    refused = True
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message):
            nonlocal answered
            if refused:
                if not answered:
                    answered = True
                    await self._refuse(send)
                return  # whatever the application says after the body was cut off
            if message["type"] == "http.response.start":
                answered = True
            await send(message)

        await self.app(scope, limited_receive, guarded_send)
        if refused and not answered:
            await self._refuse(send)
