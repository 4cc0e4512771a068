"""Runs trained on a plugin's scenario: their run folder records the plugin (plugins.json), so
marlcpp.load_policy, whose `marl export` gets no --plugin, works on them, and refuses a recorded
plugin that moved, naming it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest

import marlcpp

# A small, quick DQN on the example plugin's corridor (DQN: `marl export` has a network to write).
SMALL_DQN = ['algo.name="dqn"', "algo.network.hidden=[16]", "algo.replay.warmup=8", "algo.batch_size=8",
             "trainer.episodes=20", "trainer.eval_every=0", "trainer.eval_episodes=2", 'trainer.progress="none"',
             "trainer.tensorboard=false"]


def train_on_plugin(marl_binary, repo, plugin, run):
    command = [str(marl_binary), "--plugin", str(plugin), "train", str(repo / "configs/examples/corridor.toml"),
               "--out", str(run)]
    for assignment in SMALL_DQN:
        command += ["--set", assignment]
    completed = subprocess.run(command, capture_output=True, text=True, cwd=repo)
    assert completed.returncode == 0, completed.stderr + completed.stdout


def test_load_policy_of_a_run_trained_with_a_plugin(build_dir, marl_binary, repo, tmp_path):
    plugin = build_dir / "plugins/libmarl_example_corridor.so"
    assert plugin.is_file(), f"{plugin} is missing: build marl first"
    run = tmp_path / "corridor_dqn"
    train_on_plugin(marl_binary, repo, plugin, run)
    record = json.loads((run / "plugins.json").read_text())
    assert [entry["path"] for entry in record["plugins"]] == [os.path.normpath(os.path.abspath(plugin))]
    assert record["plugins"][0]["scenarios"] == ["corridor"]

    marlcpp.load_plugin(plugin)  # this process plays the plugin's scenario
    policy = marlcpp.load_policy(run)  # exports first: `marl export RUN`, no --plugin
    assert (run / "policy.safetensors").is_file()
    env = marlcpp.make_env(config=run / "config.toml")
    obs, _ = env.reset(seed=1000000)
    steps = 0
    while env.agents:
        actions = policy.act(obs)
        assert set(actions) == set(env.possible_agents)
        obs, *_ = env.step(actions)
        steps += 1
    assert steps > 0


def test_load_policy_refuses_a_run_whose_plugin_moved(build_dir, marl_binary, repo, tmp_path):
    plugin = tmp_path / "lib" / "libcorridor.so"
    plugin.parent.mkdir()
    shutil.copyfile(build_dir / "plugins/libmarl_example_corridor.so", plugin)
    run = tmp_path / "corridor_dqn"
    train_on_plugin(marl_binary, repo, plugin, run)
    plugin.rename(tmp_path / "libcorridor_moved.so")
    with pytest.raises(RuntimeError, match=r"the run was trained with the plugin .*libcorridor\.so .*which is missing"):
        marlcpp.load_policy(run)
