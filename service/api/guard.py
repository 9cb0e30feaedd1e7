"""The door every request passes before FastAPI sees it (a pure ASGI middleware).

- A write without an ``X-API-Key`` header is refused (401) before a byte of its body is read, and so
  is an export (when ``exports_need_key``) without one: a crowd of anonymous export requests costs
  the server no thread, no database session (``/health`` stays quick beside them).
- The body is read here, counting the bytes actually received, so a chunked upload (no
  Content-Length) stops at ``max_body_bytes`` with a 413 like a declared one; the app then gets
  the buffered body.
- A JSON body with ``NaN`` or ``Infinity`` (Python's JSON reader accepts them, JSON does not, and a
  database's JSON column refuses them later) is a 422 naming the token.
- Its refusals are problem details (:mod:`service.api.errors`) like every other error.
- Every response carries security headers (no framing, no sniffing, a same-origin content policy).
"""

from __future__ import annotations

import json
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["Guard", "SECURITY_HEADERS"]

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
SECURITY_HEADERS = [
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
    # plotly.js sets inline styles and compiles its shaders' glue at run time
    (b"content-security-policy", b"default-src 'self'; script-src 'self' 'unsafe-eval'; "
                                 b"style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
                                 b"worker-src 'self' blob:; frame-ancestors 'none'; base-uri 'none'"),
]


class _NotJson(ValueError):
    pass


def _refuse_constant(token: str) -> Any:
    raise _NotJson(token)


class Guard:
    def __init__(self, app: ASGIApp, max_body_bytes: int, exports_need_key: bool = True) -> None:
        self.app, self.limit, self.exports_need_key = app, max_body_bytes, exports_need_key

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_secure(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), *SECURITY_HEADERS]}
            await send(message)

        headers = {k.lower(): v for k, v in scope.get("headers", [])}
        method = scope["method"]
        refused = self._refusal(scope, headers, method)
        if refused is not None:
            await _answer(send_secure, scope, *refused)
            return
        if method not in WRITE_METHODS:
            await self.app(scope, receive, send_secure)
            return
        body = await self._read(receive)
        if body is None:
            await _answer(send_secure, scope, 413, self._too_large(None))
            return
        problem = _constant_in(body) if b"json" in headers.get(b"content-type", b"").lower() else None
        if problem is not None:
            await _answer(send_secure, scope, 422, _invalid(
                ["body"], f"{problem} is not a number JSON allows: give finite numbers"))
            return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send_secure)

    def _refusal(self, scope: Scope, headers: dict[bytes, bytes], method: str) -> tuple[int, _Problem] | None:
        """The answer to a request refused before it is read: a NUL character, no key, a body declared too large."""
        nul = _nul_in(scope)
        if nul is not None:
            return 422, _invalid(nul, "must not contain a NUL character (U+0000): no text the catalog stores or "
                                      "compares holds one")
        if not headers.get(b"x-api-key") and scope["path"].startswith("/api/") and (
                method in WRITE_METHODS or (self.exports_need_key and _is_export(scope))):
            return 401, ("an X-API-Key header is required", None)
        declared = headers.get(b"content-length", b"")
        if declared.isdigit() and int(declared) > self.limit:
            return 413, self._too_large(int(declared))
        return None

    async def _read(self, receive: Receive) -> bytes | None:
        """The whole body, or None once more than the limit has arrived (or the client left)."""
        body = bytearray()
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            body += message.get("body", b"")
            if len(body) > self.limit:
                return None
            if not message.get("more_body", False):
                return bytes(body)

    def _too_large(self, declared: int | None) -> _Problem:
        size = f"of {declared} bytes " if declared is not None else ""
        return f"request body {size}exceeds the limit of {self.limit} bytes", None


def _nul_in(scope: Scope) -> list[str] | None:
    """Where a request's path or query holds a NUL character (PostgreSQL's text cannot: a DataError, a 500), as
    a validation error's location, else None."""
    from urllib.parse import parse_qsl

    if "\x00" in scope["path"]:
        return ["path"]
    query = scope.get("query_string", b"")
    if b"%00" not in query.lower() and b"\x00" not in query:
        return None
    for key, value in parse_qsl(query.decode("latin-1"), keep_blank_values=True):
        if "\x00" in key or "\x00" in value:
            return ["query", key.replace("\x00", "")[:60]]
    return ["query"]


def _is_export(scope: Scope) -> bool:
    """A knit export (but the one-section stitch map the dashboard shows) or a bulk download."""
    path = scope["path"]
    if path.endswith(("/export.csv", "/export.parquet")) or path.startswith("/api/v1/exports/"):
        return True
    return path.endswith("/export") and b"format=stitchmap" not in scope.get("query_string", b"")


def _constant_in(body: bytes) -> str | None:
    """``NaN``, ``Infinity`` or ``-Infinity`` when the JSON body holds one, else None."""
    if not body:
        return None
    try:
        json.loads(body, parse_constant=_refuse_constant)
    except _NotJson as exc:
        return str(exc)
    except (ValueError, RecursionError):
        return None  # FastAPI reports malformed JSON as usual
    return None


_Problem = tuple[str, list[dict[str, Any]] | None]
"""A refusal's detail and, for invalid fields, their list."""


def _invalid(loc: list[str], msg: str) -> _Problem:
    return f"{'.'.join(loc)}: {msg}", [{"loc": loc, "type": "value_error", "msg": msg}]


async def _answer(send: Send, scope: Scope, status: int, refusal: _Problem) -> None:
    from service.api.errors import MEDIA_TYPE, problem

    detail, errors = refusal
    content = problem(status, detail, kind="invalid-input" if errors else None, instance=scope["path"],
                      errors=errors)
    payload = json.dumps(content).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", MEDIA_TYPE.encode()), (b"content-length", str(len(payload)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": payload})
