"""A ParallelEnv episode is `marl rollout`'s: the same config, seed and actions give the same
trace records (positions, requests, served users, energy, rewards, masks), slot by slot."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

import marlcpp


@pytest.mark.parametrize("preset,seed", [("configs/uavbs/proposed_cpu.toml", 3), ("configs/uavbs/walls.toml", 11)])
def test_trajectories_equal_marl_rollout(repo, marl_binary, tmp_path, preset, seed):
    env = marlcpp.make_env(config=repo / preset)
    obs, _ = env.reset(seed=seed)
    records = [env.trace_record()]
    rewards = []
    actions_file = tmp_path / "actions.jsonl"
    rng = np.random.default_rng(seed)
    with actions_file.open("w") as out:
        while env.agents:
            actions = {agent: int(rng.choice(np.flatnonzero(obs[agent]["action_mask"]))) for agent in env.agents}
            out.write(json.dumps([actions[agent] for agent in env.possible_agents]) + "\n")
            obs, reward, _, _, _ = env.step(actions)
            records.append(env.trace_record())
            rewards.append([reward[agent] for agent in env.possible_agents])
    trace = tmp_path / "trace.jsonl"
    subprocess.run([str(marl_binary), "rollout", str(repo / preset), "--actions", str(actions_file), "--seed", str(seed),
                    "--trace", str(trace)], check=True, capture_output=True)
    expected = [json.loads(line) for line in trace.read_text().splitlines()]
    assert len(expected) == len(records) > 1
    for slot, (ours, theirs) in enumerate(zip(records, expected)):
        assert ours == theirs, f"record {slot} differs"
    for slot, row in enumerate(rewards):
        np.testing.assert_allclose(row, expected[slot + 1]["rewards"], rtol=0, atol=1e-6)
