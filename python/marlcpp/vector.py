"""K copies of a scenario stepped in C++ (threads, the GIL released), as NumPy arrays.

    vec = marlcpp.VectorEnv("uavbs", num_envs=256, users={"count": 40})
    obs, infos = vec.reset(seed=0)          # copy k plays the episode of seed 0 + k
    obs, rewards, terminated, truncated, infos = vec.step(actions)   # actions: int (K, agents)

``obs`` is ``{"observation": (K, agents, obs_dim) float32, "action_mask": (K, agents,
num_actions) int8, "state": (K, state_size) float32}``; rewards are (K, agents); terminated and
truncated (K,), since a marl episode ends for all its agents at once. A copy whose episode ends
is reset at once (the same-step auto-reset of Gymnasium's vector environments): the returned
observation is its next episode's first, and ``infos`` holds the ended episode's last
observation (``"final_observation"``) and metrics (``"episode"``), each with a ``"_..."`` mask of
the copies it is valid for. Copy k's episodes are those of a ParallelEnv reset with copy k's
seed and then reset() without one (marl's EpisodeSeedStream), for any number of threads.

With ``copy=False`` the arrays are read-only views of the C++ buffers, without a copy per step,
overwritten in place by the next step: copy what must outlive it.

Python threads may share one VectorEnv: its calls take turns, and each returns what its own
reset or step gave (with ``copy=False``, views that the next call from any thread overwrites).
"""

from __future__ import annotations

import operator
import os
import threading
from typing import Any, Mapping, Sequence

import gymnasium
import numpy as np

from . import _core
from .env import episode_seed


def _as_int64(actions) -> np.ndarray:
    """Integer actions as the int64 array the C++ side takes; it checks them (framework/core's
    check_joint_action: in [0, num_actions) and legal under the mask, a value beyond int32
    included). Types only here: a non-integer array is a TypeError."""
    try:
        array = np.asarray(actions)
    except ValueError:  # NumPy's own word for rows of different lengths
        raise ValueError("step: actions must be an integer array shaped (num_envs, agents); "
                         "its rows have different lengths") from None
    if array.dtype.kind not in "iu":
        raise TypeError(f"step: actions must be integers, got an array of {array.dtype}")
    # int(): NumPy 1.24 compares a uint64 with a Python int in float64, which rounds 2**63 + k down.
    if array.dtype == np.uint64 and array.size and int(array.max()) > np.iinfo(np.int64).max:
        raise OverflowError(f"step: action {array.max()} does not fit a 64-bit integer")
    return np.ascontiguousarray(array, dtype=np.int64)


