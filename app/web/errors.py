"""Errors as the client sees them: one body, `{"detail": ...}`, and the status of each refusal.

| raised | status | body, headers |
|---|---|---|
| `HTTPException(status, detail)` (a route's own refusal) | its status | `detail`: a sentence (404 of a |
|  |  | run's names: `{message, known}`) |
| a request that does not fit its model (FastAPI) | 422 | `detail`: a list of `{loc, msg, type}`, never |
|  |  | the input (FastAPI's own adds it: a 100 MB field came back whole); each part cut to a few hundred |
|  |  | characters, at most `MAX_VALIDATION_ERRORS` of them |
| `StudyClosed` | 403 | `detail`: the runner's sentence |
| `NotCurrent`, `Refused` | 409 | idem (the page shows a `Refused` sentence as it is) |
| `OpenElsewhere` | 409 | idem; `X-Study-Page: elsewhere` (another page runs the study: app.study.runner) |
| `TooEarly` | 425 | idem; `Retry-After` (s, rounded up) and `Retry-After-Ms` |
| `InvalidInput` | 422 | idem |
| `HuntsUnavailable` | 503 | idem; `Retry-After: 5` |
| anything else | 500 | `internal error`: no stack trace and no path reaches a client (the log has them) |

`HANDLERS` is registered by the app factory (app.web.factory); `ERROR_RESPONSES` documents the body
in the OpenAPI schema of every route (as its `default` response).
"""

from __future__ import annotations

import logging
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel

from app.live.hunts import HuntsUnavailable
from app.study.errors import InvalidInput, NotCurrent, OpenElsewhere, Refused, StudyClosed, TooEarly

log = logging.getLogger("treasurehunt.web")
PAGE_HEADER = "X-Study-Page"  # a participant page's id on each request; on a refusal, `elsewhere`


class Error(BaseModel):
    """Every error's body."""

    detail: str | list[dict[str, Any]] | dict[str, Any]


ERROR_DESCRIPTION = "a refusal, named in `detail` (app.web.errors)"
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    "default": {"model": Error, "description": ERROR_DESCRIPTION}
}

STATUS: dict[type[Exception], int] = {
    StudyClosed: 403,
    NotCurrent: 409,
    Refused: 409,
    OpenElsewhere: 409,
    TooEarly: 425,
    InvalidInput: 422,
    HuntsUnavailable: 503,
}


def _headers(exc: Exception) -> dict[str, str] | None:
    if isinstance(exc, TooEarly):
        return {"Retry-After": str(max(1, -(-exc.wait_ms // 1000))), "Retry-After-Ms": str(exc.wait_ms)}
    if isinstance(exc, HuntsUnavailable):
        return {"Retry-After": "5"}
    if isinstance(exc, OpenElsewhere):
        return {PAGE_HEADER: "elsewhere"}  # the page tells this refusal from the other 409s by it
    return None


async def refusal(_: Request, exc: Exception) -> JSONResponse:
    status = next(code for kind, code in STATUS.items() if isinstance(exc, kind))
    return JSONResponse({"detail": str(exc)}, status_code=status, headers=_headers(exc))


async def internal_error(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return JSONResponse({"detail": "internal error"}, status_code=500)


MAX_VALIDATION_ERRORS = 20
MAX_MSG_CHARS = 300  # a validator's message may quote the value (cut to 40 characters where it does)
MAX_LOC_CHARS = 100  # a location may be a key the client sent


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


async def invalid_request(_: Request, exc: Exception) -> JSONResponse:
    """A request that does not fit its model: where and why, without the input (errors above)."""
    assert isinstance(exc, RequestValidationError)
    problems = exc.errors()
    detail = [
        {
            "loc": [part if isinstance(part, int) else _cut(str(part), MAX_LOC_CHARS) for part in e["loc"]],
            "msg": _cut(str(e.get("msg", "")), MAX_MSG_CHARS),
            "type": _cut(str(e.get("type", "")), MAX_LOC_CHARS),
        }
        for e in problems[:MAX_VALIDATION_ERRORS]
    ]
    if len(problems) > MAX_VALIDATION_ERRORS:
        more = len(problems) - MAX_VALIDATION_ERRORS
        detail.append({"loc": [], "msg": f"and {more} more problems", "type": "too_many_errors"})
    return JSONResponse({"detail": detail}, status_code=422)


Handler = Callable[[Request, Exception], Awaitable[JSONResponse]]
HANDLERS: dict[type[Exception], Handler] = (
    {kind: refusal for kind in STATUS}
    | {RequestValidationError: invalid_request}
    | {Exception: internal_error}
)
