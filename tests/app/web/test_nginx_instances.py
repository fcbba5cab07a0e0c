"""Several app instances behind nginx, for real: Debian's nginx (tools/nginx.py) in front
of two `treasurehunt serve` processes sharing one PostgreSQL database. Participants come through nginx and
land on both instances (the th_instance cookie pins them); each starts their hunt and opens its sockets
through nginx. Instance A is killed (-9): its participants' sockets close, their next `/resume` goes to B
(nginx's backup server), B pins them to itself and ends the cut hunt `crashed`, they repeat it on B and
finish it. In the database, every passive trial is stored once, every episode index once, the cut
episodes end `crashed` after their last step, the repeated ones by time, and nothing is left open.

Skipped without nginx or PostgreSQL, unless TREASUREHUNT_REQUIRE_POSTGRES=1 (CI): then either missing
fails."""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import websockets.sync.client as wsc
from sqlalchemy import create_engine
from sqlalchemy.pool import NullPool
from websockets.exceptions import ConnectionClosed

from app.store import Store
from testkit.nginx import nginx_available, running_nginx
from testkit.served import Served
from testkit.study_flow import cookie_header, participant_client, walk_to_active
from testkit.viser_probe.client import open_probe
from tests.app.store.helpers import fresh_postgres_database, postgres_admin_url

TOKEN = "nginx-test-experimenter-token-0123"
BEARER = {"Authorization": f"Bearer {TOKEN}"}
STUDY = "failover"
HORIZON_S = 20
N_PARTICIPANTS = 4
PROTOCOL = {
    "format": "treasurehunt-protocol/1",
    "id": "failover",
    "name": "two instances",
    "on_interrupt": "repeat",
    "groups": [{"name": "moderate", "passive_test_deadline_ms": 5000}],
    "steps": [
        {"kind": "consent", "text": "ok"},
        {"kind": "passive", "name": "p", "phase": "test", "trials": 2, "deadline_ms": "group"},
        {
            "kind": "active",
            "name": "hunt",
            "conditions": [{"condition": "fog", "horizon_s": HORIZON_S}],
            "start_region": "fixed",
        },
    ],
}


@pytest.fixture
def database_url() -> Iterator[str]:
    admin_url = postgres_admin_url("two app instances behind nginx")
    if not nginx_available():
        if os.environ.get("TREASUREHUNT_REQUIRE_POSTGRES") == "1":
            pytest.fail(
                "TREASUREHUNT_REQUIRE_POSTGRES=1 but /usr/sbin/nginx is missing (apt-get install nginx)"
            )
        pytest.skip("Debian's nginx (/usr/sbin/nginx) is missing")
    yield from fresh_postgres_database(admin_url)


