"""A watch run as the client asks for it (`RunIn`), turned into what the run manager starts (`RunSpec`).

| part | from |
|---|---|
| the scenario | a shipped scenario's name or alias, an upload (`upload:<id>`), a stored session's (replay) |
| the lanes | registered strategies (with an uploaded parameter file each, a done fit job's, or none), |
|  | a preset's, a replay's |
| the condition and seed | as given, a preset's first condition, or the replayed session's |

Refusals are `HTTPException`s: 404 names an unknown scenario, strategy, preset or session and lists what
exists (`{message, known}`), 422 says what does not fit, 401 a replay (or a fit job's parameters: they are
fitted to participants' data) without the experimenter token.
Nothing a browser names is opened as a server path.
"""

from __future__ import annotations

import json
from typing import Any, Literal

from fastapi import HTTPException
from pydantic import BaseModel, ConfigDict, Field

from app.live.watch import LaneSpec, RunSpec
from app.store import Store
from app.web.uploads import Uploads
from sim.log import logged_scenario
from sim.world import Scenario


class LaneIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=64, description="a registered strategy")
    params_upload: str | None = Field(None, max_length=64, description="id of an uploaded parameter file")
    params_fit: str | None = Field(
        None,
        max_length=200,
        pattern=r"^[0-9a-f]{32}/[A-Za-z0-9._-]{1,100}$",
        description="JOB/FILE: a parameter file a done fit job wrote (e.g. its fit.json); experimenter only",
    )


class RunIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    scenario: str | None = Field(None, max_length=200, description="shipped name or alias, or upload:<id>")
    condition: str | None = Field(None, max_length=100, description="none, fog, fog+money, time=120, …")
    # up to 128 bits (a participant's hunt); a browser sends it as decimal text, which keeps every digit
    seed: int = Field(0, ge=0, lt=2**128)
    strategies: list[LaneIn] = Field(default_factory=list, max_length=16)
    preset: str | None = Field(
        None,
        max_length=64,
        description="a bench preset: its strategies (and, unless given, its first scenario and condition)",
    )
    known_map: bool = False
    replay_session: str | None = Field(None, max_length=64, description="a stored session to replay")
    replay_episode: int | None = Field(
        None, ge=0, description="only this episode of the session (a participant's session holds several)"
    )
    speed: Literal["1x", "4x", "16x", "max"] = "1x"


def not_found(what: str, name: str, known: list[str]) -> HTTPException:
    return HTTPException(404, {"message": f"unknown {what} {name!r}", "known": known})


def scenario_for(uploads: Uploads, name: str) -> tuple[Scenario, str, dict[str, Any]]:
    """(Scenario, display label, meta to keep with the session)."""
    from sim.scenario import ScenarioError, load_scenario, shipped_scenarios

    if name.startswith("upload:"):
        item = uploads.get(name[7:], "scenario")
        return (
            item["scenario"],
            item["label"],
            {"scenario_json": item["json"], "scenario_file": item["label"]},
        )
    if "/" in name or name.endswith(".json"):  # never read server paths named by a browser
        raise HTTPException(422, f"scenario {name!r}: give a shipped scenario's name, or upload the file")
    shipped = shipped_scenarios()
    known = sorted([*shipped, *(a for i in shipped.values() for a in i["aliases"])])
    if name not in known:  # a name only: load_scenario would open "." or any folder as a path
        raise not_found("scenario", name, known)
    try:
        scenario = load_scenario(name)
    except ScenarioError:
        raise not_found("scenario", name, known) from None
    return scenario, scenario.id, {}


def lane_for(
    uploads: Uploads, lane: LaneIn, store: Store | None = None, experimenter: bool = False
) -> LaneSpec:
    from strategies.registry import REGISTRY, strategy_names

    if lane.name not in REGISTRY or lane.name == "replay":
        raise not_found("strategy", lane.name, [n for n in strategy_names() if n != "replay"])
    if lane.params_fit is not None:
        if lane.params_upload is not None:
            raise HTTPException(422, f"{lane.name}: give params_upload or params_fit, not both")
        if not experimenter or store is None:
            raise HTTPException(401, "parameters fitted to participants' data need the experimenter token")
        return fitted_lane(store, lane.name, lane.params_fit)
    if lane.params_upload is None:
        return LaneSpec(lane.name)
    item = uploads.get(lane.params_upload, "params")
    if item["strategy"] != lane.name:
        raise HTTPException(
            422, f"uploaded parameters {item['label']!r} are for {item['strategy']!r}, not {lane.name!r}"
        )
    return LaneSpec(lane.name, params=item["params"], params_source=item["label"])


