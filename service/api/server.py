"""The HTTP server's protocol: uvicorn's, with a deadline for each request head.

uvicorn closes idle keep-alive connections (``timeout_keep_alive``) but waits forever for
the first request of a new connection and for a head sent byte by byte, so idle or
half-open connections accumulate up to the file-descriptor limit, after which nothing
(``/health`` included) is answered. :func:`protocol_class` adds the missing deadline: a
connection whose request head is not complete ``header_timeout_s`` after it opened, or after
its request began, is closed; and a request uvicorn cannot parse (an unknown method, a
malformed request line) is answered with the service's JSON error document, not plain text.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

__all__ = ["protocol_class"]


def protocol_class(header_timeout_s: float) -> type[asyncio.Protocol] | str:
    """uvicorn's httptools protocol with the head deadline (``"h11"`` without httptools:
    uvicorn's own, without it).

    Parameters
    ----------
    header_timeout_s : float
        Seconds a request head may take, from the connection's start or the request's first
        byte.
    """
    try:
        from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
    except ImportError:  # pragma: no cover - httptools is in the service's dependencies
        return "h11"

    class HeadDeadlineProtocol(HttpToolsProtocol):
        """:class:`HttpToolsProtocol` closing connections whose request head is late."""

        _head_timer: asyncio.TimerHandle | None = None

        def _arm(self) -> None:
            self._disarm()
            self._head_timer = self.loop.call_later(header_timeout_s, self._late)

        def _disarm(self) -> None:
            if self._head_timer is not None:
                self._head_timer.cancel()
                self._head_timer = None

        def _late(self) -> None:
            self._head_timer = None
            if not self.transport.is_closing():
                self.transport.close()

        def connection_made(self, transport: Any) -> None:
            super().connection_made(transport)
            self._arm()

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm()
            super().connection_lost(exc)

        def on_message_begin(self) -> None:
            super().on_message_begin()
            self._arm()

        def on_headers_complete(self) -> None:
            self._disarm()
            super().on_headers_complete()

        def send_400_response(self, msg: str) -> None:
            """uvicorn's answer to a request it cannot parse (an unknown method, a malformed
            request line or header), as the service's JSON error document."""
            body = json.dumps(
                {"detail": f"invalid HTTP request: {msg.rstrip('.')}", "field": "request"}
            ).encode("ascii")
            head = [b"HTTP/1.1 400 Bad Request\r\n"]
            for name, value in self.server_state.default_headers:
                head.append(name + b": " + value + b"\r\n")
            head.append(b"content-type: application/json\r\n")
            head.append(b"content-length: " + str(len(body)).encode("ascii") + b"\r\n")
            head.append(b"connection: close\r\n\r\n")
            self.transport.write(b"".join(head) + body)
            self.transport.close()

    return HeadDeadlineProtocol
