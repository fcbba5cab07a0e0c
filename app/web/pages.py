"""The pages: `/` (lobby), `/watch`, `/admin` (needs the experimenter token), viser's own client, the icon.

`/viser/` serves the prebuilt viser client from the viser wheel under this app's origin; pages open it
as `/viser/?websocket=ws(s)://<this host>/ws/viser/<scene id>` (the client opens its socket from a
`blob:` worker, so the URL must be absolute). `/admin` without a token answers 401 with a form to give
one; `/admin/login` checks it and sets an HttpOnly, SameSite=Strict cookie.
"""

from __future__ import annotations

from pathlib import Path

import viser
from fastapi import APIRouter, Form, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse

from app.web.auth import ADMIN_COOKIE, presented_token, token_matches
from app.web.deps import SettingsDep
from app.web.settings import Settings

router = APIRouter()
VISER_CLIENT = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"


def _page(settings: Settings, name: str, status_code: int = 200, message: str = "") -> HTMLResponse:
    html = (settings.static_dir / name).read_text(encoding="utf-8").replace("<!--MESSAGE-->", message)
    return HTMLResponse(html, status_code=status_code)


@router.get("/", include_in_schema=False)
def lobby(settings: SettingsDep) -> HTMLResponse:
    return _page(settings, "index.html")


@router.get("/watch", include_in_schema=False)
def watch(settings: SettingsDep) -> HTMLResponse:
    return _page(settings, "watch.html")


@router.get("/admin", include_in_schema=False)
def admin(request: Request, settings: SettingsDep) -> HTMLResponse:
    token = presented_token(request)
    if token is None:
        return _page(settings, "login.html", 401)
    if not token_matches(request, token):
        return _page(settings, "login.html", 403, "That token is not the experimenter token.")
    return _page(settings, "admin.html")


@router.post("/admin/login", include_in_schema=False)
def login(request: Request, settings: SettingsDep, token: str = Form(..., max_length=200)):
    if not token_matches(request, token.strip()):
        return _page(settings, "login.html", 403, "That token is not the experimenter token.")
    response = RedirectResponse("/admin", status_code=303)
    response.set_cookie(
        ADMIN_COOKIE, token.strip(), httponly=True, samesite="strict", secure=request.url.scheme == "https"
    )
    return response


@router.post("/admin/logout", include_in_schema=False)
def logout() -> RedirectResponse:
    response = RedirectResponse("/", status_code=303)
    response.delete_cookie(ADMIN_COOKIE)
    return response


@router.get("/favicon.ico", include_in_schema=False)
def favicon(settings: SettingsDep) -> FileResponse:
    # browsers ask every page's origin for it; without it each page load logs a 404
    return FileResponse(settings.static_dir / "favicon.ico", media_type="image/x-icon")


@router.get("/viser/", include_in_schema=False)
def viser_client() -> FileResponse:
    return FileResponse(VISER_CLIENT, media_type="text/html")
