"""The flags table on the console: the same rows a fit's JSON document holds under "flags"
({parameter, flag, reason}, from `strategies.fit.flags`), so that console and file say the same."""

from __future__ import annotations

from collections.abc import Iterable, Mapping


def print_flags(rows: Iterable[Mapping[str, str]], indent: str = "  ") -> None:
    rows = list(rows)
    if not rows:
        print(f"{indent}flags: none")
        return
    print(f"{indent}flags:")
    width_p = max(len(r["parameter"]) for r in rows)
    width_f = max(len(r["flag"]) for r in rows)
    for r in rows:
        print(f"{indent}  {r['parameter']:<{width_p}}  {r['flag']:<{width_f}}  {r['reason']}")
