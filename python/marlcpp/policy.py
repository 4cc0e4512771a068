"""A trained run's greedy policy in NumPy: no libtorch in the Python process.

    policy = marlcpp.load_policy("runs/main/proposed")   # runs `marl export` if needed
    actions = policy.act(obs)                            # a ParallelEnv's observation dict

`marl export RUN` writes RUN/policy.safetensors: the acting network (the Q-networks of dqn, vdn
and qmix, the actors of iac, ippo, mappo and maddpg; an MLP, or with network.kind = "entity" the
parts of the entity network and where its entities sit in the observation) as weights
[members, in, out], and a probe:
the observations of one greedy episode with the learner's own actions and marl's outputs. Loading
checks the NumPy forward pass against that probe, so a policy that loads acts as marl's does.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
from typing import Mapping

import numpy as np

_DTYPES = {"F32": np.float32, "F64": np.float64, "I32": np.int32, "I64": np.int64, "U8": np.uint8, "I8": np.int8}


def read_safetensors(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """The tensors and the metadata of a safetensors file (the format's whole reader)."""
    data = pathlib.Path(path).read_bytes()
    if len(data) < 8:
        raise ValueError(f"{path}: not a safetensors file (shorter than its 8-byte header length)")
    header_size = int.from_bytes(data[:8], "little")
    if 8 + header_size > len(data):
        raise ValueError(f"{path}: not a safetensors file (header of {header_size} bytes in a file of {len(data)})")
    try:
        header = json.loads(data[8:8 + header_size])
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: unreadable safetensors header: {error}") from None
    metadata = header.pop("__metadata__", {}) or {}
    body = memoryview(data)[8 + header_size:]
    tensors = {}
    for name, entry in header.items():
        if entry["dtype"] not in _DTYPES:
            raise ValueError(f"{path}: tensor {name} has dtype {entry['dtype']}, which this reader does not know")
        begin, end = entry["data_offsets"]
        dtype = np.dtype(_DTYPES[entry["dtype"]]).newbyteorder("<")
        shape = tuple(entry["shape"])
        if end - begin != int(np.prod(shape, dtype=np.int64)) * dtype.itemsize or end > len(body):
            raise ValueError(f"{path}: tensor {name}'s offsets do not match its shape {list(shape)}")
        tensors[name] = np.frombuffer(body[begin:end], dtype=dtype).reshape(shape).astype(dtype.newbyteorder("="))
    return tensors, metadata


def _activation(name: str):
    if name == "relu":
        return lambda x: np.maximum(x, 0.0)
    if name == "tanh":
        return np.tanh
    if name == "elu":
        return lambda x: np.where(x > 0.0, x, np.expm1(np.minimum(x, 0.0)))
    if name == "leaky_relu":
        return lambda x: np.where(x > 0.0, x, 0.01 * x)
    raise ValueError(f"unknown activation '{name}'")


class Policy:
    """The acting network of a trained marl run; greedy acts are masked argmaxes of its outputs."""

    def __init__(self, path: str | os.PathLike, *, verify: bool = True):
        self.path = pathlib.Path(path)
        tensors, meta = read_safetensors(self.path)
        if meta.get("format") != "marl-policy":
            raise ValueError(f"{self.path}: not a marl policy (no 'marl-policy' format in its metadata)")
        version = meta.get("format_version")
        if version not in ("1", "2"):
            raise ValueError(f"{self.path}: marl policy format {version}; this package reads 1 and 2")
        self.metadata = dict(meta)
        self.algorithm = meta.get("algorithm", "")
        self.scenario = meta.get("scenario", "")
        self.role = meta["role"]  # "q_network" or "actor"
        self.kind = meta.get("kind", "mlp")  # format 1 holds only MLPs
        self.members = int(meta["members"])
        self.agent_id_input = meta["agent_id_input"] == "true"
        self.activation = meta["activation"]
        self.num_agents = int(meta["num_agents"])
        self.obs_dim = int(meta["obs_dim"])
        self.possible_agents = [f"agent_{i}" for i in range(self.num_agents)]
        self._activate = _activation(self.activation)
        if self.kind == "mlp":
            self.widths = json.loads(meta["widths"])
            part_widths = {"layers": self.widths}
        elif self.kind == "entity":
            self.widths = None
            part_widths = json.loads(meta["parts"])
            self.entity = json.loads(meta["entity"])
        else:
            raise ValueError(f"{self.path}: network kind '{self.kind}'; this package reads mlp and entity")
        # Every part: its layers' weights [members, in, out] and biases [members, out].
        self.parts = {}
        for name, widths in part_widths.items():
            try:
                self.parts[name] = [(tensors[f"{name}.{l}.weight"], tensors[f"{name}.{l}.bias"])
                                    for l in range(len(widths) - 1)]
            except KeyError as missing:
                raise ValueError(f"{self.path}: tensor {missing} of part {name} is missing") from None
        if self.kind == "mlp":
            self.weights = [weight for weight, _ in self.parts["layers"]]
            self.biases = [bias for _, bias in self.parts["layers"]]
            self.num_actions = self.widths[-1]
        else:
            fixed = part_widths["fixed_head"][-1] if "fixed_head" in part_widths else 0
            self.num_actions = fixed + (self.entity["max_count"] if self.entity["first_action"] >= 0 else 0)
        self.probe = {key[len("probe."):]: value for key, value in tensors.items() if key.startswith("probe.")}
        if verify:
            self.verify()

    def _layers(self, name: str, x: np.ndarray) -> np.ndarray:
        """Part `name` on x [agents, rows, in]: member m (or the one shared member) takes agent m's
        rows; the activation between layers, none after the last."""
        layers = self.parts[name]
        for index, (weight, bias) in enumerate(layers):
            x = np.matmul(x, weight) + bias[:, None, :]
            if index + 1 < len(layers):
                x = self._activate(x)
        return x

    def forward(self, observations: np.ndarray) -> np.ndarray:
        """Outputs (..., agents, num_actions) of observations (..., agents, obs_dim): Q-values or
        policy logits, per self.role."""
        x = np.asarray(observations, dtype=np.float32)
        if x.shape[-2:] != (self.num_agents, self.obs_dim):
            raise ValueError(f"forward: observations end in shape {x.shape[-2:]}, the policy takes "
                             f"({self.num_agents}, {self.obs_dim})")
        leading = x.shape[:-2]
        x = np.moveaxis(x, -2, 0).reshape(self.num_agents, -1, self.obs_dim)  # agents first
        if self.kind == "entity":
            out = self._entity_forward(x)
        else:
            if self.agent_id_input:
                ids = np.broadcast_to(np.eye(self.num_agents, dtype=np.float32)[:, None, :],
                                      (self.num_agents, x.shape[1], self.num_agents))
                x = np.concatenate([x, ids], axis=-1)
            out = self._layers("layers", x)
        out = out.reshape((self.num_agents,) + leading + (self.num_actions,))
        return np.moveaxis(out, 0, -2)

    def _entity_forward(self, x: np.ndarray) -> np.ndarray:
        """The entity network (framework/nn/entity_network.h) on x [agents, rows, obs_dim], in
        double precision: [agents, rows, num_actions]."""
        layout, act = self.entity, self._activate
        x = x.astype(np.float64)
        agents, rows = x.shape[:2]
        own = x[..., layout["own_indices"]]
        if self.agent_id_input:
            own = np.concatenate([own, np.broadcast_to(np.eye(agents)[:, None, :], (agents, rows, agents))], axis=-1)
        if own.shape[-1] == 0:
            own = np.zeros((agents, rows, 1))  # nothing of its own: one zero input
        own_encoding = act(self._layers("own_encoder", own))
        slots, features, width = layout["max_count"], layout["feature_count"], layout["embed_dim"]
        entities = x[..., layout["entity_indices"]].reshape(agents, rows, slots, features)
        if layout["presence_feature"] >= 0:
            present = entities[..., layout["presence_feature"]] != 0
        else:
            present = (entities != 0).any(axis=-1)
        h = act(self._layers("entity_encoder", entities.reshape(agents, rows * slots, features)))
        h = h.reshape(agents, rows, slots, width)
        any_present = present.any(axis=-1)  # [agents, rows]
        for layer in range(layout["attention_layers"]):
            qkv = self._layers(f"attention{layer}_qkv", h.reshape(agents, rows * slots, width))
            q, k, v = np.split(qkv.reshape(agents, rows, slots, 3 * width), 3, axis=-1)
            scores = np.matmul(q, np.swapaxes(k, -1, -2)) / np.sqrt(width)  # [agents, rows, slots, slots]
            # Absent keys are left out; a row with none present mixes nothing.
            scores = np.where((~present & any_present[..., None])[:, :, None, :], -np.inf, scores)
            scores = np.exp(scores - scores.max(axis=-1, keepdims=True))
            weights = scores / scores.sum(axis=-1, keepdims=True) * any_present[..., None, None]
            mixed = np.matmul(weights, v)
            h = h + act(self._layers(f"attention{layer}_out", mixed.reshape(agents, rows * slots, width))).reshape(h.shape)
        weight = present[..., None].astype(np.float64)
        count = weight.sum(axis=2)
        summary = [own_encoding]
        if layout["pooling"] != "max":
            summary.append((h * weight).sum(axis=2) / np.maximum(count, 1.0))
        if layout["pooling"] != "mean":
            largest = np.where(present[..., None], h, -np.inf).max(axis=2)
            summary.append(np.where(count > 0, largest, 0.0))
        summary = np.concatenate(summary, axis=-1)  # [agents, rows, C]
        fixed = self._layers("fixed_head", summary) if "fixed_head" in self.parts else np.zeros((agents, rows, 0))
        first = layout["first_action"]
        if first < 0:
            return fixed
        # Q_i = MLP_value([summary, h_i]).
        pairs = np.concatenate([np.broadcast_to(summary[:, :, None, :], (agents, rows, slots, summary.shape[-1])), h], -1)
        value = self._layers("value_input", pairs.reshape(agents, rows * slots, -1))
        if "value_rest" in self.parts:
            value = self._layers("value_rest", act(value))
        value = value.reshape(agents, rows, slots)
        return np.concatenate([fixed[..., :first], value, fixed[..., first:]], axis=-1)

    def greedy_actions(self, observations: np.ndarray, masks: np.ndarray) -> np.ndarray:
        """The legal argmax per agent, int64 (..., agents); the first of equal outputs."""
        outputs = self.forward(observations)
        masks = np.asarray(masks).astype(bool)
        if masks.shape != outputs.shape:
            raise ValueError(f"greedy_actions: masks of shape {masks.shape} for outputs of {outputs.shape}")
        if not masks.any(axis=-1).all():
            raise ValueError("greedy_actions: an agent has no legal action")
        return np.where(masks, outputs, -np.inf).argmax(axis=-1)

    def act(self, observations):
        """Greedy actions for a ParallelEnv's observations ({agent: {"observation", "action_mask"}})
        as {agent: int}, or for a VectorEnv's ({"observation", "action_mask"} arrays) as an array."""
        if isinstance(observations, Mapping) and "observation" in observations:
            return self.greedy_actions(observations["observation"], observations["action_mask"])
        agents = self.possible_agents
        obs = np.stack([observations[agent]["observation"] for agent in agents])
        masks = np.stack([observations[agent]["action_mask"] for agent in agents])
        return {agent: int(action) for agent, action in zip(agents, self.greedy_actions(obs, masks))}

    __call__ = act

    def verify(self, tolerance: float = 1e-4) -> None:
        """Checks this forward pass against marl's outputs and the learner's actions on the probe
        (ValueError naming the step and agent where they part)."""
        observations, masks = self.probe["observations"], self.probe["masks"]
        if len(observations) == 0:
            return
        outputs = self.forward(observations)
        expected = self.probe["outputs"]
        scale = 1.0 + np.abs(expected)
        worst = np.unravel_index(np.argmax(np.abs(outputs - expected) / scale), outputs.shape)
        if np.abs(outputs[worst] - expected[worst]) > tolerance * scale[worst]:
            raise ValueError(f"{self.path}: the NumPy forward pass gives {outputs[worst]} where marl gave "
                             f"{expected[worst]} (probe step {worst[0]}, agent {worst[1]}, output {worst[2]})")
        legal = np.where(masks.astype(bool), outputs, -np.inf)
        chosen = np.take_along_axis(legal, self.probe["actions"][..., None].astype(np.int64), -1)[..., 0]
        best = legal.max(axis=-1)
        bad = np.argwhere(chosen < best - tolerance * (1.0 + np.abs(best)))
        if len(bad):
            step, agent = bad[0]
            raise ValueError(f"{self.path}: at probe step {step} agent {agent} the learner took action "
                             f"{self.probe['actions'][step, agent]}, the NumPy policy would take "
                             f"{int(legal[step, agent].argmax())}")

    def __repr__(self) -> str:
        shape = f"widths {self.widths}" if self.kind == "mlp" else (
            f"entity network over {self.entity['max_count']} slots, parts "
            + ", ".join(f"{name} {len(layers)} layer(s)" for name, layers in self.parts.items()))
        return f"Policy({self.algorithm} on {self.scenario}: {self.role}, {self.members} member(s), {shape}, {self.activation})"


def export_policy(run_dir: str | os.PathLike, out: str | os.PathLike | None = None, *,
                  marl_binary: str | os.PathLike | None = None) -> pathlib.Path:
    """Runs `marl export RUN [--out OUT]` and returns the file it wrote."""
    from .train import find_marl_binary

    command = [str(find_marl_binary(marl_binary)), "export", os.fspath(run_dir)]
    if out is not None:
        command += ["--out", os.fspath(out)]
    completed = subprocess.run(command, capture_output=True, text=True)
    if completed.returncode != 0:
        raise RuntimeError(f"marl export {run_dir} failed (exit {completed.returncode}): "
                           f"{completed.stderr.strip() or completed.stdout.strip()}")
    return pathlib.Path(out) if out is not None else pathlib.Path(run_dir) / "policy.safetensors"


def load_policy(run: str | os.PathLike, *, marl_binary: str | os.PathLike | None = None,
                verify: bool = True) -> Policy:
    """The greedy policy of a run folder (its final checkpoint) or of a policy file.

    A run folder without policy.safetensors is exported first with the `marl` binary
    (find_marl_binary: ``marl_binary``, $MARL_BINARY, or `marl` on PATH).
    """
    path = pathlib.Path(run)
    if path.is_dir():
        file = path / "policy.safetensors"
        checkpoints = sorted((path / "checkpoints").glob("*")) if (path / "checkpoints").is_dir() else []
        stale = file.exists() and checkpoints and max(c.stat().st_mtime for c in checkpoints) > file.stat().st_mtime
        if not file.exists() or stale:
            export_policy(path, marl_binary=marl_binary)
        path = file
    elif not path.exists():
        raise FileNotFoundError(f"{path}: no such run folder or policy file")
    return Policy(path, verify=verify)
