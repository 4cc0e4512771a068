"""Every registered marl scenario as a PettingZoo ParallelEnv.

Observations follow PettingZoo's masked examples: each agent observes
``{"observation": float32[obs_dim], "action_mask": int8[num_actions]}``. ``state()`` is the
scenario's global state, or its agents' observations side by side when it declares none (what
marl's centralised learners read). Episodes end for every agent at once; the step that ends one
carries the episode's metrics in each agent's ``infos["episode"]`` (scalars) and
``infos["episode_series"]`` (per-step series).
"""

from __future__ import annotations

import json
import operator
import os
from typing import Any, Mapping

import gymnasium
import numpy as np
from pettingzoo.utils.env import ParallelEnv as PettingZooParallelEnv

from . import _core


_INT64 = np.iinfo(np.int64)
_UINT64_MAX = 2**64 - 1


def _is_bool(value) -> bool:
    """True and False (Python's, NumPy's, a 0-d bool array): integers to operator.index, but
    never meant as a seed or an action index."""
    return isinstance(value, (bool, np.bool_)) or getattr(value, "dtype", None) == np.bool_


def episode_seed(seed, what: str = "seed") -> int:
    """A reset seed as the uint64 C++ takes: an integer (Python's, NumPy's, a 0-d array; not a
    bool) in [0, 2**64). Anything else is refused naming it, before C++ sees it."""
    try:
        if _is_bool(seed):
            raise TypeError
        value = operator.index(seed)
    except TypeError:
        raise TypeError(f"reset: {what} must be an integer in [0, 2**64), got {seed!r}") from None
    if not 0 <= value <= _UINT64_MAX:
        raise ValueError(f"reset: {what} must be an integer in [0, 2**64), got {value}")
    return value


def scenarios() -> list[dict]:
    """Every registered scenario: name, description, origin and its declared parameters."""
    return _core.scenarios()


def scenario_names() -> list[str]:
    return [entry["name"] for entry in _core.scenarios()]


def load_plugin(path: str | os.PathLike) -> list[str]:
    """Loads a marl plugin (a shared library linked to libmarl_core.so, docs/extending.md) and
    returns the names of the scenarios it registered."""
    return _core.load_plugin(os.fspath(path))


class MaskedDiscrete(gymnasium.spaces.Discrete):
    """Discrete(n) whose ``sample()`` without a mask draws among the actions legal now.

    ``contains`` is Discrete's (every index in [0, n)); the environment refuses masked actions.
    With an explicit mask (or probabilities) it is Discrete's own sample.
    """

    def __init__(self, n: int, current_mask, seed: int | None = None):
        super().__init__(n, seed=seed)
        self._current_mask = current_mask

    def sample(self, mask=None, **kwargs):  # noqa: D102 (Discrete's signature: mask, probability)
        if mask is None and not any(value is not None for value in kwargs.values()):
            mask = self._current_mask()
        return super().sample(mask=mask, **kwargs)


