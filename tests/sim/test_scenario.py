import copy
import json

import pytest

from sim.reachability import reachability_report
from sim.scenario import (
    ScenarioError,
    load_scenario,
    parse_scenario,
    scenario_json,
    shipped_scenarios,
)
from tests.sim.conftest import scenario_data

SHIPPED = list(shipped_scenarios())


def test_the_paper_workspaces_ship():
    names = set(SHIPPED)
    for n in (
        "human-study",
        "lab-1",
        "lab-2",
        "lab-3",
        *(f"matlab-{i}" for i in range(1, 5)),
        *(f"webots-{w}-{r}" for w in "ab" for r in (7, 13, 15)),
    ):
        assert n in names
    assert load_scenario("webots-a").id == "webots-a-15"
    assert load_scenario("webots-b").id == "webots-b-15"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads_and_every_target_is_observable(name):
    sc = load_scenario(name)
    assert sc.n_targets == shipped_scenarios()[name]["targets"]
    assert reachability_report(sc) == []
    # The completed form parses to the same scenario.
    again = parse_scenario(json.loads(json.dumps(scenario_json(sc))), "round-trip")
    assert again.content_hash == sc.content_hash


def test_shipped_sizes_follow_the_design():
    hs = load_scenario("human-study")
    assert (hs.workspace.width_m, hs.workspace.height_m, hs.n_targets, hs.limits.budget) == (10, 10, 30, 30)
    assert hs.agent.kind == "human" and hs.sensors.passive.radius_m == 8.0
    for name in ("webots-a-7", "webots-b-13", "matlab-3"):
        sc = load_scenario(name)
        assert (sc.workspace.width_m, sc.workspace.height_m) == (20, 20)
    lab = load_scenario("lab-2")
    assert (lab.workspace.width_m, lab.workspace.height_m, lab.n_targets) == (3.05, 1.83, 8)
    assert load_scenario("lab-1").n_targets == 6 and load_scenario("lab-3").n_targets == 2


def test_load_by_path(tmp_path):
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(scenario_data()))
    sc = load_scenario(str(path))
    assert sc.id == "tiny" and sc.source == str(path)
    # The defaults are filled in.
    assert sc.agent.radius_m == 0.2 and sc.sensors.passive.radius_m == 5.0 and sc.dt_s == 0.1


def test_hash_ignores_spelling_of_defaults():
    a = parse_scenario(scenario_data(), "a")
    b = parse_scenario(scenario_data(dt_s=0.1, sensors={"depth_rays": 100}), "b")
    c = parse_scenario(scenario_data(dt_s=0.05), "c")
    assert a.content_hash == b.content_hash != c.content_hash


def bad(mutate, match):
    data = scenario_data(
        targets=((2.0, 1.0), (4.0, 3.0)), obstacles=[[(3, 0.5), (3.5, 0.5), (3.5, 1.5), (3, 1.5)]]
    )
    mutate(data)
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(data, "my-world.json")


def test_target_inside_an_obstacle():
    def m(d):
        d["targets"][1]["position_m"] = [3.2, 1.0]

    bad(
        m,
        r"^my-world\.json: targets\[1\]\.position_m: "
        r"target 't2' at \(3\.2, 1\.0\) lies inside obstacle 'o1'$",
    )


def test_target_outside_the_bounds():
    def m(d):
        d["targets"][0]["position_m"] = [7.5, 1.0]

    bad(
        m, r"my-world\.json: targets\[0\]\.position_m: target 't1' at \(7\.5, 1\.0\) is outside the workspace"
    )


def test_unknown_feature_value():
    def m(d):
        d["targets"][0]["features"] = {"shape": "pyramid"}

    bad(
        m,
        r"my-world\.json: targets\[0\]\.features\.shape: unknown value 'pyramid' for target 't1'; "
        r"expected one of \['sphere', 'cube'\]",
    )


def test_unknown_feature_name_and_class():
    def m(d):
        d["targets"][0]["features"] = {"smell": "sweet"}

    bad(m, r"targets\[0\]\.features: unknown feature 'smell' for target 't1'")

    def m2(d):
        d["targets"][0]["class"] = "gold"

    bad(m2, r"targets\[0\]\.class: unknown class 'gold' for target 't1'")


def test_negative_radius():
    def m(d):
        d["agent"]["radius_m"] = -0.2

    bad(m, r"^my-world\.json: agent\.radius_m: must be > 0, got -0\.2$")

    def m2(d):
        d["sensors"] = {"active": {"radius_m": -1}}

    bad(m2, r"^my-world\.json: sensors\.active\.radius_m: must be > 0, got -1$")


def test_duplicate_ids():
    def m(d):
        d["targets"][1]["id"] = "t1"

    bad(m, r"^my-world\.json: targets\[1\]\.id: duplicate target id 't1'$")

    def m2(d):
        d["workspace"]["obstacles"].append(copy.deepcopy(d["workspace"]["obstacles"][0]))

    bad(m2, r"workspace\.obstacles\[1\]\.id: duplicate obstacle id 'o1'")


