"""Subcommands of the `treasurehunt` CLI, one module each (see `app.cli`)."""

from __future__ import annotations

from pathlib import Path


def output_path(text: str, option: str) -> Path:
    """The path an option writes to, its folder created (a newcomer's `--log out/a.jsonl` just works)."""
    path = Path(text)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{option} {text}: cannot create its folder ({exc.strerror or exc})") from None
    return path
