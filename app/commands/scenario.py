"""`treasurehunt scenario list|show|generate`.

`generate` builds one of three families (--family): `rooms` (the default; rows × cols rooms and a
corridor), `corridor` (16 dead-end rooms off a 40 m corridor) or `maze` (a 6 × 6 perfect maze). It checks
its options before building anything: --seed >= 0; 1 <= --targets <= 100; for rooms, --width and
--height finite numbers in metres, at most 200; --rows, --cols 1 to 40, with every room at least 5 m × 5 m
(--width / --cols >= 5 and (--height − the 2 m corridor) / --rows >= 5), the room the doors and furniture
need. The corridor and maze families have fixed dimensions: --rows, --cols, --width and --height given
with them are refused rather than ignored, so that no option is silently without effect. A bad value is
refused naming the option, the value and what is allowed.
"""

from __future__ import annotations

import argparse
import json
import math

from app.commands import output_path

MAX_TARGETS = 100
MAX_SIDE_M = 200.0
MIN_ROOM_M = 5.0
CORRIDOR_M = 2.0  # sim.generate's default corridor width
FAMILIES = ("rooms", "corridor", "maze")
#: The options that shape only the rooms family: (option, attribute, default).
ROOMS_OPTIONS = (
    ("--rows", "rows", 2),
    ("--cols", "cols", 3),
    ("--width", "width", 20.0),
    ("--height", "height", 20.0),
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "scenario",
        help="list, show or generate scenarios",
        description="Shipped scenarios, scenario files and the world generator. "
        "The file format is documented in docs/scenarios.md.",
    )
    sub = p.add_subparsers(dest="scenario_command", required=True, metavar="ACTION")
    lst = sub.add_parser("list", help="the shipped scenarios")
    lst.set_defaults(handler=handle_list)
    show = sub.add_parser("show", help="validate a scenario and summarise it (or print its full JSON)")
    show.add_argument("scenario", help="a shipped name or a file path")
    show.add_argument(
        "--json", action="store_true", help="print the completed JSON (every default written out)"
    )
    show.add_argument("--png", metavar="FILE", help="also draw the workspace map to this PNG")
    show.set_defaults(handler=handle_show)
    gen = sub.add_parser(
        "generate",
        help="generate a seeded world: rooms and corridors, a corridor of rooms, or a maze",
        description="Generate a seeded world: its walls, doors, furniture and targets come from the seed. "
        "--family rooms (default): rows × cols rooms split by a corridor; corridor: a 40 m × 11 m world, "
        "a corridor with 8 rooms on each side, one 1 m door each; maze: a 6 × 6 perfect maze of 3 m cells. "
        "--rows, --cols, --width and --height shape the rooms family only and are refused with the others.",
    )
    gen.add_argument("--seed", type=int, required=True, help="generator seed (>= 0)")
    gen.add_argument("--targets", type=int, required=True, help=f"number of targets R (1 to {MAX_TARGETS})")
    gen.add_argument("--family", choices=FAMILIES, default="rooms", help="which world family (default rooms)")
    gen.add_argument("--rows", type=int, help="rows of rooms (default 2; rooms family only)")
    gen.add_argument("--cols", type=int, help="columns of rooms (default 3; rooms family only)")
    gen.add_argument(
        "--width",
        type=float,
        help=f"workspace width [m] (default 20, at most {MAX_SIDE_M:g}; rooms family only)",
    )
    gen.add_argument(
        "--height",
        type=float,
        help=f"workspace height [m] (default 20, at most {MAX_SIDE_M:g}; rooms family only)",
    )
    gen.add_argument("--out", metavar="FILE", help="write the scenario here (default: print it)")
    gen.set_defaults(handler=handle_generate)


def handle_list(args: argparse.Namespace) -> int:
    from sim.scenario import shipped_scenarios

    rows = shipped_scenarios()
    width = max(len(n) for n in rows)
    for name, info in rows.items():
        aliases = f" (also: {', '.join(info['aliases'])})" if info["aliases"] else ""
        print(f"{name:<{width}}  {info['targets']:>3} targets  {info['description']}{aliases}")
    return 0