def _children(pid: int) -> list[int]:
    """The processes `pid` started (its hunt workers and multiprocessing's helper)."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def _until(what, timeout_s: float, description: str):
    deadline = time.monotonic() + timeout_s
    while True:
        value = what()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s: {description}")
        time.sleep(0.2)


def _committed_steps(url: str, session_id: str, index: int) -> int:
    engine = create_engine(url, poolclass=NullPool)
    try:
        with engine.connect() as conn:
            sql = (
                "SELECT count(*) FROM step_rows s JOIN episodes e ON s.episode_id = e.id "
                "WHERE e.session_id = %(s)s AND e.index = %(i)s"
            )
            return conn.exec_driver_sql(sql, {"s": session_id, "i": index}).scalar_one()
    finally:
        engine.dispose()


class Participant:
    """One browser: an httpx client (it keeps the cookies) and its sockets, all through nginx."""

    def __init__(self, base_url: str, pid: str) -> None:
        self.base_url, self.pid = base_url, pid
        self.ws_url = "ws" + base_url.removeprefix("http")
        self.client = participant_client(base_url)
        self.hunt_ws = None
        self.probe = None

    @property
    def pin(self) -> str | None:
        return self.client.cookies.get("th_instance")

    def start_hunt(self) -> dict:
        r = self.client.post(f"/api/study/{STUDY}/active/start")
        assert r.status_code == 200, r.text
        headers = {"Cookie": cookie_header(self.client)}
        self.hunt_ws = wsc.connect(
            f"{self.ws_url}/ws/study/{STUDY}", additional_headers=headers, origin=self.base_url
        )
        first = json.loads(self.hunt_ws.recv(timeout=30))
        assert "ended" not in first or not first["ended"], first
        self.probe = open_probe(
            self.ws_url + r.json()["viser_path"], extra_headers=headers, origin=self.base_url
        ).__enter__()
        self.probe.wait_for(lambda s: s.replay_done, timeout_s=60, description="the hunt's scene")
        return first

    def drain_until_closed(self, timeout_s: float) -> None:
        """The hunt socket closes (its instance died): read until it does."""
        deadline = time.monotonic() + timeout_s
        with pytest.raises(ConnectionClosed):
            while time.monotonic() < deadline:
                self.hunt_ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            raise AssertionError(f"{self.pid}: the hunt socket stayed open after its instance died")

    def wait_ended(self, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            hud = json.loads(self.hunt_ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if hud.get("ended"):
                return hud
        raise AssertionError(f"{self.pid}: the hunt did not end within {timeout_s} s")

    def close_sockets(self) -> None:
        if self.hunt_ws is not None:
            self.hunt_ws.close()
        if self.probe is not None:
            self.probe.__exit__(None, None, None)
        self.hunt_ws = self.probe = None


def test_participants_on_two_instances_survive_the_death_of_one(tmp_path, database_url):
    served = {
        name: Served(
            tmp_path / f"data-{name}",
            TOKEN,
            env={
                "TREASUREHUNT_WORKER_ID": name,
                "TREASUREHUNT_DATABASE_URL": database_url,
                "TREASUREHUNT_HUNT_WORKERS": "1",  # one hunt process each: CPU stays low
            },
        )
        for name in ("a", "b")
    }
    orphans: list[int] = []
    participants: list[Participant] = []
    try:
        for instance in served.values():  # one after the other: the first migrates the database
            instance.start(timeout_s=180)
        ports = {name: instance.port for name, instance in served.items()}
        with running_nginx(ports, run_dir=tmp_path / "nginx") as url:
            with httpx.Client(base_url=url, timeout=30) as admin:
                r = admin.post(
                    "/api/studies",
                    headers=BEARER,
                    data={"study_id": STUDY},
                    files={"file": ("failover.json", json.dumps(PROTOCOL).encode())},
                )
                assert r.status_code == 201, r.text

            # participants without a cookie are spread over both instances and pinned to the one that answered
            for i in range(N_PARTICIPANTS):
                p = Participant(url, f"P{i}")
                participants.append(p)
                view = walk_to_active(p.client, STUDY, p.pid)
                assert view["kind"] == "active" and view["running"] is False
            pins = {p.pid: p.pin for p in participants}
            assert set(pins.values()) == {"a", "b"}, pins
            on_a = [p for p in participants if p.pin == "a"]
            on_b = [p for p in participants if p.pin == "b"]

            for p in participants:
                p.start_hunt()
            # the store says where each hunt runs: the instance the cookie names
            with Store(database_url) as store:
                running = {
                    x.external_pid: (x.progress["running_worker"], x.progress["session_id"])
                    for x in store.list_participants(STUDY)
                }
            assert {pid: where for pid, (where, _) in running.items()} == pins
            sessions = {pid: session for pid, (_, session) in running.items()}
            for p in on_a:  # some steps of the hunt to be cut are committed (the sink flushes each second)
                _until(
                    lambda p=p: _committed_steps(database_url, sessions[p.pid], 0) >= 10,
                    60,
                    f"{p.pid}'s first steps",
                )

            a = served["a"]
            orphans = _children(a.proc.pid)
            a.kill()
            for p in on_a:
                p.drain_until_closed(30)
                p.probe.wait_closed(30)
                p.close_sockets()
                # the page reloads: nginx sends the request pinned to a (dead) to b, which pins it again
                r = p.client.post(f"/api/study/{STUDY}/resume")
                assert r.status_code == 200, r.text
                view = r.json()
                assert (view["kind"], view["trial"], view["running"]) == ("active", 0, False), view
                assert "starts again" in view["notice"]
                assert p.pin == "b"
                p.start_hunt()
            with Store(database_url) as store:
                moved = {x.external_pid: x.progress["running_worker"] for x in store.list_participants(STUDY)}
            assert moved == dict.fromkeys(pins, "b")
            # b's own participants went on undisturbed: their hunts end by time on their first sockets
            assert on_b and all(p.hunt_ws is not None for p in on_b)

            for p in participants:
                hud = p.wait_ended(HORIZON_S + 60)
                assert hud["ended"] == "time_up", hud
                p.close_sockets()
                assert p.client.get(f"/api/study/{STUDY}/view").json()["kind"] == "done"
            access = (tmp_path / "nginx" / "access.log").read_text()

        # nginx's log: a's participants' resume was refused by a and answered by b
        b_port = f"127.0.0.1:{served['b'].port}"
        resumes = [line for line in access.splitlines() if f"/api/study/{STUDY}/resume" in line]
        assert len(resumes) == len(on_a)
        tried = [line.split(" upstream=")[1].split(" pin=")[0].split(", ") for line in resumes]
        assert all(" 200 " in line and line.endswith("pin=a") for line in resumes), resumes
        assert all(servers[-1] == b_port for servers in tried), resumes
        # the first went to a first (refused: a is dead), then to b; nginx then skips a for a while
        assert tried[0] == [f"127.0.0.1:{served['a'].port}", b_port], resumes

        # a's hunt worker ends its hunts by itself when a's pipe closes, then exits
        _until(lambda: not any(_alive(pid) for pid in orphans), 60, "a's hunt workers exit")

        with Store(database_url) as store:
            for p in participants:
                session = sessions[p.pid]
                trials = store.passive_trials(session)
                assert sorted((t.block, t.trial) for t in trials) == [(0, 0), (0, 1)], p.pid
                logs = store.episode_logs(session)
                reasons = store.episode_end_reasons(session)
                if p in on_a:
                    assert reasons == {0: "crashed", 1: "time_up"}, (p.pid, reasons)
                    cut = logs[0]
                    # its steps as committed, none lost in between, and the end row right after the last
                    assert len(cut.steps) >= 10, p.pid
                    ks = [row["k"] for row in cut.steps]
                    assert ks == list(range(ks[0], ks[0] + len(ks))) and cut.end["k"] == ks[-1] + 1, p.pid
                else:
                    assert reasons == {0: "time_up"}, (p.pid, reasons)
                assert len(logs) == len(reasons)
                done = logs[-1]
                assert done.end["reason"] == "time_up" and len(done.steps) == HORIZON_S * 10, p.pid
            for kind in ("participant", "watch"):
                for summary in store.list_sessions(kind=kind):
                    assert store.open_episodes(summary.id) == [], summary.id
        engine = create_engine(database_url, poolclass=NullPool)
        try:
            with engine.connect() as conn:
                duplicates = conn.exec_driver_sql(
                    "SELECT session_id, index, count(*) FROM episodes "
                    "GROUP BY session_id, index HAVING count(*) > 1"
                ).all()
                open_rows = conn.exec_driver_sql(
                    "SELECT count(*) FROM episodes WHERE end_row IS NULL"
                ).scalar_one()
        finally:
            engine.dispose()
        assert duplicates == [] and open_rows == 0
    finally:
        for p in participants:
            p.close_sockets()
            p.client.close()
        for instance in served.values():
            instance.stop()
        for pid in orphans:  # only if a's workers outlived the checks above
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert "Traceback" not in served["b"].log.read_text()