def _count(what: str, value) -> int:
    """num_envs and num_threads: an integer (not a bool) that fits C++'s int; C++ checks >= 1."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"VectorEnv: {what} must be an integer, got {value!r}")
    try:
        count = operator.index(value)
    except TypeError:
        raise TypeError(f"VectorEnv: {what} must be an integer, got {value!r}") from None
    if count > 2**31 - 1:
        raise ValueError(f"VectorEnv: {what} must be below 2**31 (C++'s int), got {count}")
    return count


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class VectorEnv:
    def __init__(self, name: str | None = None, num_envs: int = 1, *, num_threads: int | None = None,
                 config: str | os.PathLike | None = None, run_seed: int | None = None, copy: bool = True,
                 params: Mapping[str, Any] | None = None, **kwargs: Any):
        """``num_threads`` defaults to the usable cores (at most one per copy); the other arguments
        are make_env's."""
        threads = _usable_cores() if num_threads is None else _count("num_threads", num_threads)
        self._batch = _core.VectorEnvironment(name or "", os.fspath(config) if config else "", dict(params or {}),
                                              kwargs, run_seed, _count("num_envs", num_envs), threads)
        # One call at a time from Python's threads: a step's results are read before another
        # step or reset (whose C++ part runs without the GIL) can overwrite them.
        self._lock = threading.Lock()
        self.scenario_spec = self._batch.spec
        self.num_envs = self._batch.num_envs
        self.num_threads = self._batch.num_threads
        self.copy = copy
        spec = self.scenario_spec
        self.num_agents = spec["num_agents"]
        self.possible_agents = [f"agent_{i}" for i in range(self.num_agents)]
        self.single_observation_space = gymnasium.spaces.Dict({
            "observation": gymnasium.spaces.Box(-np.inf, np.inf, (spec["obs_dim"],), np.float32),
            "action_mask": gymnasium.spaces.Box(0, 1, (spec["num_actions"],), np.int8),
        })
        self.single_action_space = gymnasium.spaces.Discrete(spec["num_actions"])
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, (spec["state_size"],), np.float32)
        self._resets = 0
        # Read-only views of the C++ buffers, made once: their memory never moves.
        b = self._batch
        self._views = {"observation": b.observations, "action_mask": b.masks, "state": b.states}
        self._rewards, self._terminated, self._truncated = b.rewards, b.terminated, b.truncated
        self._final = {"observation": b.final_observations, "action_mask": b.final_masks, "state": b.final_states}

    def reset(self, seed: int | Sequence[int] | None = None, options: dict | None = None):
        """Copy k starts the episode of seed ``seed + k`` (or ``seed[k]`` for a list). Without a
        seed: ``run_seed + k`` at the first reset, fresh derived seeds at later ones. Seeds are
        integers in [0, 2**64), as ParallelEnv.reset takes them; a refused reset changes nothing."""
        if isinstance(seed, np.ndarray) and seed.ndim == 0:
            seed = seed[()]  # its NumPy scalar
        with self._lock:
            if seed is None:
                base = self._batch.run_seed if self._resets == 0 else _core.derive_seed(self._batch.run_seed, self._resets)
                seeds = [base + k for k in range(self.num_envs)]
            elif isinstance(seed, (str, bytes)) or not hasattr(seed, "__iter__"):
                first = episode_seed(seed)
                seeds = [first + k for k in range(self.num_envs)]
            else:
                seeds = [episode_seed(s, f"seed[{k}]") for k, s in enumerate(seed)]
                if len(seeds) != self.num_envs:
                    raise ValueError(f"reset: {len(seeds)} seeds for {self.num_envs} copies")
            if seeds[-1] > 2**64 - 1:
                raise ValueError(f"reset: copy {self.num_envs - 1}'s seed {seeds[-1]} (seed + copy) is beyond 2**64 - 1")
            self._batch.reset(seeds)
            self._resets += 1
            return self._observations(), {}

    def step(self, actions):
        """``actions``: integers shaped (num_envs, agents), legal under each copy's mask (an
        illegal one raises IllegalActionError naming the copy, the agent and the action)."""
        actions = _as_int64(actions)
        with self._lock:
            self._batch.step(actions)
            terminated, truncated = self._out(self._terminated), self._out(self._truncated)
            infos: dict[str, Any] = {}
            ended = self._terminated | self._truncated
            if ended.any():
                infos["final_observation"] = {key: np.array(view) for key, view in self._final.items()}
                infos["_final_observation"] = ended
                infos["episode"] = self._batch.ended_scalars()
                infos["_episode"] = ended
            return self._observations(), self._out(self._rewards), terminated, truncated, infos

    def close(self) -> None:
        pass

    @property
    def episode_seeds(self) -> np.ndarray:
        """The seed of each copy's current episode."""
        with self._lock:
            return np.array(self._batch.episode_seeds)

    def ended_metrics(self, k: int) -> dict:
        """Copy k's ended episode's metrics, series included (valid where infos["_episode"][k])."""
        with self._lock:
            return self._batch.ended_metrics(k)

    @property
    def episode_steps(self) -> np.ndarray:
        with self._lock:
            return np.array(self._batch.episode_steps)

    def trace_record(self, k: int) -> dict | None:
        import json

        with self._lock:
            text = self._batch.trace_record(k)
        return json.loads(text) if text else None

    def _out(self, array: np.ndarray) -> np.ndarray:
        return np.array(array) if self.copy else array

    def _observations(self) -> dict[str, np.ndarray]:
        if not self.copy:
            return dict(self._views)
        return {key: np.array(view) for key, view in self._views.items()}
