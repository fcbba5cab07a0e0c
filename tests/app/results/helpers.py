"""A small study as participants leave it in the store: passive trials in two deadline groups, real hunts
in three conditions (short runs of a robot, logged as a participant's), events, an exclusion and a pilot."""

from __future__ import annotations

from dataclasses import dataclass, field

from app.store import PassiveTrialRecord, Store
from app.study.protocol import load_protocol
from sim.episode import Episode
from sim.log import MemoryLog
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.registry import make_strategy

CONDITIONS = ("none", "money", "fog")


SLOWED_LAG_S = 3.0  # the slowed hunt's last step: 3 s behind real time (the paper protocol flags > 1 s)


def hunt_rows(
    condition: str, seed: int, seconds: int = 4, attempt: int = 0, final_lag_s: float = 0.02
) -> list[dict]:
    """A real hunt of `seconds` (ended `time_up`) in a condition family, logged as a participant's: each
    step's lag behind real time growing to `final_lag_s` (a server keeping up: a few ms)."""
    name = f"time={seconds}" if condition == "none" else f"{condition}+time={seconds}"
    memory = MemoryLog()
    run_episode(Episode(load_scenario("lab-1"), name, seed), make_strategy("adaptive-switch"), log=memory)
    memory.rows[0]["agent"] = {"name": "keyboard", "params": {}}
    memory.rows[0]["study_trial"] = {"step": 5, "trial": 0, "attempt": attempt}
    steps = [row for row in memory.rows if "pose" in row]
    for i, row in enumerate(steps):
        row["lag_s"] = round(final_lag_s * (i + 1) / len(steps), 3)
    return memory.rows


def trial(
    i: int,
    phase: str,
    deadline_ms: float | None,
    *,
    tag: str,
    correct: bool = True,
    rt_ms: float | None = 400.0,
) -> PassiveTrialRecord:
    values = dict(
        id=f"{tag}-{phase}-{i}",
        phase=phase,
        block=0 if phase == "training" else 1,
        trial=i,
        left_cues=(1, 0),
        right_cues=(0, 1),
        correct_side="left",
        response=("left" if correct else "right") if rt_ms is not None else None,
        rt_ms=rt_ms,
        deadline_ms=deadline_ms,
        timed_out=rt_ms is None,
        feedback=phase == "training",
    )
    return PassiveTrialRecord(**values)


@dataclass
class Built:
    study: str
    participants: list[str] = field(default_factory=list)
    sessions: list[str] = field(default_factory=list)
    excluded: str = ""
    pilot: str = ""


def build_study(store: Store, n: int = 4, hunts: bool = True) -> Built:
    """`n` participants (half in 500ms, half in no-pressure), each 4 training and 6 test trials and, with
    `hunts`, one hunt per condition; the first was interrupted once (a cut hunt, repeated), the second failed
    an attention check and got a device warning, the third's money hunt ran 3 s behind real time (slowed),
    and one more each excluded and pilot (left out)."""
    built = Built(store.create_study("results", load_protocol("paper").to_document()))
    for i in range(n + 2):
        group = "500ms" if i % 2 == 0 else "no-pressure"
        deadline = 500.0 if group == "500ms" else None
        pid = store.create_participant(
            built.study, external_pid=f"PROLIFIC-RESULTS-{i:03d}", group=group, pilot=i == n + 1
        )
        session = store.create_session(
            "participant", f"visit {i}", {"group": group}, study_id=built.study, participant_id=pid
        )
        tag = f"p{i}"
        trials = [trial(k, "training", None, tag=tag, correct=k != 0) for k in range(4)]
        trials += [
            trial(k, "test", deadline, tag=tag, correct=k % 3 != 0, rt_ms=300.0 + 10 * k + i)
            for k in range(5)
        ]
        trials.append(
            trial(5, "test", deadline, tag=tag, rt_ms=None)
        )  # timed out (or, with no deadline, missed)
        for t in trials:
            store.add_passive_trial(session, t)
        index = 0
        if hunts:
            for c, condition in enumerate(CONDITIONS):
                slowed = i == 2 and condition == "money"  # an overloaded server: 3 s behind at the end
                rows = hunt_rows(condition, seed=10 * i + c, final_lag_s=SLOWED_LAG_S if slowed else 0.02)
                if i == 0 and condition == "fog":  # cut after 10 steps, then repeated
                    sink = store.episode_sink(session, index)
                    for row in rows[:11]:
                        sink.write(row)
                    sink.close()
                    store.end_open_episodes(session, "stopped", [index])
                    index += 1
                    rows = hunt_rows(condition, seed=10 * i + c + 5, attempt=1)
                sink = store.episode_sink(session, index)
                for row in rows:
                    sink.write(row)
                sink.close()
                index += 1
        if i == 1:
            store.add_participant_event(pid, "attention", {"correct": False})
            store.add_participant_event(pid, "device", {"verdict": "warn"})
        if i < n:
            store.update_participant(pid, finished=True)
        built.participants.append(pid)
        built.sessions.append(session)
    built.excluded = built.participants[n]
    store.exclude_participant(built.excluded, by="tester", reason="test")
    built.pilot = built.participants[n + 1]
    return built
