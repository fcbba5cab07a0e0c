"""`treasurehunt serve`: the web app (lobby, watch, admin) on uvicorn, with an embedded SQLite store.

Prints the URL to open and, on the first start without `TREASUREHUNT_ADMIN_TOKEN`, the experimenter
token (once: only its hash is kept). Ctrl-C or SIGTERM stops it cleanly: runs end, rows are committed,
viser servers stop.
"""

from __future__ import annotations

import argparse
import sys

WS_MAX_CLIENT_FRAME_BYTES = 64 * 1024  # uvicorn's default is 16 MiB


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "serve",
        help="start the web app (watch robot strategies live; experimenter pages)",
        description="Start the web app on uvicorn. Data go to an SQLite database in --data-dir unless "
        "--database-url (or TREASUREHUNT_DATABASE_URL) names another, e.g. postgresql+psycopg://user@host/db.",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument(
        "--data-dir", default=None, help="where the SQLite database lives (default ./treasurehunt-data)"
    )
    p.add_argument(
        "--database-url", default=None, help="SQLAlchemy URL of the database (overrides --data-dir)"
    )
    p.add_argument(
        "--hunt-workers",
        type=int,
        default=None,
        help="processes the participants' hunts run in (default: TREASUREHUNT_HUNT_WORKERS, else one per "
        "core; 0: in the server's own process)",
    )
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from app.live.viser_internals import ExitZeroServer
    from app.store import Store, database_url_for
    from app.web.auth import ensure_admin_token
    from app.web.factory import create_app
    from app.web.settings import Settings

    if not 0 < args.port < 65536:
        raise ValueError(f"--port must be between 1 and 65535, got {args.port}")
    overrides = {}
    if args.data_dir is not None:
        overrides["data_dir"] = args.data_dir
    if args.database_url is not None:
        overrides["database_url"] = args.database_url
    if args.hunt_workers is not None:
        overrides["hunt_workers"] = args.hunt_workers
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:  # a bad TREASUREHUNT_* variable: name it, without pydantic's noise
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise ValueError(f"settings (TREASUREHUNT_* environment variables): {problems}") from None
    url = database_url_for(settings.data_dir, settings.database_url)
    # Open the store once here, so that a bad URL fails before uvicorn starts and a new token is printed.
    store = Store(url)
    try:
        _, new_token = ensure_admin_token(store, settings.admin_token)
    finally:
        store.close()
    shown = "localhost" if args.host in ("0.0.0.0", "::") else args.host
    print(f"Treasure Hunt Lab on http://{shown}:{args.port}/  (data: {_safe(url)})")
    if new_token:
        print(f"Experimenter token (shown once; keep it): {new_token}")
    sys.stdout.flush()
    config = uvicorn.Config(
        create_app(settings, warm_hunt_workers=True),
        host=args.host,
        port=args.port,
        # deflate doubles the viser relay's CPU (docs/architecture.md, "viser")
        ws_per_message_deflate=False,
        # every client message of the app's sockets is small (the relay passes ≤ 512 bytes, /ws/runs 4 KiB):
        # a bigger frame is refused from its header (1009), before its payload is read
        ws_max_size=WS_MAX_CLIENT_FRAME_BYTES,
        log_level="warning",
    )
    ExitZeroServer(config).run()
    print("Treasure Hunt Lab stopped: runs ended, rows committed.")
    return 0


def _safe(url: str) -> str:
    """The URL without a password."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)
