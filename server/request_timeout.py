"""A request whose headers or body do not arrive in time is answered 408 and its connection closed.

Why: uvicorn's h11 server has a keep-alive timeout between requests but none while a request is
being received, so a client that sends half its headers, or a body one byte a minute, holds a
connection (and a worker's memory) open for ever; a few hundred such clients fill the server.

Two parts, one limit (`rig serve --request-timeout-s`, default 30 s):
- `RequestBodyTimeout`, pure ASGI around receive(): once the headers are in, the whole body must
  arrive within the limit, else the caller gets 408 (with `Connection: close`) and the application
  sees the client gone. Only while the body is incomplete: a finished request's receive() (which a
  live-event stream awaits to learn of a disconnect) is left alone.
- `header_timeout_protocol(timeout_s)`, a uvicorn h11 protocol: from a connection's first moment (or
  a request's first byte after a keep-alive pause) the request line and headers must be complete
  within the limit, else it writes 408 and closes. It also closes, a second later, a connection whose
  body is still incomplete after the limit, in case the application never read it.
"""

from __future__ import annotations

import asyncio
import json

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from server.asgi_replies import send_json_and_close

DEFAULT_TIMEOUT_S = 30.0
#: The protocol's backstop for an unfinished body comes this long after the ASGI 408.
BACKSTOP_GRACE_S = 1.0


def _timeout_body(timeout_s: float) -> bytes:
    return json.dumps({"detail": f"the request was not complete within {timeout_s:g} s; send it again, "
                                 "all at once"}).encode()


def raw_408(timeout_s: float) -> bytes:
    """A whole 408 response as bytes, for the protocol layer (no ASGI cycle exists yet)."""
    body = _timeout_body(timeout_s)
    return (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/json\r\nconnection: close\r\n"
            b"content-length: " + str(len(body)).encode() + b"\r\n\r\n" + body)


class RequestBodyTimeout:
    def __init__(self, app, timeout_s: float = DEFAULT_TIMEOUT_S):
        self.app = app
        self.timeout_s = float(timeout_s)

    async def _refuse(self, send) -> None:
        body = _timeout_body(self.timeout_s)
        await send_json_and_close(send, 408, body)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.timeout_s
        body_done = timed_out = started = False

        async def timed_receive():
            nonlocal body_done, timed_out
            if timed_out:
                return {"type": "http.disconnect"}
            if body_done:
                return await receive()
            try:
                message = await asyncio.wait_for(receive(), max(0.0, deadline - loop.time()))
            except TimeoutError:
                timed_out = True
                if not started:
                    await self._refuse(send)
                return {"type": "http.disconnect"}
            if message["type"] != "http.request" or not message.get("more_body", False):
                body_done = True
            return message

        async def guarded_send(message):
            nonlocal started
            if timed_out:
                return  # the 408 was the answer; whatever the application says after it is dropped
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        await self.app(scope, timed_receive, guarded_send)


class _HeaderTimeoutH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a deadline on receiving each request (see the module docstring).

    It uses H11Protocol's attributes conn (the h11 state), cycle, transport and loop, as uvicorn 0.56
    has them (pinned); tests/test_web_hardening.py sends half a request over a socket to check it."""

    timeout_s = DEFAULT_TIMEOUT_S

    def connection_made(self, transport) -> None:  # type: ignore[override]
        self._deadline_timer: asyncio.TimerHandle | None = None
        self._deadline_kind: str | None = None
        super().connection_made(transport)
        self._watch()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        self._watch()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if self.conn.their_state is h11.IDLE and not self.conn.trailing_data[0]:
            self._stop()  # idle between requests: uvicorn's keep-alive timeout owns the connection now
        else:
            self._watch()  # a pipelined request, or a body still coming

    def connection_lost(self, exc) -> None:
        self._stop()
        super().connection_lost(exc)

    def _watch(self) -> None:
        state = self.conn.their_state
        kind = "headers" if state is h11.IDLE else "body" if state is h11.SEND_BODY else None
        if kind is None or self.transport.is_closing():
            return self._stop()
        if kind != self._deadline_kind:
            self._stop()
            delay_s = self.timeout_s if kind == "headers" else self.timeout_s + BACKSTOP_GRACE_S
            self._deadline_timer = self.loop.call_later(delay_s, self._deadline_passed)
            self._deadline_kind = kind

    def _stop(self) -> None:
        if getattr(self, "_deadline_timer", None) is not None:
            self._deadline_timer.cancel()
        self._deadline_timer, self._deadline_kind = None, None

    def _deadline_passed(self) -> None:
        kind = self._deadline_kind
        self._deadline_timer, self._deadline_kind = None, None
        if self.transport.is_closing():
            return
        answered = self.cycle is not None and self.cycle.response_started and kind == "body"
        if not answered:
            self.transport.write(raw_408(self.timeout_s))
        self.transport.close()


def header_timeout_protocol(timeout_s: float) -> type[H11Protocol]:
    """The h11 protocol class for uvicorn.Config(http=...), with this limit on receiving a request."""
    return type("HeaderTimeoutH11Protocol", (_HeaderTimeoutH11Protocol,), {"timeout_s": float(timeout_s)})
