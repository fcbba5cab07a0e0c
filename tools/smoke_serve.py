"""The newcomer's first minutes, as CI replays them: install and serve exactly as documented, then use it.

    python tools/smoke_serve.py readme      # the README's first command, as written, in a copy of the tree
    python tools/smoke_serve.py container   # what the Dockerfile builds: `pip install .` of what it
                                            # copies, run with its ENV and CMD (no Docker engine needed)

Each mode installs into a fresh venv of its own (never the test venv), starts the server in the background
and checks what a newcomer does next:

| check | pass when |
|---|---|
| pages | `/`, `/watch`, `/study/demo`, `/docs`, `/favicon.ico` answer 200 |
| watch | a run started through `POST /api/runs` draws its robots: a viser frame through the app's |
|  | relay holds every lane's `/lane{i}/robot` node, and the run steps |
| study | the demo study can be entered (`POST /api/study/demo/enter`) and its first view is served |
| hunt | a participant walked to the demo's hunt starts it, and its view is drawn through the relay (by |
|  | a hunt worker process) |
| stop | SIGINT to the process group (Ctrl-C in a terminal) ends it with exit status 0, no traceback, |
|  | and the watch run and the hunt are committed with end rows `stopped` |

Run it with the test venv's python (it uses httpx, msgpack and zstandard through testkit/viser_probe/).
Each phase's duration is printed, so CI's log says what each part costs. Exit status 0 when every check
passes, 1 otherwise (the server's output is printed then).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PORT = 8000  # both the README's command and the Dockerfile's CMD use the default port
INSTALL_TIMEOUT_S = 900
START_TIMEOUT_S = 120
WATCH_STRATEGIES = ("wall-follow", "adaptive-switch")


class SmokeFailure(RuntimeError):
    pass


@contextmanager
def phase(name: str):
    t0 = time.monotonic()
    print(f"[smoke] {name} …", flush=True)
    yield
    print(f"[smoke] {name}: {time.monotonic() - t0:.1f} s", flush=True)


def readme_first_command(readme: Path) -> str:
    """The first line of the README's first ```sh block: the command that installs and serves."""
    match = re.search(r"```sh\n(.*?)\n", readme.read_text(encoding="utf-8"))
    if not match:
        raise SmokeFailure(f"{readme} has no ```sh block with the set-up commands")
    command = match.group(1).strip()
    if "treasurehunt serve" not in command or "[" in command:
        raise SmokeFailure(f"the README's first command should install no extras and serve: {command!r}")
    return command


def copy_tracked_tree(dest: Path) -> None:
    """The project's tracked files as they are in the work tree (what a clone of this commit holds)."""
    files = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True
    ).stdout.split(b"\0")
    for name in filter(None, files):
        src = ROOT / os.fsdecode(name)
        if src.is_file():
            target = dest / os.fsdecode(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)


def port_is_free(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) != 0


class Dockerfile:
    """The parts of the Dockerfile a container-equivalent run needs: WORKDIR, COPY, ENV, USER, CMD."""

    def __init__(self, path: Path) -> None:
        text = re.sub(r"\\\n(\s*#.*\n)*", " ", path.read_text(encoding="utf-8"))  # join continued lines
        self.workdir = ""
        self.copies: list[tuple[list[str], str]] = []
        self.env: dict[str, str] = {}
        self.user = ""
        self.cmd: list[str] = []
        for line in text.splitlines():
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            word, _, rest = line.partition(" ")
            word = word.upper()
            if word == "WORKDIR":
                self.workdir = rest.strip()
            elif word == "COPY":
                *sources, dest = shlex.split(rest)
                self.copies.append((sources, dest))
            elif word == "ENV":
                for pair in shlex.split(rest):
                    key, _, value = pair.partition("=")
                    self.env[key] = value
            elif word == "USER":
                self.user = rest.strip()
            elif word == "CMD":
                self.cmd = json.loads(rest)
        if not (self.workdir and self.copies and self.cmd):
            raise SmokeFailure(f"{path}: expected WORKDIR, COPY and an exec-form CMD")


