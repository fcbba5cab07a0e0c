"""File downloads: their media types (declared so in the OpenAPI schema) and how a folder becomes a zip.

| response | media type | routes |
|---|---|---|
| `ZipResponse` | application/zip | a session's CSV (app.web.data), a study's export (app.web.studies) |
| `JsonLinesResponse` | application/x-ndjson | a session's event log (app.web.data) |
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from fastapi.responses import Response

from app.web.errors import ERROR_DESCRIPTION


class ZipResponse(Response):
    media_type = "application/zip"


class JsonLinesResponse(Response):
    media_type = "application/x-ndjson"


def download(response_class: type[Response], description: str) -> dict[int | str, dict[str, Any]]:
    """The OpenAPI `responses` of a route that answers a file of `response_class`'s media type (and, as
    every route, JSON refusals: app.web.errors)."""
    binary = {"type": "string", "format": "binary"}
    error = {"$ref": "#/components/schemas/Error"}
    return {
        200: {"description": description, "content": {response_class.media_type: {"schema": binary}}},
        "default": {"description": ERROR_DESCRIPTION, "content": {"application/json": {"schema": error}}},
    }


def attachment(filename: str) -> dict[str, str]:
    return {"Content-Disposition": f'attachment; filename="{filename}"'}


def zip_bytes(files: Iterable[tuple[Path, str]]) -> bytes:
    """A zip (deflated) of `(path, name in the zip)` pairs, in that order."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for path, name in files:
            zf.write(path, name)
    return buf.getvalue()