class ParallelEnv(PettingZooParallelEnv):
    """One marl scenario as a PettingZoo ParallelEnv; build it with :func:`make_env`."""

    metadata = {"render_modes": [], "name": "marlcpp", "is_parallelizable": True}

    def __init__(self, name: str | None = None, *, config: str | os.PathLike | None = None,
                 run_seed: int | None = None, params: Mapping[str, Any] | None = None, **kwargs: Any):
        self._env = _core.Environment(name or "", os.fspath(config) if config else "", dict(params or {}), kwargs,
                                      run_seed)
        spec = self._env.spec
        self.scenario_spec = spec
        self.metadata = dict(self.metadata, name=spec["name"])
        self.render_mode = None
        self.possible_agents = [f"agent_{i}" for i in range(spec["num_agents"])]
        self.agents: list[str] = []
        self._reset_before = False
        self._agent_index = {agent: i for i, agent in enumerate(self.possible_agents)}
        observation = gymnasium.spaces.Box(-np.inf, np.inf, (spec["obs_dim"],), np.float32)
        mask = gymnasium.spaces.Box(0, 1, (spec["num_actions"],), np.int8)
        self._observation_spaces = {
            agent: gymnasium.spaces.Dict({"observation": observation, "action_mask": mask})
            for agent in self.possible_agents
        }
        self._action_spaces = {
            agent: MaskedDiscrete(spec["num_actions"], lambda i=i: self._legal_now(i))
            for i, agent in enumerate(self.possible_agents)
        }
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, (spec["state_size"],), np.float32)

    # ---- PettingZoo's API ----------------------------------------------------------------------

    def observation_space(self, agent: str) -> gymnasium.spaces.Dict:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> MaskedDiscrete:
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Starts an episode: with ``seed``, the episode of that seed; without, the next episode
        of the stream the latest seed started (marl's EpisodeSeedStream; the run seed before any).
        ``options`` are accepted for the API's sake; no scenario reads any."""
        if seed is not None:
            seed = episode_seed(seed)
        self._env.reset(seed)
        self._reset_before = True
        self.agents = list(self.possible_agents)
        return self._observations(), {agent: {} for agent in self.agents}

    def step(self, actions: Mapping[str, int]):
        if not self.agents:
            raise _core.Error(f"{self.scenario_spec['name']}: " + ("the episode has ended; call reset()" if self._reset_before
                                                                   else "call reset() before step()"))
        missing = [agent for agent in self.agents if agent not in actions]
        unknown = [agent for agent in actions if agent not in self._agent_index]
        if missing or unknown:
            raise ValueError(f"step: every agent acts at once; missing {missing}, unknown {unknown}")
        # Types only: the C++ side checks every action under the scenarios' rule (framework/core's
        # check_joint_action), an int64 beyond int32 included.
        joint = np.empty(len(self.possible_agents), np.int64)
        for agent, action in actions.items():
            try:
                if _is_bool(action):  # an int to Python, but no action index
                    raise TypeError
                value = operator.index(action)
            except TypeError:
                raise TypeError(f"step: {agent}'s action must be an integer, got {action!r}") from None
            if not _INT64.min <= value <= _INT64.max:
                raise OverflowError(f"step: {agent}'s action {value} does not fit a 64-bit integer")
            joint[self._agent_index[agent]] = value
        self._env.step(joint)
        rewards = self._env.rewards
        terminated, truncated = self._env.terminated, self._env.truncated
        agents = self.agents
        infos: dict[str, dict] = {agent: {} for agent in agents}
        if terminated or truncated:
            metrics = self._env.metrics()
            for agent in agents:
                infos[agent] = {"episode": dict(metrics["scalars"]), "episode_series": dict(metrics["series"])}
        observations = self._observations()
        result = (
            observations,
            {agent: float(rewards[i]) for i, agent in enumerate(agents)},
            {agent: terminated for agent in agents},
            {agent: truncated for agent in agents},
            infos,
        )
        if terminated or truncated:
            self.agents = []
        return result

    def state(self) -> np.ndarray:
        return np.array(self._env.state)

    def render(self) -> None:
        """marl's scenarios do not render; ``trace_record()`` gives the state as data, and
        scripts/plot.py draws a run's evaluation trace."""
        return None

    def close(self) -> None:
        pass

    # ---- Beyond PettingZoo ---------------------------------------------------------------------

    @property
    def scenario_params(self) -> dict:
        """Every parameter of the scenario, defaults filled in (the run's resolved [scenario])."""
        return self._env.params

    @property
    def run_seed(self) -> int:
        return self._env.run_seed

    @property
    def episode_seed(self) -> int:
        """The seed of the current episode (pass it to reset() to play it again)."""
        return self._env.episode_seed

    def metrics(self) -> dict:
        """The current episode's metrics so far: {"scalars": {...}, "series": {...}}."""
        return self._env.metrics()

    def trace_record(self) -> dict | None:
        """The scenario's trace record of the latest reset or step (uavbs: scenarios/uavbs/MODEL.md
        section 10, as `marl rollout` writes it), or None for scenarios without one."""
        text = self._env.trace_record()
        return json.loads(text) if text else None

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        observations, masks = self._env.observations, self._env.masks
        return {
            agent: {"observation": observations[i].copy(), "action_mask": masks[i].copy()}
            for i, agent in enumerate(self.possible_agents)
        }

    def _legal_now(self, index: int) -> np.ndarray | None:
        return np.array(self._env.masks[index]) if self.agents else None


def make_env(name: str | None = None, *, config: str | os.PathLike | None = None, run_seed: int | None = None,
             params: Mapping[str, Any] | None = None, **kwargs: Any) -> ParallelEnv:
    """A registered scenario as a PettingZoo ParallelEnv.

    Parameters are the keys of the TOML's [scenario] table, as nested keywords
    (``users={"count": 40}``) or dotted keys (``params={"users.count": 40}``, as TOML reads a
    dotted key); they reach C++ as they are and become the config tree the TOML would. ``config``
    takes the [scenario] table and the [run] seed of a run config such as a preset (parsed once,
    ``extends`` resolved, as ``marl train`` reads it), which the keywords override. ``run_seed`` is
    the [run] seed, validated as ``marl train`` validates it: scenarios with a fixed layout draw it
    from this seed. A bad key or value raises :class:`marlcpp.Error` (a ValueError) with marl's
    message, naming the file and line, or the keyword.
    """
    return ParallelEnv(name, config=config, run_seed=run_seed, params=params, **kwargs)
