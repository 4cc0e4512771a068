"""Environment steps per second from Python: VectorEnv at K copies against K ParallelEnvs.

    .venv-python/bin/python python/benchmarks/vector_env_throughput.py --out docs/results/performance/python_vector_env.json

uavbs with N = 40 users (the paper's largest), random legal actions drawn with NumPy from the
masks. Two clocks per configuration: the time inside step() alone ("step"), and the whole loop
with the action draws ("loop"), which is what a Python learner's collection pays. A joint step of
all agents of one copy counts as one environment step. Median of `--repeats` timed runs of
`--steps` vector steps each, after a warm-up; the C++ reference is bench_uavbs_env's BM_Step/40,
run in the same invocation when --cpp-bench names it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import time

import numpy as np

import marlcpp

PARAMS = {"users": {"count": 40}}


def legal_actions(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return np.where(masks == 1, rng.random(masks.shape, dtype=np.float32), -1.0).argmax(axis=-1)


def time_vector(num_envs: int, threads: int, steps: int, copy: bool) -> tuple[float, float]:
    vec = marlcpp.VectorEnv("uavbs", num_envs, num_threads=threads, copy=copy, **PARAMS)
    rng = np.random.default_rng(0)
    obs, _ = vec.reset(seed=0)
    for _ in range(20):
        obs, *_ = vec.step(legal_actions(obs["action_mask"], rng))
    step_time = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        actions = legal_actions(obs["action_mask"], rng)
        t = time.perf_counter()
        obs, *_ = vec.step(actions)
        step_time += time.perf_counter() - t
    loop_time = time.perf_counter() - start
    return num_envs * steps / step_time, num_envs * steps / loop_time


def time_parallel_envs(num_envs: int, steps: int) -> tuple[float, float]:
    envs = [marlcpp.make_env("uavbs", **PARAMS) for _ in range(num_envs)]
    rng = np.random.default_rng(0)
    observations = [env.reset(seed=k)[0] for k, env in enumerate(envs)]
    step_time = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        for k, env in enumerate(envs):
            obs = observations[k]
            masks = np.stack([obs[a]["action_mask"] for a in env.possible_agents])
            actions = dict(zip(env.possible_agents, legal_actions(masks, rng).tolist()))
            t = time.perf_counter()
            obs, _, terminated, truncated, _ = env.step(actions)
            if not env.agents:
                obs, _ = env.reset()
            step_time += time.perf_counter() - t
            observations[k] = obs
    loop_time = time.perf_counter() - start
    return num_envs * steps / step_time, num_envs * steps / loop_time


def median_of(repeats: int, run) -> dict:
    results = [run() for _ in range(repeats)]
    return {"steps_per_s_step": statistics.median(r[0] for r in results),
            "steps_per_s_loop": statistics.median(r[1] for r in results)}


def cpp_reference(binary: str | None) -> dict | None:
    if not binary:
        return None
    out = subprocess.run([binary, "--benchmark_filter=BM_Step/40/", "--benchmark_format=json",
                          "--benchmark_repetitions=3", "--benchmark_report_aggregates_only=true"],
                         check=True, capture_output=True, text=True).stdout
    for entry in json.loads(out)["benchmarks"]:
        if entry.get("aggregate_name") == "median":
            ns = entry["real_time"] * {"ns": 1, "us": 1e3, "ms": 1e6}[entry["time_unit"]]
            return {"benchmark": "bench_uavbs_env BM_Step/40 (median of 3)", "ns_per_step": ns, "steps_per_s": 1e9 / ns}
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-steps", type=int, default=40000, help="environment steps per timed run (K x vector steps)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cpp-bench", help="path of bench_uavbs_env, for the C++ reference")
    parser.add_argument("--out", help="JSON file to write (atomically)")
    arguments = parser.parse_args()
    cores = len(os.sched_getaffinity(0))
    reference = cpp_reference(arguments.cpp_bench)
    rows = []
    for num_envs in (1, 16, 256):
        steps = max(50, arguments.env_steps // num_envs)
        for threads in sorted({1, cores}):
            for copy in (True, False):
                row = {"api": "VectorEnv", "num_envs": num_envs, "threads": threads, "copy": copy, "vector_steps": steps}
                row.update(median_of(arguments.repeats, lambda: time_vector(num_envs, threads, steps, copy)))
                rows.append(row)
                print(json.dumps(row))
        row = {"api": "ParallelEnv x K", "num_envs": num_envs, "threads": 1, "copy": True, "vector_steps": steps}
        row.update(median_of(arguments.repeats, lambda: time_parallel_envs(num_envs, steps)))
        rows.append(row)
        print(json.dumps(row))
    result = {
        "what": "uavbs (users.count = 40) environment steps per second from Python; a step is one joint action of one copy",
        "command": "python/benchmarks/vector_env_throughput.py " + " ".join(
            f"--{k.replace('_', '-')} {v}" for k, v in vars(arguments).items() if v is not None and k != "out"),
        "machine": {"cores": cores, "python": platform.python_version(), "numpy": np.__version__,
                    "processor": platform.processor() or platform.machine()},
        "cpp_reference": reference,
        "rows": rows,
    }
    if arguments.out:
        tmp = f"{arguments.out}.tmp.{os.getpid()}"
        with open(tmp, "w") as handle:
            json.dump(result, handle, indent=2)
            handle.write("\n")
        os.replace(tmp, arguments.out)
    print(json.dumps(result["cpp_reference"]))


if __name__ == "__main__":
    main()
