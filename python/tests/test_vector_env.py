"""VectorEnv: K copies stepped in C++ equal K ParallelEnvs stepped one after the other, for any
thread count, auto-reset, final observations and metrics included."""

from __future__ import annotations

import numpy as np
import pytest

import marlcpp


def random_actions(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A legal action per (copy, agent): the argmax of uniform noise over the legal ones."""
    return np.where(masks.astype(bool), rng.random(masks.shape), -1.0).argmax(axis=-1)


def sequential(name, num_envs, seed, steps, **params):
    envs = [marlcpp.make_env(name, **params) for _ in range(num_envs)]
    observations = [env.reset(seed=seed + k)[0] for k, env in enumerate(envs)]
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        masks = np.stack([[obs[a]["action_mask"] for a in env.possible_agents] for env, obs in zip(envs, observations)])
        actions = random_actions(masks, rng)
        step = {"observation": [], "action_mask": [], "reward": [], "done": [], "final": [], "episode": []}
        for k, env in enumerate(envs):
            obs, rewards, terminated, truncated, infos = env.step(dict(zip(env.possible_agents, actions[k].tolist())))
            done = terminated["agent_0"] or truncated["agent_0"]
            step["reward"].append([rewards[a] for a in env.possible_agents])
            step["done"].append(done)
            if done:
                step["final"].append(np.stack([obs[a]["observation"] for a in env.possible_agents]))
                step["episode"].append(infos["agent_0"]["episode"])
                obs, _ = env.reset()
            step["observation"].append(np.stack([obs[a]["observation"] for a in env.possible_agents]))
            step["action_mask"].append(np.stack([obs[a]["action_mask"] for a in env.possible_agents]))
            observations[k] = obs
        out.append(step)
    return out


def batched(name, num_envs, threads, seed, steps, copy=True, **params):
    vec = marlcpp.VectorEnv(name, num_envs, num_threads=threads, copy=copy, **params)
    obs, _ = vec.reset(seed=seed)
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        obs, rewards, terminated, truncated, infos = vec.step(random_actions(obs["action_mask"], rng))
        done = terminated | truncated
        step = {"observation": list(np.array(obs["observation"])), "action_mask": list(np.array(obs["action_mask"])),
                "reward": np.array(rewards).tolist(), "done": done.tolist(), "final": [], "episode": []}
        for k in np.flatnonzero(done):
            assert infos["_final_observation"][k] and infos["_episode"][k]
            step["final"].append(infos["final_observation"]["observation"][k])
            step["episode"].append({m: v[k] for m, v in infos["episode"].items()})
        out.append(step)
    return out


def assert_same(a, b):
    assert len(a) == len(b)
    ended = 0
    for t, (x, y) in enumerate(zip(a, b)):
        np.testing.assert_array_equal(np.stack(x["observation"]), np.stack(y["observation"]), err_msg=f"step {t}")
        np.testing.assert_array_equal(np.stack(x["action_mask"]), np.stack(y["action_mask"]), err_msg=f"step {t}")
        np.testing.assert_allclose(np.array(x["reward"], np.float32), np.array(y["reward"], np.float32), rtol=0, atol=0)
        assert x["done"] == y["done"], f"step {t}"
        for f, g in zip(x["final"], y["final"]):
            np.testing.assert_array_equal(f, g)
        for e, g in zip(x["episode"], y["episode"]):
            assert e.keys() == g.keys()
            np.testing.assert_array_equal(np.array(list(e.values())), np.array(list(g.values())))
        ended += sum(x["done"])
    assert ended > 0, "the episodes must end (and restart) within the steps compared"


@pytest.mark.parametrize("name,params,steps", [("uavbs", {"users": {"count": 12}}, 70), ("spread", {}, 60),
                                               ("matrix_game", {}, 40)])
def test_vector_env_equals_sequential_parallel_envs_for_any_thread_count(name, params, steps):
    # 40 copies: up to 3 threads (one per 16 copies at least, framework/core/batched_env.h).
    expected = sequential(name, 40, 40, steps, **params)
    for threads in (1, 2, 3, 8):
        assert_same(batched(name, 40, threads, 40, steps, **params), expected)
    assert_same(batched(name, 40, 3, 40, steps, copy=False, **params), expected)
    assert marlcpp.VectorEnv(name, 40, num_threads=3, **params).num_threads == 3


def test_arrays_have_the_documented_shapes_and_views_are_read_only():
    vec = marlcpp.VectorEnv("uavbs", 4, num_threads=2, copy=False, users={"count": 10})
    obs, infos = vec.reset(seed=0)
    spec = vec.scenario_spec
    assert obs["observation"].shape == (4, spec["num_agents"], spec["obs_dim"]) and obs["observation"].dtype == np.float32
    assert obs["action_mask"].shape == (4, spec["num_agents"], spec["num_actions"]) and obs["action_mask"].dtype == np.int8
    assert obs["state"].shape == (4, spec["state_size"])
    assert vec.episode_seeds.tolist() == [0, 1, 2, 3]
    with pytest.raises(ValueError):
        obs["observation"][0, 0, 0] = 1.0
    before = obs["observation"].copy()
    obs2, rewards, terminated, truncated, _ = vec.step(random_actions(obs["action_mask"], np.random.default_rng(0)))
    assert obs2["observation"] is not before and np.shares_memory(obs["observation"], obs2["observation"])
    assert not np.array_equal(before, obs["observation"]), "a view follows the buffers"
    assert rewards.shape == (4, spec["num_agents"]) and terminated.shape == (4,) and truncated.dtype == bool


def test_an_illegal_action_names_its_copy_and_bad_shapes_are_refused():
    vec = marlcpp.VectorEnv("uavbs", 3, num_threads=2)
    obs, _ = vec.reset(seed=5)
    actions = random_actions(obs["action_mask"], np.random.default_rng(0))
    actions[2, 1] = int(np.flatnonzero(obs["action_mask"][2, 1] == 0)[0])
    with pytest.raises(marlcpp.IllegalActionError, match=r"copy 2: uavbs: step 0, agent 1: action \d+ is masked"):
        vec.step(actions)
    with pytest.raises(ValueError, match=r"actions shaped \(num_envs, agents\) = \(3, 4\)"):
        vec.step(actions[:2])
    # Checked in C++ under the scenarios' one rule, before an int32 could wrap 2^40 to 0.
    with pytest.raises(marlcpp.IllegalActionError, match=r"^copy 0: uavbs: step 0, agent 0: action 1099511627776 is outside \[0, 47\)$"):
        vec.step(np.full((3, 4), 2**40, dtype=np.int64))
    with pytest.raises(marlcpp.IllegalActionError, match=r"^copy 0: uavbs: step 0, agent 0: action -1 is outside \[0, 47\)$"):
        vec.step(np.full((3, 4), -1, dtype=np.int8))
    with pytest.raises(OverflowError, match=r"action 18446744073709551615 does not fit a 64-bit integer"):
        vec.step(np.full((3, 4), 2**64 - 1, dtype=np.uint64))
    # Just past int64's end: a float64 comparison would round 2**63 + 1 to 2**63 - 1's neighbour
    # and let it wrap to a negative action.
    with pytest.raises(OverflowError, match=r"action 9223372036854775809 does not fit a 64-bit integer"):
        vec.step(np.full((3, 4), 2**63 + 1, dtype=np.uint64))
    with pytest.raises(TypeError, match=r"actions must be integers"):
        vec.step(actions.astype(np.float64))
    assert vec.episode_steps.tolist() == [0, 0, 0], "no copy was stepped"
    actions[2, 1] = int(np.flatnonzero(obs["action_mask"][2, 1])[0])
    vec.step(actions.astype(np.uint8))  # any integer type
    assert vec.episode_steps.tolist() == [1, 1, 1]
    with pytest.raises(ValueError, match=r"2 seeds for 3 copies"):
        vec.reset(seed=[1, 2])
    with pytest.raises(ValueError, match=r"at least 1 copy"):
        marlcpp.VectorEnv("uavbs", 0)


def test_vector_envs_in_two_python_threads_step_independently():
    # step() releases the GIL: two VectorEnvs stepped from two threads at once give what each
    # gives alone.
    import threading

    expected = batched("spread", 20, 1, 7, 60)
    results = [None, None]

    def work(slot):
        results[slot] = batched("spread", 20, 1, 7, 60)

    threads = [threading.Thread(target=work, args=(slot,)) for slot in (0, 1)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for result in results:
        assert_same(result, expected)
