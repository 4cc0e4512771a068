"""Trained runs in Python: `marl train` through marlcpp.train, `marl export`, and load_policy's
NumPy forward pass acting as marl's learner does (the same greedy returns as `marl eval`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import marlcpp
from marlcpp.policy import read_safetensors

SMALL = {"trainer.episodes": 8, "trainer.eval_every": 0, "trainer.eval_episodes": 2, "trainer.progress": "none",
         "trainer.checkpoint_every": 0}


def greedy_return(policy, env, seed):
    obs, _ = env.reset(seed=seed)
    total = 0.0
    while env.agents:
        obs, rewards, _, _, _ = env.step(policy.act(obs))
        total += sum(rewards.values()) / len(rewards)
    return total


@pytest.mark.parametrize("preset,overrides", [
    ("configs/uavbs/proposed_cpu.toml", {"algo.network.hidden": [32]}),
    ("configs/uavbs/proposed_cpu.toml", {"algo.network.hidden": [32], "algo.network.share_parameters": True,
                                         "algo.network.activation": "tanh"}),
    ("configs/uavbs/qmix_cpu.toml", {"algo.network.hidden": [32]}),
    ("configs/uavbs/mappo_cpu.toml", {"algo.network.share_parameters": True}),
    ("configs/uavbs/maiac_cpu.toml", {"algo.actor.hidden": [32], "algo.critic.hidden": [32]}),
    # Entity networks: per-episode layouts of 20 to 40 users in 40 slots, so the probe meets padding.
    ("configs/uavbs/general_cpu.toml", {"algo.network.hidden": [16], "algo.network.entity.embed_dim": 8,
                                        "algo.network.entity.attention_layers": 1}),
    ("configs/uavbs/general_cpu.toml", {"algo.network.hidden": [16], "algo.network.entity.embed_dim": 8,
                                        "algo.network.share_parameters": True, "algo.network.entity.pooling": "max"}),
    ("configs/uavbs/mappo_cpu.toml", {"algo.network.kind": "entity", "algo.network.entity.embed_dim": 8,
                                      "scenario.observation.user_position": True}),
])
def test_a_loaded_policy_acts_as_the_trained_learner(repo, marl_binary, tmp_path, preset, overrides):
    run = marlcpp.train(repo / preset, {**SMALL, **overrides}, out=tmp_path / "run")
    assert run == tmp_path / "run" and (run / "summary.json").is_file()
    policy = marlcpp.load_policy(run)  # exports first: the run has no policy.safetensors yet
    assert (run / "policy.safetensors").is_file()
    assert policy.scenario == "uavbs" and policy.agent_id_input == bool(overrides.get("algo.network.share_parameters"))
    assert policy.kind == ("entity" if "general" in preset or "algo.network.kind" in overrides else "mlp")
    # marl eval's greedy episodes (seeds eval_seed, eval_seed + 1) against the same in Python.
    import subprocess

    subprocess.run([str(marl_binary), "eval", str(run), "--episodes", "2"], check=True, capture_output=True)
    expected = json.loads((run / "evaluation.json").read_text())["metrics"]["return"]["mean"]
    config = run / "config.toml"
    env = marlcpp.make_env(config=config)
    eval_seed = 1000000
    returns = [greedy_return(policy, env, eval_seed + i) for i in range(2)]
    assert np.mean(returns) == pytest.approx(expected, abs=1e-4)


def test_the_probe_catches_weights_that_are_not_the_learners(repo, marl_binary, tmp_path):
    run = marlcpp.train(repo / "configs/uavbs/proposed_cpu.toml", {**SMALL, "algo.network.hidden": [16]}, out=tmp_path / "run")
    path = marlcpp.export_policy(run, tmp_path / "policy.safetensors")
    tensors, meta = read_safetensors(path)
    assert meta["algorithm"] == "dqn" and meta["scenario"] == "uavbs"
    assert tensors["layers.0.weight"].shape == (3 if False else int(meta["members"]), int(meta["obs_dim"]), 16)
    policy = marlcpp.Policy(path)
    obs = tensors["probe.observations"]
    np.testing.assert_allclose(policy.forward(obs), tensors["probe.outputs"], rtol=1e-4, atol=1e-4)
    # A corrupted weight: the NumPy outputs part from marl's, and loading says where.
    data = bytearray(path.read_bytes())
    header_size = int.from_bytes(data[:8], "little")
    header = json.loads(data[8:8 + header_size])
    begin = 8 + header_size + header["layers.1.bias"]["data_offsets"][0]
    data[begin:begin + 4] = np.float32(1e3).tobytes()
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"the NumPy forward pass gives .* where marl gave"):
        marlcpp.Policy(bad)
    with pytest.raises(ValueError, match=r"not a safetensors file"):
        (tmp_path / "short").write_bytes(b"abc")
        marlcpp.Policy(tmp_path / "short")


def test_a_baseline_has_no_network_to_export(repo, marl_binary, tmp_path):
    run = marlcpp.train(repo / "configs/uavbs/random.toml", {**SMALL, "trainer.episodes": 1}, out=tmp_path / "run")
    with pytest.raises(RuntimeError, match=r"'random' acts without a network"):
        marlcpp.load_policy(run)


def test_train_reports_marls_error_and_finds_seed_folders(repo, marl_binary, tmp_path):
    with pytest.raises(RuntimeError, match=r"trainer\.episods"):
        marlcpp.train(repo / "configs/matrix_game/climbing.toml", {"trainer.episods": 3}, out=tmp_path / "bad")
    root = marlcpp.train(repo / "configs/matrix_game/climbing.toml", {"trainer.episodes": 3, "trainer.progress": "none"},
                         out=tmp_path / "population", seeds=[1, 2])
    assert root == tmp_path / "population"
    assert (root / "seed_1" / "summary.json").is_file() and (root / "seed_2" / "summary.json").is_file()
