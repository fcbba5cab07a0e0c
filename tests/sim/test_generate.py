import pytest

from sim.generate import generate_rooms_and_corridors, wall
from sim.reachability import reachability_report
from sim.scenario import load_scenario, parse_scenario


def test_wall_with_doors_leaves_gaps():
    pieces = wall(0, 2, 10, 2, thickness_m=0.2, doors=[(3.0, 1.0), (8.0, 2.0)])
    spans = [(p[0][0], p[1][0]) for p in pieces]
    assert spans == [(0, 2.5), (3.5, 7.0), (9.0, 10.0)]
    assert all(p[0][1] == pytest.approx(1.9) and p[2][1] == pytest.approx(2.1) for p in pieces)
    vertical = wall(5, 0, 5, 4, doors=[(2.0, 1.0)])
    assert [(p[0][1], p[2][1]) for p in vertical] == [(0, 1.5), (2.5, 4.0)]
    with pytest.raises(ValueError, match="walls must be axis-aligned"):
        wall(0, 0, 1, 1)


@pytest.mark.parametrize("seed,rows,cols,n", [(0, 2, 3, 15), (1, 1, 2, 7), (2, 3, 3, 30)])
def test_generated_worlds_are_valid_and_observable(seed, rows, cols, n):
    data = generate_rooms_and_corridors(seed, n, rows=rows, cols=cols)
    sc = parse_scenario(data, data["id"])
    assert sc.n_targets == n and reachability_report(sc) == []
    assert generate_rooms_and_corridors(seed, n, rows=rows, cols=cols) == data


def test_generator_rejects_bad_arguments():
    with pytest.raises(ValueError, match="rows and cols must be >= 1, got rows=0, cols=2"):
        generate_rooms_and_corridors(0, 5, rows=0, cols=2)


def test_target_ids_are_shuffled_with_the_seed():
    a = generate_rooms_and_corridors(3, 12)
    ids = [t["id"] for t in a["targets"]]
    assert sorted(ids) == [f"t{i:02d}" for i in range(1, 13)]
    assert ids != sorted(ids)  # an id says nothing of the placement order (round-robin over rooms)
    assert ids == [t["id"] for t in generate_rooms_and_corridors(3, 12)["targets"]]


@pytest.mark.parametrize("name", ["webots-a-15", "webots-b-15", "matlab-1", "human-study"])
def test_shipped_robot_world_ids_are_not_in_design_order(name):
    ids = [t.id for t in load_scenario(name).targets]
    assert sorted(ids) == [f"t{i:02d}" for i in range(1, len(ids) + 1)]
    assert ids != sorted(ids)
