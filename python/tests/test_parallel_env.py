"""make_env: every registered scenario through PettingZoo's own API and seed tests, parameters
validated as the TOML's, masks, errors and metrics."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from pettingzoo.utils.conversions import parallel_to_aec

import marlcpp

SCENARIOS = marlcpp.scenario_names()


def test_every_built_in_scenario_is_registered():
    assert {"cartpole", "chain_maxbias", "matrix_game", "spread", "task_allocation", "uavbs"} <= set(SCENARIOS)


# PettingZoo's tests report API deviations as warnings: here any warning fails the test.
@pytest.mark.parametrize("name", SCENARIOS)
def test_pettingzoo_parallel_api(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(marlcpp.make_env(name), num_cycles=1000)


@pytest.mark.parametrize("name", SCENARIOS)
def test_pettingzoo_parallel_seed(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_seed_test(lambda: marlcpp.make_env(name))


@pytest.mark.parametrize("name", SCENARIOS)
def test_pettingzoo_aec_api_through_parallel_to_aec(name):
    # AEC tools take the scenarios through PettingZoo's own conversion.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        api_test(parallel_to_aec(marlcpp.make_env(name)), num_cycles=300)


@pytest.mark.parametrize("name", SCENARIOS)
def test_observations_masks_and_state_fit_their_spaces(name):
    env = marlcpp.make_env(name)
    obs, infos = env.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(env.scenario_spec["horizon"] + 1):
        for agent in env.agents:
            assert env.observation_space(agent).contains(obs[agent])
            assert obs[agent]["action_mask"].dtype == np.int8 and obs[agent]["action_mask"].any()
        assert env.state_space.contains(env.state())
        actions = {agent: int(rng.choice(np.flatnonzero(obs[agent]["action_mask"]))) for agent in env.agents}
        obs, rewards, terminated, truncated, infos = env.step(actions)
        if not env.agents:
            break
    assert not env.agents, "every scenario ends within its horizon"
    ended = next(iter(infos.values()))
    assert set(ended) == {"episode", "episode_series"} and ended["episode"], "the last step carries the episode metrics"


def test_the_same_seed_replays_the_episode_and_reset_without_one_continues_the_stream():
    env = marlcpp.make_env("spread")  # landmarks and agents placed at random per episode

    def first_observation(seed=None):
        obs, _ = env.reset(seed=seed)
        return obs["agent_0"]["observation"]

    a = first_observation(7)
    b = first_observation()  # the next episode of seed 7's stream
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(first_observation(7), a)
    np.testing.assert_array_equal(first_observation(), b)
    assert env.episode_seed == marlcpp._core.derive_seed(7, 1)


def test_parameters_are_validated_as_the_toml_is():
    env = marlcpp.make_env("uavbs", users={"count": 12}, params={"channel.g1": 12.0})
    assert env.scenario_params["users"]["count"] == 12
    assert env.scenario_params["channel"]["g1"] == 12.0
    with pytest.raises(ValueError, match=r"unknown key 'scenario\.users\.cont' \(did you mean 'scenario\.users\.count'\?\)"):
        marlcpp.make_env("uavbs", users={"cont": 40})
    with pytest.raises(ValueError, match=r"scenario\.users\.count: expected an integer in \[1, 100000\], got -3"):
        marlcpp.make_env("uavbs", users={"count": -3})
    with pytest.raises(ValueError, match=r"scenario\.users\.count: expected an integer"):
        marlcpp.make_env("uavbs", users={"count": "many"})
    with pytest.raises(ValueError, match=r"unknown scenario 'uavb'.*did you mean 'uavbs'"):
        marlcpp.make_env("uavb")
    with pytest.raises(ValueError, match=r"scenario\.users\.count is given twice"):
        marlcpp.make_env("uavbs", users={"count": 3}, params={"users.count": 4})
    with pytest.raises(ValueError, match=r"is not a parameter value"):
        marlcpp.make_env("uavbs", users={"count": object()})
    assert issubclass(marlcpp.Error, ValueError)


def test_a_preset_gives_its_scenario_table_and_run_seed_and_keywords_override_it(repo):
    preset = repo / "configs/uavbs/proposed_cpu.toml"
    env = marlcpp.make_env(config=preset)
    assert env.scenario_spec["name"] == "uavbs"
    assert env.scenario_params["users"]["count"] == 20
    assert marlcpp.make_env(config=preset, users={"count": 40}).scenario_params["users"]["count"] == 40
    with pytest.raises(ValueError, match=r"its \[scenario\] is 'uavbs', not 'spread'"):
        marlcpp.make_env("spread", config=preset)


def test_nested_parameters_reach_cpp_as_they_are():
    # NumPy values are the values the TOML would hold; a dotted key inside a nested dict is a
    # path, as TOML reads it; a value beyond TOML's 64-bit integers is refused naming the key.
    env = marlcpp.make_env("uavbs", users={"count": np.int64(12), "margin_m": np.float32(1.5)},
                           params={"channel": {"g1": 12.5}, "uav.count": 3})
    assert env.scenario_params["users"]["count"] == 12 and type(env.scenario_params["users"]["count"]) is int
    assert env.scenario_params["users"]["margin_m"] == 1.5
    assert env.scenario_params["channel"]["g1"] == 12.5
    assert env.scenario_spec["num_agents"] == 3
    with pytest.raises(marlcpp.Error, match=r"^make_env: scenario\.channel\.g1 is given twice$"):
        marlcpp.make_env("uavbs", params={"channel.g1": 12.0}, channel={"g1": 13.0})
    with pytest.raises(marlcpp.Error, match=r"^make_env: scenario\.users\.count: 9223372036854775808 is outside TOML's integers \(signed 64-bit\)"):
        marlcpp.make_env("uavbs", users={"count": 2**63})
    with pytest.raises(marlcpp.Error, match=r"^make_env: scenario\.users\.count: expected an integer in \[1, 100000\], got -3"):
        marlcpp.make_env("uavbs", users={"count": np.int8(-3)})


def test_a_config_file_is_read_once_as_marl_train_reads_it(tmp_path):
    # `extends` resolved, the file's [scenario] tables under the keywords (which replace single
    # keys, not whole tables) and its [run] seed, which run_seed= overrides.
    (tmp_path / "base.toml").write_text('[run]\nseed = 9\n[scenario]\nname = "uavbs"\n[scenario.users]\n'
                                        'count = 12\nmargin_m = 1.5\n')
    config = tmp_path / "run.toml"
    config.write_text('extends = "base.toml"\n[scenario.users]\ncount = 14\n')
    env = marlcpp.make_env(config=config)
    assert env.scenario_params["users"]["count"] == 14 and env.scenario_params["users"]["margin_m"] == 1.5
    assert env.run_seed == 9
    env = marlcpp.make_env(config=config, users={"margin_m": 2.0}, run_seed=4)
    assert env.scenario_params["users"]["count"] == 14 and env.scenario_params["users"]["margin_m"] == 2.0
    assert env.run_seed == 4
    vec = marlcpp.VectorEnv(config=config, num_envs=2)
    vec.reset()
    assert vec.episode_seeds.tolist() == [9, 10], "copy k starts from run seed + k"
    (tmp_path / "bad.toml").write_text('extends = "base.toml"\n[scenario.users]\ncount = 0\n')
    with pytest.raises(marlcpp.Error, match=rf"^{re.escape(str(tmp_path / 'bad.toml'))}:3:\d+: scenario\.users\.count: "
                                             r"expected an integer in \[1, 100000\], got 0"):
        marlcpp.make_env(config=tmp_path / "bad.toml")


@pytest.mark.parametrize("seed, got", [("1.5", "a real number 1.5"), ("-3", "-3"), ('"7"', 'a string "7"')])
def test_a_config_files_run_seed_is_refused_as_marl_train_refuses_it(tmp_path, marl_binary, seed, got):
    # Before, [run] seed = 1.5 played seed 1 and -3 played 18446744073709551613.
    config = tmp_path / "run.toml"
    config.write_text(f'[run]\nseed = {seed}\n[trainer]\nepisodes = 1\n[scenario]\nname = "matrix_game"\n'
                      '[algo]\nname = "random"\n')
    message = rf"{re.escape(str(config))}:2:\d+: run\.seed: expected an integer >= 0, got {re.escape(got)}"
    for make in (lambda: marlcpp.make_env(config=config), lambda: marlcpp.VectorEnv(config=config, num_envs=2)):
        with pytest.raises(marlcpp.Error, match=rf"^{message}$"):
            make()
    train = subprocess.run([str(marl_binary), "train", str(config), "--out", str(tmp_path / "run")],
                           capture_output=True, text=True)
    assert train.returncode != 0 and re.search(message, train.stderr), train.stderr


@pytest.mark.parametrize("seed, got", [(-1, "-1"), (1.5, "a real number 1.5"), (True, "a boolean true"),
                                       ("7", 'a string "7"')])
def test_a_run_seed_keyword_is_refused_naming_it(seed, got):
    # Before, run_seed=-1 raised pybind's "incompatible constructor arguments".
    with pytest.raises(marlcpp.Error, match=rf"^make_env run_seed: run\.seed: expected an integer >= 0, "
                                            rf"got {re.escape(got)}$"):
        marlcpp.make_env("matrix_game", run_seed=seed)
    with pytest.raises(marlcpp.Error, match=r"^VectorEnv run_seed: run\.seed: expected an integer >= 0"):
        marlcpp.VectorEnv("matrix_game", 2, run_seed=seed)
    with pytest.raises(marlcpp.Error, match=r"^make_env run_seed: run\.seed: 18446744073709551616 is outside TOML's integers \(signed 64-bit\)"):
        marlcpp.make_env("matrix_game", run_seed=2**64)
    assert marlcpp.make_env("matrix_game", run_seed=np.uint32(5)).run_seed == 5


def test_an_illegal_action_raises_with_marls_message():
    env = marlcpp.make_env("uavbs")
    obs, _ = env.reset(seed=1)
    masked = int(np.flatnonzero(obs["agent_1"]["action_mask"] == 0)[0])
    actions = {agent: int(np.flatnonzero(obs[agent]["action_mask"])[0]) for agent in env.agents}
    actions["agent_1"] = masked
    with pytest.raises(marlcpp.IllegalActionError, match=rf"uavbs: step 0, agent 1: action {masked} is masked \(legal: "):
        env.step(actions)
    with pytest.raises(marlcpp.IllegalActionError, match=r"action 99 is outside \[0, 47\)"):
        env.step({**actions, "agent_1": 99})
    with pytest.raises(marlcpp.IllegalActionError, match=r"agent 1: action 4294967296 is outside \[0, 47\)"):
        env.step({**actions, "agent_1": 2**32})  # as an int32 it would wrap to 0, a legal action
    with pytest.raises(ValueError, match=r"missing \['agent_2'\]"):
        env.step({agent: a for agent, a in actions.items() if agent != "agent_2"})
    with pytest.raises(TypeError, match=r"agent_0's action must be an integer"):
        env.step({**actions, "agent_0": 1.5})
    with pytest.raises(OverflowError, match=r"agent_1's action 18446744073709551616 does not fit a 64-bit integer"):
        env.step({**actions, "agent_1": 2**64})
    legal = {agent: np.uint8(np.flatnonzero(obs[agent]["action_mask"])[0]) for agent in env.agents}
    _, rewards, *_ = env.step(legal)  # any integer type
    assert set(rewards) == set(env.possible_agents)


def test_action_space_sample_draws_legal_actions_now():
    env = marlcpp.make_env("uavbs")
    obs, _ = env.reset(seed=2)
    space = env.action_space("agent_0")
    space.seed(0)
    legal = set(np.flatnonzero(obs["agent_0"]["action_mask"]))
    assert {int(space.sample()) for _ in range(200)} <= legal
    assert len(legal) < space.n, "uavbs masks some actions at reset"


def test_the_extension_and_a_scenario_plugin_load_no_libtorch(build_dir):
    # In a fresh interpreter: other tests of this session import torch on purpose.
    plugin = build_dir / "plugins/libmarl_example_corridor.so"
    code = (
        "import marlcpp, sys\n"
        f"marlcpp.load_plugin({str(plugin)!r})\n"
        "env = marlcpp.make_env('corridor'); env.reset(seed=1)\n"
        "env = marlcpp.make_env('uavbs'); env.reset(seed=1)\n"
        "maps = open('/proc/self/maps').read()\n"
        "assert 'libmarl_core' in maps, 'libmarl_core.so is not loaded'\n"
        "assert 'libtorch' not in maps and 'libmarl.so' not in maps, 'libtorch or libmarl.so is loaded'\n"
        "assert 'torch' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_plugin_scenario_loads_and_passes_the_api_test(build_dir):
    plugin = build_dir / "plugins/libmarl_example_corridor.so"
    assert plugin.is_file(), f"{plugin} is missing: build marl first"
    added = marlcpp.load_plugin(plugin)
    assert "corridor" in added or "corridor" in marlcpp.scenario_names()
    parallel_api_test(marlcpp.make_env("corridor", agents=3), num_cycles=200)
    parallel_seed_test(lambda: marlcpp.make_env("corridor", agents=3))
    with pytest.raises(ValueError, match=r"plugin"):
        marlcpp.load_plugin(build_dir / "no_such_plugin.so")


def test_the_entity_declaration_reaches_python_and_indexes_the_observation():
    env = marlcpp.make_env("uavbs", users={"max_count": 6, "count": 4, "layout": "per_episode"},
                           observation={"user_position": True})
    entities = env.scenario_spec["entities"]
    assert entities["name"] == "users" and entities["max_count"] == 6 and entities["first_action"] == 7
    names = [name for name, _, _ in entities["features"]]
    assert names[:3] == ["snr", "observed", "candidate"] and "present" in names
    present_name, offset, stride = entities["features"][entities["presence_feature"]]
    assert present_name == "present"
    obs, _ = env.reset(seed=3)
    row = obs["agent_0"]["observation"]
    presence = [row[offset + slot * stride] for slot in range(6)]
    assert presence == [1, 1, 1, 1, 0, 0]  # four users, two padding slots
    assert marlcpp.make_env("matrix_game").scenario_spec["entities"] is None
