"""Key-to-frame latency in Chromium: a participant's key press to the viser frame that moves the camera
(the measurement is testkit/key_latency.py, its docstring says how; bench_participants.py runs it too).

    python benchmarks/bench_key_latency.py [--presses 40] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from testkit.key_latency import browser_round, report_keys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presses", type=int, default=40, help="key presses per view mode")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args(argv)
    if args.presses < 1:
        raise SystemExit(f"--presses must be positive, got {args.presses}")
    command = "python benchmarks/bench_key_latency.py " + " ".join(sys.argv[1:] if argv is None else argv)
    result = {
        "command": command.strip(),
        "loadavg_start": os.getloadavg(),
        "keys": browser_round(args.presses),
    }
    result["loadavg_end"] = os.getloadavg()
    print(
        "\n".join([f"command: {result['command']}", f"cores: {os.cpu_count()}", *report_keys(result["keys"])])
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
