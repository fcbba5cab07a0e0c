"""Uploaded scenarios and parameter files of this process (`POST /api/uploads/...`), kept by random id until
the process restarts; a run names one as `upload:<id>` (app.web.runs)."""

from __future__ import annotations

import secrets
import threading
from collections import OrderedDict
from typing import Any, Literal

from fastapi import HTTPException


class Uploads:
    """The newest `limit` uploads, by random id."""

    def __init__(self, limit: int = 64) -> None:
        self._items: OrderedDict[str, dict[str, Any]] = OrderedDict()
        self._limit = limit
        self._lock = threading.Lock()

    def add(self, item: dict[str, Any]) -> str:
        upload_id = secrets.token_hex(8)
        with self._lock:
            self._items[upload_id] = item
            while len(self._items) > self._limit:
                self._items.popitem(last=False)
        return upload_id

    def get(self, upload_id: str, kind: Literal["scenario", "params"]) -> dict[str, Any]:
        with self._lock:
            item = self._items.get(upload_id)
        if item is None or item["kind"] != kind:
            raise HTTPException(
                404,
                f"no uploaded {kind} file {upload_id!r} (uploads last until the server "
                "restarts; upload it again)",
            )
        return item