def container_install(work: Path) -> tuple[list[str], dict[str, str], Path, str | None]:
    """Lay the Dockerfile's files out under `work` as the image would, `pip install .` them into a venv,
    and return the command, environment, working directory and user the container would run with."""
    docker = Dockerfile(ROOT / "Dockerfile")
    image_root = work / "image"

    def in_image(path: str) -> Path:
        path = path if path.startswith("/") else f"{docker.workdir}/{path}"
        return image_root / path.lstrip("/")

    workdir = in_image(docker.workdir)
    workdir.mkdir(parents=True)
    for sources, dest in docker.copies:
        for src in sources:
            # `COPY a b ./` puts each source inside the folder; `COPY sim ./sim` names the target itself
            target = in_image(dest) / Path(src).name if dest.endswith("/") else in_image(dest)
            target.parent.mkdir(parents=True, exist_ok=True)
            if (ROOT / src).is_dir():
                shutil.copytree(ROOT / src, target, ignore=shutil.ignore_patterns("__pycache__"))
            else:
                shutil.copy2(ROOT / src, target)
    venv = work / "venv"
    # The image's interpreter is a system one (python:3.11-slim's /usr/local/bin/python), which its
    # unprivileged USER can run; Debian's is the same kind, whereas this shell's may live under /root.
    system_python = Path("/usr/bin/python3")
    python = str(system_python) if system_python.exists() else "python3"
    subprocess.run([python, "-m", "venv", str(venv)], check=True)
    # PIP_NO_CACHE_DIR is the image's (small layers); here the cache only saves download time.
    pip = subprocess.run(
        [str(venv / "bin" / "pip"), "install", "-q", "."],
        cwd=workdir,
        capture_output=True,
        text=True,
        timeout=INSTALL_TIMEOUT_S,
    )
    if pip.returncode != 0:
        raise SmokeFailure(
            f"pip install . failed ({pip.returncode}):\n{pip.stdout[-3000:]}{pip.stderr[-3000:]}"
        )
    # The image's absolute paths, mapped into `work`; the data volume too.
    env = {k: str(image_root) + v if v.startswith("/") else v for k, v in docker.env.items()}
    cmd = [str(venv / "bin" / docker.cmd[0])] + [
        str(work / "data") if arg == "/data" else arg for arg in docker.cmd[1:]
    ]
    (work / "data").mkdir()
    user = docker.user if docker.user and os.geteuid() == 0 else None
    ours = ("TREASUREHUNT_", "PYTHON", "VIRTUAL_ENV")  # nothing of this shell's set-up leaks in
    base_env = {k: v for k, v in os.environ.items() if not k.startswith(ours)}
    env = base_env | env | {"PATH": f"{venv / 'bin'}:/usr/bin:/bin"}
    if user:
        # The image runs as an unprivileged user who can write only /data (and /tmp): as here.
        subprocess.run(["chown", "-R", "nobody", str(work / "data")], check=True)
        for key, value in env.items():
            if key.endswith("_CACHE_DIR") and value.startswith(str(image_root)):
                Path(value).mkdir(parents=True, exist_ok=True)
                subprocess.run(["chown", "-R", "nobody", value], check=True)
        env["HOME"] = str(work / "data")
        user = "nobody"
    return cmd, env, workdir, user


def wait_until_serving(proc: subprocess.Popen, log: Path, timeout_s: float) -> None:
    import httpx

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SmokeFailure(f"the server exited with status {proc.returncode} before answering")
        try:
            if httpx.get(f"http://127.0.0.1:{PORT}/", timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.25)
    raise SmokeFailure(f"nothing answered on port {PORT} within {timeout_s:.0f} s")