def test_other_errors_name_the_field():
    def typo(d):
        d["agent"]["max_sped_mps"] = 1

    bad(typo, r"my-world\.json: agent: unknown field\(s\) \['max_sped_mps'\]")

    def start_in_wall(d):
        d["agent"]["start_pose"] = {"x_m": 3.2, "y_m": 1.0}

    bad(start_in_wall, r"agent\.start_pose: start \(3\.2, 1\.0\) lies inside obstacle 'o1'")

    def start_near_wall(d):
        d["agent"]["start_pose"] = {"x_m": 0.1, "y_m": 1.0}

    bad(start_near_wall, r"agent\.start_pose: start \(0\.1, 1\.0\) is 0\.100 m from a wall")

    def bow_tie(d):
        d["workspace"]["obstacles"][0]["vertices_m"] = [[1, 2], [2, 3], [2, 2], [1, 3]]

    bad(bow_tie, r"workspace\.obstacles\[0\]\.vertices_m: obstacle 'o1' is self-intersecting")

    def cpt(d):
        from sim.scenario import default_model_spec

        d["model"] = default_model_spec()
        d["model"]["cpts"]["shape"]["table"] = [[0.8, 0.3], [0.3, 0.7]]

    bad(cpt, r"my-world\.json: model: columns of the CPT of 'shape' must sum to 1, got \[1\.1, 1\.0\]")

    def nan(d):
        d["dt_s"] = float("nan")

    bad(nan, r"my-world\.json: dt_s: must be a finite number, got nan")

    def angle(d):
        d["sensors"] = {"passive": {"angle_deg": 400}}

    bad(angle, r"sensors\.passive\.angle_deg: must be <= 360\.0, got 400")


def test_invalid_json_and_missing_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"id": "x",\n "targets": [}')
    with pytest.raises(ScenarioError, match=r"broken\.json: line 2 column 14: invalid JSON"):
        load_scenario(str(path))
    with pytest.raises(ScenarioError, match=r"nowhere\.json: no such scenario file"):
        load_scenario("nowhere.json")
    with pytest.raises(ScenarioError, match=r"unknown scenario 'webots-c'; shipped scenarios are \["):
        load_scenario("webots-c")


def test_fixed_classes_and_features_are_kept():
    from sim.episode import Episode

    data = scenario_data(targets=((2.0, 1.0), (4.0, 3.0)))
    data["targets"][0].update({"class": "treasure", "features": {"shape": "cube", "texture": "plain"}})
    data["targets"][1].update({"features": {"colour": "blue"}})
    sc = parse_scenario(data, "fixed.json")
    model = sc.model
    for seed in range(20):
        ep = Episode(sc, "none", seed)
        ep.reset()
        t1, t2 = ep.truth
        assert t1.class_index == 0
        assert t1.feature_indices[0] == model.features[0].index("cube")
        assert t1.feature_indices[2] == model.features[2].index("plain")
        assert t2.feature_indices[1] == model.features[1].index("blue")


def test_unobservable_target_is_reported():
    # A target sealed in a box of walls cannot be observed from anywhere reachable.
    walls = [
        [(3, 1), (5, 1), (5, 1.1), (3, 1.1)],
        [(3, 3), (5, 3), (5, 3.1), (3, 3.1)],
        [(3, 1), (3.1, 1), (3.1, 3.1), (3, 3.1)],
        [(4.9, 1), (5, 1), (5, 3.1), (4.9, 3.1)],
    ]
    sc = parse_scenario(scenario_data(targets=((2.0, 1.0), (4.0, 2.0)), obstacles=walls), "sealed.json")
    assert reachability_report(sc) == ["t2"]


@pytest.mark.parametrize(
    ("active", "passive"),
    [({"radius_m": 6.0}, {}), ({"angle_deg": 120.0}, {}), ({}, {"radius_m": 1.0}), ({}, {"angle_deg": 45.0})],
)
def test_active_sector_outside_the_passive_one_is_refused(active, passive):
    # a target in S_I but outside S_P would count as visible: refused, naming both fields
    def m(d):
        d.setdefault("sensors", {})["active"] = active
        d["sensors"]["passive"] = passive

    bad(
        m,
        r"^my-world\.json: sensors\.active: S_I \(radius_m .*\) must lie inside S_P = sensors\.passive "
        r"\(radius_m .*\): sensors\.active\.radius_m <= sensors\.passive\.radius_m and "
        r"sensors\.active\.angle_deg <= sensors\.passive\.angle_deg$",
    )


def test_active_sector_equal_to_the_passive_one_is_accepted():
    data = scenario_data(targets=((2.0, 1.0),))
    data["sensors"] = {"active": {"radius_m": 5.0, "angle_deg": 90.0}, "passive": {"radius_m": 5.0}}
    parse_scenario(data, "ok.json")
