"""Speed of the simulation core, beside ir-sim on the same world (run by hand, not by the tests).

    python benchmarks/bench_sim.py                 # everything, ir-sim included (installs it in its own venv)
    python benchmarks/bench_sim.py --no-irsim      # without ir-sim
    python benchmarks/bench_sim.py --json out.json

What it measures, all pinned to one core (the first the process may use), medians over repeats:

1. steps/s of `Episode.step` for one agent driving a fixed motion script in webots-a (15 targets), clear
   and fogged, 100 depth rays; also with the log row built, and with the row encoded as JSON text.
2. the same world with 15 / 60 / 240 targets, and with ×1 / ×4 / ×16 obstacles: µs per step, the sizes
   interleaved within each repeat (so drift and noise fall on every size alike, not on the fitted slope).
3. P(Y | revealed): the public `CompiledModel.posterior(revealed)` call (the headline), beside one pgmpy
   variable-elimination query; the bare table index with the codes precomputed is shown as well.
4. ir-sim (PyPI `ir-sim`, installed only in benchmarks/.venv-irsim) on the same 20 m × 20 m world — the
   same obstacles as polygons, the boundary as four walls — one differential robot with a 100-beam lidar
   over the same 90° and 5 m, headless, the same motion script, collision mode "contact"; repeats
   interleaved. (In 2.12.0 "stop" mode does not skip sensor updates — the lidar still costs ~400 µs a
   step — it freezes the robot at its first touch, so it would no longer drive the script ours drives.)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from sim.episode import Episode
from sim.generate import box, obstacles_from, place_targets, scenario_dict
from sim.interface import Action
from sim.log import dumps, step_row
from sim.scenario import load_scenario, parse_scenario, scenario_json

ROOT = Path(__file__).resolve().parents[1]
IRSIM_VENV = ROOT / "benchmarks" / ".venv-irsim"
IRSIM_VERSION = "2.12.0"


def pin_to_one_core() -> int:
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def motion_script(n: int, seed: int = 1) -> list[tuple[float, float]]:
    """Segments of constant (v, ω) of 1–4 s: the fixed motion script both simulators drive."""
    rng = np.random.default_rng(seed)
    out: list[tuple[float, float]] = []
    while len(out) < n:
        w = float(rng.uniform(-0.9, 0.9))
        out += [(0.45, w)] * int(rng.integers(10, 40))
    return out[:n]


def time_steps(scenario, condition: str, script, mode: str = "bare") -> float:
    """Steps per second over the script (the episode is reset first, outside the timing)."""
    ep = Episode(scenario, condition, seed=1)
    ep.reset()
    actions = [Action(v, w) for v, w in script]
    start = time.perf_counter()
    if mode == "bare":
        for a in actions:
            ep.step(a)
    elif mode == "row":
        for a in actions:
            step_row(ep.step(a))
    else:
        for a in actions:
            dumps(step_row(ep.step(a)))
    return len(actions) / (time.perf_counter() - start)


def with_targets(base, n: int):
    data = scenario_json(base)
    obstacles = data["workspace"]["obstacles"]
    positions = place_targets(
        np.random.default_rng(n),
        obstacles,
        20.0,
        20.0,
        n,
        spacing_m=0.5,
        wall_clearance_m=0.3,
        keep_away=[(10.0, 1.0, 1.0)],
    )
    return parse_scenario(
        scenario_dict(f"bench-{n}", "", 20.0, 20.0, obstacles, positions, (10.0, 1.0, 90.0), horizon_s=600.0),
        f"bench-{n}",
    )


def with_obstacles(base, factor: int):
    """webots-a plus (factor − 1) × its obstacle count of small pillars on a grid in free space."""
    data = scenario_json(base)
    obstacles = list(data["workspace"]["obstacles"])
    extra = (factor - 1) * len(obstacles)
    free = (
        place_targets(
            np.random.default_rng(factor),
            obstacles,
            20.0,
            20.0,
            extra,
            spacing_m=0.7,
            wall_clearance_m=0.45,
            keep_away=[(10.0, 1.0, 1.5)],
        )
        if extra
        else []
    )
    pillars = obstacles_from([box(x, y, 0.2, 0.2) for x, y in free], "pillar")
    targets = [(t.x_m, t.y_m) for t in base.targets]
    keep = [
        p
        for p in pillars
        if all(np.hypot(p["vertices_m"][0][0] - x, p["vertices_m"][0][1] - y) > 0.5 for x, y in targets)
    ]
    return parse_scenario(
        scenario_dict(
            f"bench-obst-{factor}",
            "",
            20.0,
            20.0,
            obstacles + keep,
            targets,
            (10.0, 1.0, 90.0),
            horizon_s=600.0,
        ),
        f"bench-obst-{factor}",
    ), len(obstacles + keep)


def posterior_costs(repeats: int, n: int = 100_000, ve_queries: int = 50) -> dict[str, float]:
    from pgmpy.inference import VariableElimination

    model = load_scenario("webots-a").model
    compiled = model.compiled
    ve = VariableElimination(model.to_pgmpy())
    evidences = [(0, None, None), (1, 0, None), (0, 1, 1), (None, None, None)]
    codes = [compiled.codes(e) for e in evidences]
    table = compiled.posterior_table
    posterior = compiled.posterior
    lookup, public = [], []
    for _ in range(repeats):  # the public call and the bare index, interleaved
        start = time.perf_counter()
        for i in range(n):
            posterior(evidences[i & 3])
        public.append((time.perf_counter() - start) / n)
        start = time.perf_counter()
        for i in range(n):
            table[codes[i & 3]]
        lookup.append((time.perf_counter() - start) / n)
    names = [f.name for f in model.features]
    queries = []
    for e in evidences:
        ev = {names[j]: model.features[j].values[v] for j, v in enumerate(e) if v is not None}
        for _ in range(ve_queries):
            start = time.perf_counter()
            ve.query(["class"], evidence=ev, show_progress=False)
            queries.append(time.perf_counter() - start)
    return {
        "posterior_us": statistics.median(public) * 1e6,
        "table_index_us": statistics.median(lookup) * 1e6,
        "pgmpy_ve_us": statistics.median(queries) * 1e6,
    }


def prepare_venv_dir(venv: Path) -> bool:
    """Make `venv` a place `python -m venv` can fill; True when a venv with a Python is already there.

    A dangling symlink (say one left over from another checkout) is removed: `python -m venv` would
    stop on it with Errno 17. A symlink to an existing directory is used as it is; an existing directory
    without `bin/python` is filled in place; a file in the way is refused, naming it.
    """
    if venv.is_symlink() and not venv.exists():
        print(f"bench_sim: removing the dangling symlink {venv} -> {os.readlink(venv)}", file=sys.stderr)
        venv.unlink()
        return False
    if venv.exists() and not venv.is_dir():
        raise SystemExit(f"bench_sim: {venv} is a file, not a venv directory; remove it or pass --no-irsim")
    return (venv / "bin" / "python").exists()


def irsim_python(venv: Path = IRSIM_VENV) -> Path:
    py = venv / "bin" / "python"
    if not prepare_venv_dir(venv):
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    installed = subprocess.run(
        [str(py), "-c", f"import importlib.metadata as m; assert m.version('ir-sim') == '{IRSIM_VERSION}'"],
        capture_output=True,
    )
    if installed.returncode != 0:
        subprocess.run([str(py), "-m", "pip", "install", "-q", f"ir-sim=={IRSIM_VERSION}"], check=True)
    return py


def irsim_world(scenario) -> dict:
    w, h = scenario.workspace.width_m, scenario.workspace.height_m
    walls = [
        [[0, -0.1], [w, -0.1], [w, 0], [0, 0]],
        [[0, h], [w, h], [w, h + 0.1], [0, h + 0.1]],
        [[-0.1, 0], [0, 0], [0, h], [-0.1, h]],
        [[w, 0], [w + 0.1, 0], [w + 0.1, h], [w, h]],
    ]
    return {
        "width": w,
        "height": h,
        "start": list(scenario.start_pose),
        "radius": scenario.agent.radius_m,
        "polygons": [[list(v) for v in o.vertices_m] for o in scenario.workspace.obstacles] + walls,
        "lidar": {
            "range_max": scenario.sensors.passive.radius_m,
            "number": 100,
            "angle_range": scenario.sensors.passive.angle_rad,
        },
    }


def run_irsim(py: Path, world: dict, script, core: int) -> float:
    proc = subprocess.run(
        ["taskset", "-c", str(core), str(py), str(ROOT / "benchmarks" / "irsim_side.py")],
        input=json.dumps({"world": world, "script": script}),
        capture_output=True,
        text=True,
        check=True,
    )
    return float(json.loads(proc.stdout.strip().splitlines()[-1])["steps_per_s"])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000, help="steps per timed run (webots-a's T = 600 s)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--irsim-steps", type=int, default=2000)
    parser.add_argument("--no-irsim", action="store_true")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    core = pin_to_one_core()
    base = load_scenario("webots-a")
    script = motion_script(args.steps)
    results: dict = {"core": core, "steps": args.steps, "repeats": args.repeats}
    time_steps(base, "fog", script[:200])  # compile the kernels outside the timing

    ours: dict[str, list[float]] = {}
    irsim: list[float] = []
    py = None if args.no_irsim else irsim_python()
    world = irsim_world(base)
    for _ in range(args.repeats):
        for cond in ("none", "fog"):
            for mode in ("bare", "row", "json"):
                ours.setdefault(f"{cond}/{mode}", []).append(time_steps(base, cond, script, mode))
        if py is not None:
            irsim.append(run_irsim(py, world, script[: args.irsim_steps], core))
    results["webots_a_steps_per_s"] = {k: statistics.median(v) for k, v in ours.items()}
    print(
        f"webots-a, 15 targets, 100 depth rays, fixed motion script, {args.steps} steps, core {core}; "
        f"median of {args.repeats}"
    )
    for key, value in results["webots_a_steps_per_s"].items():
        print(f"  ours {key:<10} {value:10.0f} steps/s   {1e6 / value:6.1f} µs/step")
    if irsim:
        med = statistics.median(irsim)
        results["irsim_steps_per_s"] = med
        results["ratio_ours_clear_over_irsim"] = results["webots_a_steps_per_s"]["none/bare"] / med
        print(
            f"  ir-sim {IRSIM_VERSION} (lidar 100 beams, headless) {med:8.0f} steps/s   "
            f"{1e6 / med:6.1f} µs/step"
        )
        print(
            f"  ratio ours (clear, bare) / ir-sim = {results['ratio_ours_clear_over_irsim']:.1f}×; "
            f"ours (clear, JSON row) / ir-sim = {results['webots_a_steps_per_s']['none/json'] / med:.1f}×"
        )

    print("scaling (µs per bare step, median):")
    scale: dict = {"targets": {}, "obstacles": {}}
    short = script[:3000]
    worlds = [("targets", n, with_targets(base, n)) for n in (15, 60, 240)]
    for factor in (1, 4, 16):
        sc, count = with_obstacles(base, factor)
        worlds.append(("obstacles", count, sc))
    samples: dict = {(kind, size, c): [] for kind, size, _ in worlds for c in ("none", "fog")}
    for _ in range(args.repeats):  # every size once per repeat, so noise cannot line up with size
        for kind, size, sc in worlds:
            for c in ("none", "fog"):
                samples[(kind, size, c)].append(time_steps(sc, c, short))
    for kind, size, _ in worlds:
        scale[kind][size] = {c: 1e6 / statistics.median(samples[(kind, size, c)]) for c in ("none", "fog")}
    for n in (15, 60, 240):
        print(
            f"  {n:>4} targets: clear {scale['targets'][n]['none']:6.1f}  "
            f"fog {scale['targets'][n]['fog']:6.1f}"
        )
    for kind, count, sc in worlds:
        if kind != "obstacles":
            continue
        edges = len(sc.workspace.edge_arrays()[0])
        print(
            f"  {count:>4} obstacles ({edges} edges): clear {scale['obstacles'][count]['none']:6.1f}  "
            f"fog {scale['obstacles'][count]['fog']:6.1f}"
        )
    for kind in ("targets", "obstacles"):
        xs = list(scale[kind])
        for cond in ("none", "fog"):
            slope, intercept = np.polyfit(xs, [scale[kind][x][cond] for x in xs], 1)
            scale[f"fit_{kind}_{cond}"] = {"us_per_item": slope, "intercept_us": intercept}
            print(f"  fit over {kind} ({cond}): {intercept:.1f} µs + {slope:.4f} µs per {kind[:-1]}")
    results["scaling_us_per_step"] = scale

    post = posterior_costs(args.repeats)
    post["ratio"] = post["pgmpy_ve_us"] / post["posterior_us"]
    post["ratio_table_index"] = post["pgmpy_ve_us"] / post["table_index_us"]
    results["posterior"] = post
    print(
        f"posterior P(Y | revealed): CompiledModel.posterior() {post['posterior_us']:.3f} µs, "
        f"pgmpy VE {post['pgmpy_ve_us']:.0f} µs → {post['ratio']:.0f}× faster "
        f"(the bare table index, codes precomputed: {post['table_index_us']:.3f} µs, "
        f"{post['ratio_table_index']:.0f}×)"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
