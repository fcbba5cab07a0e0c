import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.episode import Episode
from sim.log import SCHEMA, JsonlWriter, LogFormatError, MemoryLog, dumps, parse_rows, read_log
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.base import ReplayStrategy
from tests.sim.conftest import RandomTester, make_scenario

SCENARIOS = {name: load_scenario(name) for name in ("webots-a-7", "lab-1", "lab-3", "human-study")}
TINY = make_scenario(targets=((2.0, 1.0), (1.8, 1.3), (4.0, 3.0)))  # t1, t2 start inside S_I


def record(scenario, condition, seed, steps=300):
    log = MemoryLog()
    run_episode(Episode(scenario, condition, seed), RandomTester(), log=log, max_steps=steps)
    return parse_rows(log.rows)


def test_log_rows_follow_the_schema(tmp_path):
    path = tmp_path / "run.jsonl"
    with JsonlWriter(path) as writer:
        run_episode(Episode(TINY, "time+money", 3), RandomTester(p_test=0.9), log=writer, max_steps=200)
    log = read_log(path)
    h = log.header
    assert h["schema"] == SCHEMA and h["seed"] == 3 and h["agent"]["name"] == "random-tester"
    assert h["scenario"]["id"] == "tiny" and h["scenario"]["content_hash"].startswith("sha256:")
    assert h["condition"] == {
        "name": "time+money",
        "time": True,
        "money": True,
        "fog": False,
        "horizon_s": 300.0,
        "budget": 3,
        "fog_radius_m": None,
    }
    assert len(h["targets"]) == 3 and set(h["targets"][0]) == {"id", "position_m", "class", "features"}
    assert h["model"]["features"][0]["name"] == "shape" and h["body"]["max_speed_mps"] == 0.5
    assert len(log.steps) == 200 and log.end == {
        "type": "end",
        "k": 200,
        "t_s": pytest.approx(20.0),
        "reason": "stopped",
    }
    step = log.steps[0]
    assert set(step) == {
        "type",
        "k",
        "t_s",
        "pose",
        "odometry",
        "action",
        "test",
        "outcome",
        "visible",
        "active",
        "J",
        "B",
        "mode",
        "contact",
    }
    assert step["odometry"] is None
    fogged = record(SCENARIOS["lab-1"], "fog", 3, steps=5)
    assert fogged.steps[0]["odometry"] is not None  # fog: the agent's own estimate is logged beside the truth
    observed = [
        s for s in log.steps if s["outcome"] and s["outcome"]["accepted"] and s["test"]["kind"] == "observe"
    ]
    assert observed, "the random tester should have observed something"
    o = observed[0]["outcome"]
    assert o["feature"] == "shape" and o["value"] == o["true_value"] and o["info_bits"] > 0
    # JSON Lines: every line is one JSON object.
    lines = path.read_text().splitlines()
    assert len(lines) == 202 and all(json.loads(line)["type"] for line in lines)


@given(
    name=st.sampled_from(sorted(SCENARIOS)),
    condition=st.sampled_from(["none", "fog", "money", "time+money+fog"]),
    seed=st.integers(0, 10_000),
)
@settings(max_examples=12)
def test_replaying_a_log_reproduces_it_exactly(name, condition, seed):
    original = record(SCENARIOS[name], condition, seed)
    replayed = MemoryLog()
    run_episode(
        Episode(SCENARIOS[name], condition, seed),
        ReplayStrategy(original),
        log=replayed,
        max_steps=len(original.steps),
    )
    again = parse_rows(replayed.rows)
    assert [dumps(r) for r in again.steps] == [dumps(r) for r in original.steps]
    assert again.end == original.end
    assert {k: v for k, v in again.header.items() if k != "agent"} == {
        k: v for k, v in original.header.items() if k != "agent"
    }
    assert again.header["agent"] == {
        "name": "replay",
        "params": {
            "source_agent": "random-tester",
            "source_scenario": original.header["scenario"]["content_hash"],
            "source_seed": seed,
        },
    }


def test_replay_refuses_the_wrong_episode():
    log = record(SCENARIOS["lab-1"], "fog", 1, steps=20)
    with pytest.raises(
        ValueError, match="this log is of scenario 'lab-1' under 'fog', not 'lab-3' under 'fog'"
    ):
        run_episode(Episode(SCENARIOS["lab-3"], "fog", 1), ReplayStrategy(log))
    with pytest.raises(ValueError, match="the log has only 20 steps; step 20 was asked for"):
        run_episode(Episode(SCENARIOS["lab-1"], "fog", 1), ReplayStrategy(log))


def test_malformed_logs_name_file_and_line(tmp_path):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"type": "header", "schema": "treasurehunt.log/1"}\n{"type": "step", "k": 1}\n')
    with pytest.raises(LogFormatError, match=r"bad\.jsonl: line 2: expected step k=0, got k=1"):
        read_log(path)
    path.write_text('{"type": "step", "k": 0}\n')
    with pytest.raises(LogFormatError, match=r"bad\.jsonl: line 1: expected a header row"):
        read_log(path)
    path.write_text('{"type": "header", "schema": "other/9"}\n')
    with pytest.raises(LogFormatError, match=r"line 1: unsupported schema 'other/9'"):
        read_log(path)
    path.write_text('{"type": "header", "schema": "treasurehunt.log/1"}\nnot json\n')
    with pytest.raises(LogFormatError, match=r"bad\.jsonl: line 2: invalid JSON"):
        read_log(path)


def test_writer_flushes_each_row(tmp_path):
    path = tmp_path / "live.jsonl"
    writer = JsonlWriter(path)
    writer.write({"type": "header", "schema": SCHEMA})
    assert path.read_text().count("\n") == 1  # on disk before close: a crash loses nothing written
    writer.close()


def test_empty_binary_and_non_object_logs_name_the_file(tmp_path):
    path = tmp_path / "odd.jsonl"
    path.write_bytes(b"")
    with pytest.raises(LogFormatError, match=r"odd\.jsonl: empty log \(the run wrote nothing\)"):
        read_log(path)
    path.write_bytes(b"\xff\xfe\x00\x01 not text")
    with pytest.raises(LogFormatError, match=r"odd\.jsonl: not UTF-8 text"):
        read_log(path)
    path.write_text("[1, 2]\n")
    with pytest.raises(LogFormatError, match=r"odd\.jsonl: line 1: expected a JSON object"):
        read_log(path)
