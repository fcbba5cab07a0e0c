import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim.env


@pytest.mark.parametrize(
    "scenario,condition",
    [("webots-a", "none"), ("webots-a", "fog"), ("lab-3", "fog+money"), ("human-study", "time+money")],
)
def test_env_passes_the_gymnasium_checker(scenario, condition):
    env = gymnasium.make("TreasureHunt-v0", scenario=scenario, condition=condition)
    check_env(env.unwrapped, skip_render_check=True)


def test_env_plays_an_episode_and_rewards_information():
    env = gymnasium.make("TreasureHunt-v0", scenario="lab-1", condition="none")
    obs, _info = env.reset(seed=4)
    assert obs["targets"].shape == (7, 8)  # six targets and the false-alarm slot
    visible = np.flatnonzero(obs["targets"][:, 0])
    total = 0.0
    for _ in range(200):
        active = np.flatnonzero(obs["targets"][:, 1])
        test = 1 + int(active[0]) if len(active) else 0
        obs, reward, terminated, truncated, _ = env.step({"motion": np.array([0.0, 0.4]), "test": test})
        total += reward
        if terminated or truncated:
            break
    assert len(visible) > 0 and total > 0
    assert obs["budget_left"][0] == -1.0


def test_module_path_id_works_without_import():
    env = gymnasium.make("sim.env:TreasureHunt-v0", scenario="lab-2", condition="fog")
    obs, _ = env.reset(seed=0)
    assert obs["pose"].tolist() == [0.0, 0.0, 0.0]  # odometry frame under fog


def test_bad_reward_weight_is_refused():
    with pytest.raises(ValueError, match=r"unknown reward weight\(s\) \['X'\]"):
        sim.env.TreasureHuntEnv("lab-1", reward_weights={"X": 1.0})


def test_false_alarms_take_the_last_slot_and_are_refused():
    env = sim.env.TreasureHuntEnv("lab-1", "none")
    env.reset(seed=0)
    seen = refused = 0
    for _ in range(300):
        obs, _, terminated, truncated, info = env.step(
            {"motion": np.array([0.2, 0.5]), "test": 7}
        )  # observe slot 6
        outcome = info["outcome"]
        assert outcome is not None and not outcome.accepted
        refused += 1
        seen += int(obs["targets"][6, 0])
        if terminated or truncated:
            break
    assert seen > 0 and refused == 300  # lab-1 has false alarms at 1 % per step; reading one always fails


@pytest.mark.parametrize("scenario", ["webots-a-15", "matlab-3", "human-study"])
def test_slots_follow_first_sighting_not_the_file(scenario):
    # the slots ever used are always 0..m-1, taken in the order the targets first come into view
    env = sim.env.TreasureHuntEnv(scenario, "none")
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        r = obs["targets"].shape[0] - 1
        used: list[int] = []
        for _ in range(600):
            for i in np.flatnonzero(obs["targets"][:r, 0]):
                if int(i) not in used:
                    used.append(int(i))
            assert sorted(used) == list(range(len(used)))
            assert used == list(range(len(used)))  # first sighting takes the next free slot
            obs, _, terminated, truncated, _ = env.step({"motion": np.array([0.45, 0.3]), "test": 0})
            if terminated or truncated:
                break
        assert len(used) >= 2
        assert used == list(range(len(used)))
    # a slot no target has been given yet cannot be read
    env.reset(seed=0)
    _, _, _, _, info = env.step({"motion": np.array([0.0, 0.0]), "test": r})
    assert info["outcome"] is not None and not info["outcome"].accepted
