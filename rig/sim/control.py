"""The simulator's control socket: JSON lines on 127.0.0.1, one request object per line, one reply per line.

Tests in another process switch faults with it while `rig sim` runs; ``send`` is the client.
Commands (docs/protocols.md): {"cmd": "ping"}, {"cmd": "endpoints"},
{"cmd": "fault", "stand": "sim-1"|1|null, "fault": NAME, "value": V}, {"cmd": "clear", "stand": ...},
{"cmd": "faults", "stand": ...}, {"cmd": "state", "stand": ...}, {"cmd": "truth", "stand": ...}.
Replies are {"ok": true, ...} or {"ok": false, "error": "..."}.
"""

from __future__ import annotations

import asyncio
import json
import socket

from rig.errors import InvalidInput


class ControlServer:
    def __init__(self, line, host: str = "127.0.0.1", port: int = 0):
        self.line = line
        self.host = host
        self.requested_port = port
        self.port = 0
        self._server = None

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._serve, self.host, self.requested_port, reuse_address=True)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while True:
                raw = await reader.readline()
                if not raw:
                    break
                try:
                    request = json.loads(raw)
                    if not isinstance(request, dict):
                        raise InvalidInput("a request is a JSON object")
                    reply = {"ok": True, **self.line.control(request)}
                except (ValueError, KeyError, TypeError, IndexError) as error:
                    reply = {"ok": False, "error": str(error)}
                writer.write(json.dumps(reply).encode() + b"\n")
                await writer.drain()
        except ConnectionError:
            pass
        finally:
            writer.close()

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()


def send(address: str, request: dict, timeout_s: float = 2.0) -> dict:
    """Send one request to a simulator's control socket ("HOST:PORT") and return its reply.

    Raises RuntimeError with the simulator's message if the reply says ok: false.
    """
    host, _, port = address.rpartition(":")
    with socket.create_connection((host, int(port)), timeout=timeout_s) as connection:
        connection.sendall(json.dumps(request).encode() + b"\n")
        data = b""
        while not data.endswith(b"\n"):
            chunk = connection.recv(65536)
            if not chunk:
                break
            data += chunk
    reply = json.loads(data)
    if not reply.get("ok"):
        raise RuntimeError(f"simulator at {address}: {reply.get('error', 'request failed')}")
    return reply