def check_pages() -> None:
    import httpx

    for path in ("/", "/watch", "/study/demo", "/docs", "/favicon.ico"):
        r = httpx.get(f"http://127.0.0.1:{PORT}{path}", timeout=30)
        if r.status_code != 200:
            raise SmokeFailure(f"GET {path} answered {r.status_code}")


def check_watch() -> str:
    """Start a watch run through the API and see its robots drawn in a viser frame through the relay."""
    import httpx

    from testkit.viser_probe.client import open_probe

    base = f"http://127.0.0.1:{PORT}"
    r = httpx.post(
        f"{base}/api/runs",
        json={"scenario": "lab-1", "condition": "fog", "strategies": [{"name": s} for s in WATCH_STRATEGIES]},
        timeout=60,
    )
    if r.status_code != 201:
        raise SmokeFailure(f"POST /api/runs answered {r.status_code}: {r.text[:300]}")
    run_id = r.json()["run_id"]
    robots = [f"/lane{i}/robot" for i in range(len(WATCH_STRATEGIES))]
    url = f"ws://127.0.0.1:{PORT}/ws/viser/{run_id}"
    with open_probe(url, subprotocol="viser-v1.1.1", origin=base) as probe:
        probe.wait_for(
            lambda state: all(name in state.nodes for name in robots),
            timeout_s=60,
            description=f"the robots {robots} in the relayed scene",
        )
    deadline = time.monotonic() + 60
    while httpx.get(f"{base}/api/runs/{run_id}", timeout=10).json()["t_s"] < 1.0:
        if time.monotonic() > deadline:
            raise SmokeFailure(f"watch run {run_id} did not step")
        time.sleep(0.2)
    return run_id


def check_study() -> None:
    import httpx

    with httpx.Client(base_url=f"http://127.0.0.1:{PORT}", timeout=30) as client:
        r = client.post("/api/study/demo/enter", json={"pid": "smoke-test", "consent": True})
        if r.status_code != 200:
            raise SmokeFailure(f"entering the demo study answered {r.status_code}: {r.text[:300]}")
        view = client.get("/api/study/demo/view")
        if view.status_code != 200 or "kind" not in view.json():
            raise SmokeFailure(f"the demo study's first view answered {view.status_code}: {view.text[:300]}")


def check_hunt() -> str:
    """Walk a participant of the demo study to the hunt, start it and see its view drawn through the relay
    (by a hunt worker process: `serve` starts one per core); returns the participant's recruitment id."""
    import httpx

    from testkit.study_flow import cookie_header, walk_to_active
    from testkit.viser_probe.client import open_probe

    base = f"http://127.0.0.1:{PORT}"
    with httpx.Client(base_url=base, timeout=60) as client:
        walk_to_active(client, "demo", pid="smoke-hunter")
        r = client.post("/api/study/demo/active/start")
        if r.status_code != 200:
            raise SmokeFailure(f"starting the demo hunt answered {r.status_code}: {r.text[:300]}")
        url = f"ws://127.0.0.1:{PORT}{r.json()['viser_path']}"
        with open_probe(url, extra_headers={"Cookie": cookie_header(client)}, origin=base) as probe:
            probe.wait_for(lambda s: "/floor" in s.nodes, timeout_s=60, description="the hunt's view")
        deadline = time.monotonic() + 30
        while not client.get("/api/study/demo/view").json().get("running"):
            if time.monotonic() > deadline:
                raise SmokeFailure("the demo hunt never ran")
            time.sleep(0.2)
    return "smoke-hunter"


def check_committed(data_dir: Path, run_id: str) -> None:
    from app.store import Store, database_url_for

    with Store(database_url_for(data_dir)) as store:
        sessions = store.list_sessions(kind="watch")
        if not sessions:
            raise SmokeFailure(f"no watch session was stored in {data_dir}")
        ends = [log.end for s in sessions for log in store.episode_logs(s.id)]
        if not ends or any(end is None or end["reason"] != "stopped" for end in ends):
            raise SmokeFailure(f"the watch run {run_id} was not committed with end rows 'stopped': {ends}")


