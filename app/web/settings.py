"""Settings of the web app, from the environment (`TREASUREHUNT_*`) and `treasurehunt serve`'s options.

| setting | env | default |
|---|---|---|
| data_dir | TREASUREHUNT_DATA_DIR | ./treasurehunt-data (the SQLite file lives here) |
| database_url | TREASUREHUNT_DATABASE_URL | SQLite in data_dir; `postgresql+psycopg://…` for PostgreSQL |
| admin_token | TREASUREHUNT_ADMIN_TOKEN | none: generated at first start, printed once, kept as a hash |
| static_dir | TREASUREHUNT_STATIC_DIR | the repository's `static/` |
| max_runs | TREASUREHUNT_MAX_RUNS | 4 live watch runs per process |
| max_lanes | TREASUREHUNT_MAX_LANES | 9 strategies per watch run |
| anonymous_runs_per_client | TREASUREHUNT_ANONYMOUS_RUNS_PER_CLIENT | 2 live runs per client (no token) |
| anonymous_starts_per_window | TREASUREHUNT_ANONYMOUS_STARTS_PER_WINDOW | 12 starts per client (no token)… |
| anonymous_start_window_s | TREASUREHUNT_ANONYMOUS_START_WINDOW_S | …in any 300 s |
| websockets_per_client | TREASUREHUNT_WEBSOCKETS_PER_CLIENT | 64 websockets open at once per client address |
| max_upload_bytes | TREASUREHUNT_MAX_UPLOAD_BYTES | 2 MB per uploaded file (an imported log: 50 times that) |
| allowed_origins | TREASUREHUNT_ALLOWED_ORIGINS | more origins for websockets (JSON list): a proxy's |
| worker_id | TREASUREHUNT_WORKER_ID | none; `a`: run ids `a-…`, cookie th_instance=a (several instances) |
| hunt_workers | TREASUREHUNT_HUNT_WORKERS | one per core: processes the hunts run in (0: none) |
| fit_workers | TREASUREHUNT_FIT_WORKERS | 1 fit job at a time in this process's children (0: none here) |
| fit_dask_address | TREASUREHUNT_FIT_DASK_ADDRESS | none; a scheduler (`tcp://host:8786`): fits run there |
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

REPO_STATIC_DIR = Path(__file__).resolve().parents[2] / "static"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="TREASUREHUNT_", frozen=True, extra="ignore")

    data_dir: Path = Path("treasurehunt-data")
    database_url: str | None = None
    admin_token: SecretStr | None = None
    static_dir: Path = REPO_STATIC_DIR
    max_runs: int = Field(4, ge=1, le=64)
    max_lanes: int = Field(9, ge=1, le=16)
    # watch runs started without the experimenter token, per client address (app.live.manager)
    anonymous_runs_per_client: int = Field(2, ge=1, le=64)
    anonymous_starts_per_window: int = Field(12, ge=1)
    anonymous_start_window_s: float = Field(300.0, gt=0)
    # websockets open at once per client address, over every route (app.web.sockets): 2 a participant
    websockets_per_client: int = Field(64, ge=2, le=100_000)
    max_upload_bytes: int = Field(2_000_000, ge=1_000)
    allowed_origins: list[str] = []
    # with several app instances behind one proxy: each instance's name, put in front of its run ids and
    # in the th_instance cookie (app.web.routing), so the proxy can send a run's and a participant's
    # requests and websockets to the instance that holds them (docs/app.md, "Several app instances")
    worker_id: str = Field("", pattern=r"^[a-z0-9]{0,16}$")
    # the participants' hunts run in this many worker processes (app.live.hunts); None: one per core
    hunt_workers: int | None = Field(None, ge=0, le=64)
    # a study's fits (app.results.jobs) run in this many child processes at once; 0: this instance runs
    # none (with several instances sharing a database, any instance with workers takes the queued jobs)
    fit_workers: int = Field(1, ge=0, le=16)
    # with a Dask scheduler's address, the fit jobs run as tasks on its cluster (fit_workers at once)
    fit_dask_address: str | None = Field(None, max_length=200)

    @property
    def max_import_bytes(self) -> int:
        """The largest event-log file `POST /api/sessions/import` takes: a long session's log."""
        return 50 * self.max_upload_bytes

    @property
    def hunt_worker_count(self) -> int:
        return (os.cpu_count() or 1) if self.hunt_workers is None else self.hunt_workers

    @field_validator("static_dir")
    @classmethod
    def _has_pages(cls, value: Path) -> Path:
        if not (value / "index.html").is_file():
            raise ValueError(
                f"{value} holds no index.html: set TREASUREHUNT_STATIC_DIR to the project's static/ folder"
            )
        return value


@lru_cache(maxsize=1)
def default_settings() -> Settings:
    return Settings()
