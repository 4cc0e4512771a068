"""marlcpp: marl's multi-agent scenarios from Python (docs/python.md).

    import marlcpp
    env = marlcpp.make_env("uavbs", users={"count": 40})     # a PettingZoo ParallelEnv
    obs, infos = env.reset(seed=1)
    vec = marlcpp.VectorEnv("uavbs", num_envs=256)           # K copies stepped in C++
    policy = marlcpp.load_policy("runs/main/proposed")       # a trained run's greedy policy, in NumPy

The scenarios run in C++ (libmarl_core.so, no libtorch); parameters are the keys of the TOML's
[scenario] table, validated the same way.
"""

from . import aggregates
from ._core import Error, IllegalActionError
from .env import ParallelEnv, load_plugin, make_env, scenario_names, scenarios
from .policy import Policy, export_policy, load_policy
from .train import find_marl_binary, train
from .vector import VectorEnv

__all__ = [
    "Error",
    "IllegalActionError",
    "ParallelEnv",
    "Policy",
    "VectorEnv",
    "aggregates",
    "export_policy",
    "find_marl_binary",
    "load_plugin",
    "load_policy",
    "make_env",
    "scenario_names",
    "scenarios",
    "train",
]
__version__ = "0.1.0"
