"""`LocalHunts`: the participants' hunts in the process that holds it (a hunt worker's, app.live.workers,
or the app's own when `workers=0`), by participant id: a `ParticipantHub` (its loopback viser server and
30 Hz frame loop) and the calls the web app makes (`app.live.hunts.Hunts` routes them here). What a hunt
tells (its HUD, its end) goes to two callbacks.
"""

from __future__ import annotations

import os
import threading
import time
import weakref
from collections.abc import Callable
from typing import Any

from app.live.participants import FRAME_HZ, ParticipantHub
from app.store import Store
from app.study.steps.active import ActiveTrialSpec


class LocalHunts:
    """Hunts in this process, by participant id (a worker's, or the app's own when `workers=0`)."""

    def __init__(
        self,
        store: Store,
        on_done: Callable[[str, int], None],
        on_hud: Callable[[str, dict[str, Any]], None],
    ) -> None:
        self._on_hud = on_hud
        self._forwarded: weakref.WeakSet = weakref.WeakSet()  # hunts whose HUDs go to on_hud
        self.hub = ParticipantHub(store, on_done)

    @property
    def port(self) -> int:
        return self.hub.port

    def start(self, spec: ActiveTrialSpec) -> dict[str, Any]:
        hunt = self.hub.start(spec)
        participant = spec.participant_id
        with hunt.lock:
            if hunt not in self._forwarded:  # a start of the running trial finds the same hunt
                self._forwarded.add(hunt)
                hunt.hud_listeners.append(lambda hud: self._on_hud(participant, hud))
            return hunt.hud()

    def stop(self, participant_id: str) -> bool:
        return self.hub.stop(participant_id)

    def keys(self, participant_id: str, forward: int, turn: int) -> None:
        hunt = self.hub.hunt(participant_id)
        if hunt is not None and hunt.press(forward, turn):
            self.hub.nudge(participant_id)

    def view_ready(self, participant_id: str) -> bool:
        return self.hub.view_ready(participant_id)

    def reveal(self, participant_id: str, label: str) -> None:
        hunt = self.hub.hunt(participant_id)
        if hunt is not None:
            hunt.reveal(label)

    def classify(self, participant_id: str, label: str, value: str) -> None:
        hunt = self.hub.hunt(participant_id)
        if hunt is not None:
            hunt.classify(label, value)

    def t_s(self, participant_id: str) -> float | None:
        hunt = self.hub.hunt(participant_id)
        return None if hunt is None else hunt.t_s

    def bind(self, participant_id: str) -> tuple[int, str]:
        """(viser port, one-time nonce) for the participant's viser socket."""
        return self.hub.port, self.hub.bind_nonce(participant_id)

    def stats(self) -> dict[str, Any]:
        """For benchmarks: this process's frame loop durations and CPU."""
        return {
            "pid": os.getpid(),
            "frame_times_s": list(self.hub.frame_times_s),
            "frame_cpu_s": list(self.hub.frame_cpu_s),
            "frame_hz": FRAME_HZ,
            "cpu_s": time.process_time(),
            "hunts": self.hub.n_hunts,
            "frame_errors": self.hub.frame_errors,
            "thread_cpu_s": self.thread_cpu_s(),
        }

    def thread_cpu_s(self) -> dict[str, float]:
        """CPU seconds of each of this process's Python threads (Linux /proc; {} elsewhere)."""
        out: dict[str, float] = {}
        tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        for thread in threading.enumerate():
            try:
                with open(f"/proc/self/task/{thread.native_id}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except (OSError, IndexError, TypeError):
                continue
            name = thread.name.split("-", 1)[0] if thread.name.startswith("worker-call") else thread.name
            out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick  # utime + stime
        return out

    def profile_frames(self, seconds: float, top: int = 40) -> dict[str, Any]:
        """cProfile the frame loop's frames for `seconds` (benchmarks/bench_participants.py --profile):
        cumulative seconds of each function and the number of frames profiled."""
        import cProfile
        import pstats

        profiler = cProfile.Profile()
        frames = [0]
        original = self.hub._frame

        def profiled(now: float) -> None:
            frames[0] += 1
            profiler.enable()
            try:
                original(now)
            finally:
                profiler.disable()

        self.hub._frame = profiled
        try:
            time.sleep(seconds)
        finally:
            self.hub._frame = original
        stats = pstats.Stats(profiler)
        rows = []
        for (file, line, name), (_, ncalls, tottime, cumtime, _) in stats.stats.items():
            rows.append({"function": f"{os.path.basename(file)}:{line} {name}", "calls": ncalls,
                         "self_s": tottime, "cum_s": cumtime})  # fmt: skip
        rows.sort(key=lambda r: -r["cum_s"])
        return {
            "frames": frames[0],
            "functions": rows[:top],
            "all": {r["function"]: r["cum_s"] for r in rows},
        }

    def close(self, reason: str = "stopped") -> None:
        self.hub.close(reason)
