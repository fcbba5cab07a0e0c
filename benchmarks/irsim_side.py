"""The ir-sim side of bench_sim.py; runs inside benchmarks/.venv-irsim. Reads the world and the motion
script as JSON on stdin, writes {"steps_per_s": ...} on stdout."""

import json
import sys
import tempfile
import time

import irsim
import numpy as np

spec = json.load(sys.stdin)
world, script = spec["world"], spec["script"]
lines = [
    "world:",
    f"  height: {world['height']}",
    f"  width: {world['width']}",
    "  step_time: 0.1",
    "  collision_mode: 'contact'",  # the robot keeps driving the script ('stop' freezes it at a touch)
    "robot:",
    "  - kinematics: {name: 'diff'}",
    f"    shape: {{name: 'circle', radius: {world['radius']}}}",
    f"    state: [{world['start'][0]}, {world['start'][1]}, {world['start'][2]}]",
    "    vel_max: [0.5, 1.5]",
    "    sensors:",
    "      - name: 'lidar2d'",
    f"        range_max: {world['lidar']['range_max']}",
    f"        number: {world['lidar']['number']}",
    f"        angle_range: {world['lidar']['angle_range']}",
    "obstacle:",
]
for poly in world["polygons"]:
    lines += [f"  - shape: {{name: 'polygon', vertices: {json.dumps(poly)}}}", "    state: [0, 0, 0]"]
with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
    f.write("\n".join(lines) + "\n")
env = irsim.make(f.name, headless=True, log_level="ERROR")
actions = [np.array([[v], [w]]) for v, w in script]
env.step(actions[0])  # warm up outside the timing
start = time.perf_counter()
for a in actions:
    env.step(a)
elapsed = time.perf_counter() - start
assert len(env.robot.get_lidar_scan()["ranges"]) == world["lidar"]["number"]
print(json.dumps({"steps_per_s": len(actions) / elapsed, "obstacles": len(env.obstacle_list)}))
