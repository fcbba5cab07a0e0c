"""Who may do what: the experimenter token (the Origin checks: app.web.origin).

The experimenter token guards `/admin` and every data endpoint. It comes from `TREASUREHUNT_ADMIN_TOKEN`,
or is generated at the first start (printed once by `serve`) and kept only as a SHA-256 hash in the
store (`app_config.admin_token_sha256`). A request carries it as `Authorization: Bearer TOKEN` or in the
HttpOnly cookie that `/admin/login` sets. No token → 401, a wrong one → 403.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from typing import TYPE_CHECKING, Annotated

from fastapi import Depends, HTTPException, Request
from pydantic import SecretStr
from starlette.requests import HTTPConnection

from app.web.deps import admin_token_hash

if TYPE_CHECKING:
    from app.store import Store

ADMIN_COOKIE = "treasurehunt_admin"
ADMIN_HASH_KEY = "admin_token_sha256"
APP_COOKIE_PREFIX = "treasurehunt_"  # the experimenter's cookie and every participant's (app.web.study)


def token_hash(token: str) -> str:
    # The token has ≥ 128 random bits, so a plain hash cannot be brute-forced; no salt or KDF needed.
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def ensure_admin_token(store: Store | None, configured: SecretStr | None) -> tuple[str, str | None]:
    """The hash to check against, and the new token when one was generated now (to print once)."""
    env_token = configured.get_secret_value() if configured is not None else None
    if env_token:
        return token_hash(env_token), None
    stored = store.get_config(ADMIN_HASH_KEY) if store is not None else None
    if stored:
        return stored, None
    token = secrets.token_urlsafe(24)  # 192 bits
    digest = token_hash(token)
    if store is not None:
        store.set_config(ADMIN_HASH_KEY, digest)
    return digest, token


def presented_token(conn: HTTPConnection) -> str | None:
    header = conn.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip() or None
    return conn.cookies.get(ADMIN_COOKIE) or None


def token_matches(conn: HTTPConnection, token: str) -> bool:
    return hmac.compare_digest(token_hash(token), admin_token_hash(conn))


def is_admin(conn: HTTPConnection) -> bool:
    token = presented_token(conn)
    return token is not None and token_matches(conn, token)


def require_admin(request: Request) -> None:
    token = presented_token(request)
    if token is None:
        raise HTTPException(
            401, "this needs the experimenter token", headers={"WWW-Authenticate": 'Bearer realm="admin"'}
        )
    if not token_matches(request, token):
        raise HTTPException(403, "the experimenter token is wrong")


AdminDep = Annotated[None, Depends(require_admin)]