def handle_show(args: argparse.Namespace) -> int:
    from sim.reachability import reachability_cell_m, reachability_report
    from sim.scenario import load_scenario, scenario_json

    sc = load_scenario(args.scenario)
    if args.json:
        print(json.dumps(scenario_json(sc), indent=1))
    else:
        ws = sc.workspace
        print(f"id           {sc.id}")
        print(f"source       {sc.source}")
        print(f"hash         {sc.content_hash}")
        print(f"workspace    {ws.width_m:g} m × {ws.height_m:g} m, {len(ws.obstacles)} obstacles")
        print(f"targets      {sc.n_targets}")
        print(
            f"agent        {sc.agent.kind}: radius {sc.agent.radius_m} m, v ≤ {sc.agent.max_speed_mps} m/s, "
            f"|ω| ≤ {sc.agent.max_turn_rate_radps} rad/s"
        )
        s = sc.sensors
        print(
            f"sensors      S_P r={s.passive.radius_m} m; S_I r={s.active.radius_m} m; "
            f"fog {s.fog_radius_m} m; "
            f"{s.depth_rays} depth rays"
        )
        print(
            f"limits       T={sc.limits.horizon_s:g} s (time: {sc.limits.time_pressure_horizon_s:g} s), "
            f"R={sc.limits.budget} under money"
        )
        print(f"features     {', '.join(f.name for f in sc.model.features)} (reveal order)")
        unobservable = reachability_report(sc)
        print(
            f"observable   {'all targets' if not unobservable else 'NOT: ' + ', '.join(unobservable)} "
            "(from reachable space, within the fogged S_I radius; "
            f"grid {reachability_cell_m(sc.workspace):g} m)"
        )
    if args.png:
        from app.figures import save_workspace_png

        save_workspace_png(sc, output_path(args.png, "--png"))
    return 0


def _check_generate(args: argparse.Namespace) -> None:
    """Refuse bad options (ValueError naming the option); for the rooms family, fill in the defaults of
    the options not given (they are None until here, so that another family can tell they were given)."""
    if args.seed < 0:
        raise ValueError(f"--seed must be a non-negative integer, got {args.seed}")
    if not 1 <= args.targets <= MAX_TARGETS:
        raise ValueError(f"--targets must be from 1 to {MAX_TARGETS}, got {args.targets}")
    given = [option for option, attribute, _ in ROOMS_OPTIONS if getattr(args, attribute) is not None]
    if args.family != "rooms":
        if given:
            raise ValueError(
                f"{', '.join(given)}: only for --family rooms; the {args.family} family has fixed dimensions"
            )
        return
    for _, attribute, default in ROOMS_OPTIONS:
        if getattr(args, attribute) is None:
            setattr(args, attribute, default)
    most = int(MAX_SIDE_M // MIN_ROOM_M)  # rooms of MIN_ROOM_M in the widest workspace
    for option, value in (("--rows", args.rows), ("--cols", args.cols)):
        if not 1 <= value <= most:
            raise ValueError(f"{option} must be from 1 to {most}, got {value}")
    for option, value in (("--width", args.width), ("--height", args.height)):
        if math.isnan(value):
            raise ValueError(f"{option} is not a number (got {value}); give metres, at most {MAX_SIDE_M:g}")
        if not 0 < value <= MAX_SIDE_M:
            raise ValueError(f"{option} must be > 0 and at most {MAX_SIDE_M:g} m, got {value:g}")
    if args.width / args.cols < MIN_ROOM_M:
        raise ValueError(
            f"--width {args.width:g} leaves rooms of {args.width / args.cols:.3g} m for --cols {args.cols}; "
            f"rooms need >= {MIN_ROOM_M:g} m: give --width >= {MIN_ROOM_M * args.cols:g} or fewer --cols"
        )
    room_h = (args.height - CORRIDOR_M) / args.rows
    if room_h < MIN_ROOM_M:
        raise ValueError(
            f"--height {args.height:g} leaves rooms of {room_h:.3g} m for --rows {args.rows} (beside the "
            f"{CORRIDOR_M:g} m corridor); rooms need >= {MIN_ROOM_M:g} m: give --height >= "
            f"{MIN_ROOM_M * args.rows + CORRIDOR_M:g} or fewer --rows"
        )


def handle_generate(args: argparse.Namespace) -> int:
    from sim.generate import generate_corridor_rooms, generate_maze, generate_rooms_and_corridors

    _check_generate(args)
    if args.family == "corridor":
        data = generate_corridor_rooms(args.seed, args.targets)
    elif args.family == "maze":
        data = generate_maze(args.seed, args.targets)
    else:
        data = generate_rooms_and_corridors(
            args.seed, args.targets, width_m=args.width, height_m=args.height, rows=args.rows, cols=args.cols
        )
    text = json.dumps(data, indent=1) + "\n"
    if args.out:
        output_path(args.out, "--out").write_text(text)
    else:
        print(text, end="")
    return 0