def fitted_lane(store: Store, strategy: str, where: str) -> LaneSpec:
    """A lane driven by the parameters a done fit job wrote (`JOB/FILE`), labelled by whose data they fit."""
    from app.store import UnknownFitJob, UnknownParticipant
    from strategies.registry import parse_params

    job_id, name = where.split("/", 1)
    try:
        job = store.fit_job(job_id)
    except UnknownFitJob:
        raise HTTPException(404, f"params_fit: no fit job {job_id!r}") from None
    if job.state != "done":
        raise HTTPException(409, f"params_fit: fit job {job_id} is {job.state}, not done")
    files = job.files or {}
    if name not in files:
        raise HTTPException(
            404, {"message": f"params_fit: job {job_id} wrote no {name!r}", "known": sorted(files)}
        )
    try:
        params = parse_params(strategy, json.loads(files[name]), f"{job.analysis} fit {job_id[:8]}: {name}")
    except ValueError as exc:  # another strategy's, or a fit that refused to write parameters (and why)
        raise HTTPException(422, str(exc)) from None
    if job.participants is None:
        who = "every included participant"
    elif len(job.participants) == 1:
        try:
            person = store.get_participant(job.participants[0])
            who = person.external_pid or person.id[:8]
        except UnknownParticipant:
            who = job.participants[0][:8]
    else:
        who = f"{len(job.participants)} participants"
    return LaneSpec(strategy, params=params, params_source=f"fitted to {who}, job {job_id[:8]}")


def replay_lanes(
    store: Store, session_id: str, episode: int | None = None
) -> tuple[Scenario, str, str, int, list[LaneSpec], dict[str, Any]]:
    from sim.scenario import load_scenario, parse_scenario

    try:
        detail = store.session_detail(session_id)
        logs = store.episode_logs(session_id)
    except KeyError:
        raise HTTPException(404, f"no stored session {session_id!r}") from None
    if not logs:
        raise HTTPException(422, f"session {session_id!r} has no episodes to replay")
    if episode is not None:
        indices = [e.index for e in detail.episodes]
        if episode not in indices:
            raise HTTPException(404, f"session {session_id!r} has no episode {episode} (it has {indices})")
        logs = [logs[indices.index(episode)]]
    first = logs[0].header
    keys = {
        (lg.header["scenario"]["content_hash"], lg.header["condition"]["name"], lg.header["seed"])
        for lg in logs
    }
    if len(keys) > 1:
        raise HTTPException(
            422,
            f"session {session_id!r} mixes worlds, conditions or seeds: {sorted(keys)}; "
            "only episodes of one world and seed can be replayed side by side",
        )
    meta = detail.summary.meta or {}
    if meta.get("scenario_json"):
        scenario = parse_scenario(meta["scenario_json"], meta.get("scenario_file", "stored scenario"))
    else:
        scenario = load_scenario(first["scenario"]["id"])
    if scenario.content_hash != first["scenario"]["content_hash"]:
        raise HTTPException(
            422,
            f"session {session_id!r} was run on a different version of {first['scenario']['id']!r} "
            "(content hash differs); it cannot be replayed on this one",
        )
    # from the logged start (a study's hunt draws it from a region the scenario file lacks) and under the
    # logged horizon and budget: the replay and the robots beside it run as the participant did
    scenario = logged_scenario(scenario, first)
    lanes = [LaneSpec("replay", replay=lg, label=f"{lg.header['agent']['name']} (replay)") for lg in logs]
    extra = {"replay_of": session_id}
    if meta.get("scenario_json"):
        extra |= {"scenario_json": meta["scenario_json"], "scenario_file": meta.get("scenario_file")}
    return scenario, scenario.id, first["condition"]["name"], int(first["seed"]), lanes, extra


def build_spec(body: RunIn, *, max_lanes: int, uploads: Uploads, store: Store, experimenter: bool) -> RunSpec:
    """The run `body` asks for; `experimenter`: the request carries the experimenter token (a replay
    reads stored data, so it needs it)."""
    from app.presets import PRESETS, preset_names
    from sim.conditions import Condition

    lanes: list[LaneSpec] = []
    meta: dict[str, Any] = {}
    scenario = label = None
    condition, seed = body.condition, body.seed
    if body.replay_session is not None:
        if not experimenter:
            raise HTTPException(401, "replaying a stored session needs the experimenter token")
        scenario, label, rc, rs, lanes, meta = replay_lanes(store, body.replay_session, body.replay_episode)
        if condition is not None and Condition.parse(condition).name != rc:
            raise HTTPException(422, f"the stored session ran under {rc!r}, not {condition!r}")
        condition, seed = rc, rs
    names = list(body.strategies)
    if body.preset is not None:
        preset = PRESETS.get(body.preset)
        if preset is None:
            raise not_found("preset", body.preset, preset_names())
        names = names or [LaneIn(name=s) for s in preset.strategies]
        if body.scenario is None and scenario is None:
            body = body.model_copy(update={"scenario": preset.scenarios[0]})
        condition = condition or preset.conditions[0]
    lanes += [lane_for(uploads, lane, store, experimenter) for lane in names]
    if scenario is None:
        if body.scenario is None:
            raise HTTPException(422, "give a scenario (or a preset, or a stored session to replay)")
        scenario, label, meta = scenario_for(uploads, body.scenario)
    if not lanes:
        raise HTTPException(422, "choose at least one strategy (or a preset)")
    if len(lanes) > max_lanes:
        raise HTTPException(422, f"{len(lanes)} strategies asked for; at most {max_lanes} run side by side")
    condition = condition or "none"
    try:
        cond_name = Condition.parse(condition).name
        Condition.parse(condition).resolve(scenario)
    except ValueError as exc:
        raise HTTPException(422, f"condition: {exc}") from None
    return RunSpec(scenario, label, cond_name, seed, tuple(lanes), known_map=body.known_map, meta=meta)