def check_hunt_committed(data_dir: Path) -> None:
    from app.store import Store, database_url_for

    with Store(database_url_for(data_dir)) as store:
        [p] = [p for p in store.list_participants("demo") if p.external_pid == "smoke-hunter"]
        ends = store.episode_end_reasons(p.progress["session_id"])
    if list(ends.values()) != ["stopped"]:
        raise SmokeFailure(f"the demo hunt was not committed with an end row 'stopped' at SIGINT: {ends}")


def smoke(mode: str, keep: bool) -> int:
    if not port_is_free(PORT):
        print(f"[smoke] port {PORT} is in use: the documented commands serve there; free it first")
        return 1
    work = Path(tempfile.mkdtemp(prefix=f"treasurehunt-smoke-{mode}-"))
    work.chmod(0o755)  # the container mode's unprivileged user must reach the venv inside
    log = work / "server.log"
    proc = None
    try:
        if mode == "readme":
            with phase("copy the tree (a fresh clone's files)"):
                copy_tracked_tree(work / "clone")
            command = readme_first_command(ROOT / "README.md")
            print(f"[smoke] running the README's first command in {work / 'clone'}: {command}")
            argv, env, cwd, user = ["bash", "-c", command], dict(os.environ), work / "clone", None
            env = {k: v for k, v in env.items() if not k.startswith(("TREASUREHUNT_", "VIRTUAL_ENV"))}
            data_dir = work / "clone" / "treasurehunt-data"
            start_timeout = INSTALL_TIMEOUT_S + START_TIMEOUT_S  # the command installs before it serves
        else:
            with phase("container-equivalent install (pip install . of what the Dockerfile copies)"):
                argv, env, cwd, user = container_install(work)
            data_dir = work / "data"
            start_timeout = START_TIMEOUT_S
            print(f"[smoke] running the Dockerfile's CMD as {user or 'this user'}: {' '.join(argv)}")
        if user:
            runuser = shutil.which("runuser") or "/usr/sbin/runuser"  # looked up on this shell's PATH
            argv = [runuser, "-u", user, "--", "env", *[f"{k}={v}" for k, v in env.items()], *argv]
        with phase("install and start" if mode == "readme" else "start"), log.open("wb") as out:
            proc = subprocess.Popen(
                argv, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
            )
            wait_until_serving(proc, log, start_timeout)
        with phase("pages"):
            check_pages()
        with phase("watch run drawn through the relay"):
            run_id = check_watch()
        with phase("enter the demo study"):
            check_study()
        with phase("a hunt of the demo study, drawn by a hunt worker"):
            check_hunt()
        with phase("SIGINT"):
            os.killpg(proc.pid, signal.SIGINT)
            try:
                status = proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                raise SmokeFailure("the server did not stop within 60 s of SIGINT") from None
            if status != 0:
                raise SmokeFailure(f"SIGINT ended the server with status {status}, not 0")
            output = log.read_text(errors="replace")
            if "Traceback" in output:
                raise SmokeFailure("the server printed a traceback")
            check_committed(data_dir, run_id)
            check_hunt_committed(data_dir)
        print(f"[smoke] {mode}: every check passed")
        return 0
    except (SmokeFailure, subprocess.CalledProcessError, subprocess.TimeoutExpired, OSError) as exc:
        print(f"[smoke] {mode}: FAILED: {exc}")
        if log.exists():
            print("[smoke] the server's output:\n" + log.read_text(errors="replace")[-6000:])
        return 1
    finally:
        if proc is not None and proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        if not keep:
            shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=["readme", "container"])
    parser.add_argument("--keep", action="store_true", help="keep the temporary folder (to look into it)")
    args = parser.parse_args(argv)
    return smoke(args.mode, args.keep)


if __name__ == "__main__":
    sys.exit(main())
