"""nginx in front of several `treasurehunt serve` instances: prints its configuration (docs/app.md,
"Several app instances"; the configuration and the routing it does are testkit/nginx.py's).

    python tools/nginx.py a=8001 b=8002 --listen 80        # the http-level part (for /etc/nginx/conf.d/)
    python tools/nginx.py a=10.0.0.5:8000 b=10.0.0.6:8000  # instances on other machines
    python tools/nginx.py a=8001 b=8002 --full RUN_DIR      # a whole nginx.conf with its files in RUN_DIR
"""

from __future__ import annotations

import argparse

from testkit.nginx import nginx_config, nginx_http_config


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("instances", nargs="+", help="NAME=PORT or NAME=HOST:PORT, one per app instance")
    parser.add_argument("--listen", type=int, default=80, help="the port nginx listens on (default 80)")
    parser.add_argument(
        "--full", metavar="RUN_DIR", help="print a whole nginx.conf with its files in RUN_DIR"
    )
    args = parser.parse_args(argv)
    instances: dict[str, int | str] = {}
    for item in args.instances:
        name, _, where = item.partition("=")
        if not where:
            parser.error(f"an instance is NAME=PORT or NAME=HOST:PORT, got {item!r}")
        instances[name] = int(where) if where.isdigit() else where
    if args.full:
        print(nginx_config(instances, args.listen, args.full), end="")
    else:
        print(nginx_http_config(instances, args.listen), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
