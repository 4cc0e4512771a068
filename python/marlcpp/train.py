"""Training runs the `marl` trainer: the same binary, configs and run folders as the command line.

    run = marlcpp.train("configs/uavbs/proposed_cpu.toml", {"trainer.episodes": 100}, out="runs/py")
    policy = marlcpp.load_policy(run)

The package itself holds no learner (it links the torch-free libmarl_core.so alone), so training
needs a `marl` binary: build it with scripts/build.sh (build/marl) and pass ``marl_binary=``, set
$MARL_BINARY, or put it on PATH.
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import shutil
import subprocess
from typing import Any, Mapping, Sequence


def find_marl_binary(explicit: str | os.PathLike | None = None) -> pathlib.Path:
    """``explicit``, else $MARL_BINARY, else `marl` on PATH (FileNotFoundError saying how to get one)."""
    for candidate, origin in ((explicit, "marl_binary"), (os.environ.get("MARL_BINARY"), "$MARL_BINARY")):
        if candidate:
            path = pathlib.Path(candidate)
            if not (path.is_file() and os.access(path, os.X_OK)):
                raise FileNotFoundError(f"{origin} = {path}: not an executable file")
            return path
    found = shutil.which("marl")
    if found:
        return pathlib.Path(found)
    raise FileNotFoundError("no marl binary: build it with scripts/build.sh (it writes build/marl), then pass "
                            "marl_binary=, set MARL_BINARY or put it on PATH")


def toml_value(value: Any) -> str:
    """A Python value as the TOML text of a --set override."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(item) for item in value) + "]"
    raise TypeError(f"{value!r} ({type(value).__name__}) cannot be written as a --set value")


def train(config: str | os.PathLike, overrides: Mapping[str, Any] | None = None, *,
          out: str | os.PathLike | None = None, resume: bool = False, seeds: str | Sequence[int] | None = None,
          marl_binary: str | os.PathLike | None = None, quiet: bool = True) -> pathlib.Path:
    """Runs ``marl train CONFIG --set KEY=VALUE ... [--out OUT] [--resume] [--seeds S]`` and returns
    the run folder (for ``seeds``, the folder holding seed_<S>/). ``overrides`` are dotted keys of
    the config ({"trainer.episodes": 100, "algo.name": "vdn"}). A failed run raises RuntimeError
    with marl's message; ``quiet=False`` lets its progress through."""
    command = [str(find_marl_binary(marl_binary)), "train", os.fspath(config)]
    for key, value in (overrides or {}).items():
        command += ["--set", f"{key}={toml_value(value)}"]
    if out is not None:
        command += ["--out", os.fspath(out)]
    if resume:
        command.append("--resume")
    if seeds is not None:
        command += ["--seeds", seeds if isinstance(seeds, str) else ",".join(str(int(s)) for s in seeds)]
    completed = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE if quiet else None, text=True)
    if not quiet:
        print(completed.stdout, end="")
    if completed.returncode != 0:
        message = (completed.stderr or "").strip() or completed.stdout.strip()
        raise RuntimeError(f"marl train {config} failed (exit {completed.returncode}): {message}")
    if out is not None:
        return pathlib.Path(out)
    folders = re.findall(r"^(?:run folder|seed \d+): (.+?) \(", completed.stdout, flags=re.MULTILINE)
    if len(folders) == 1:
        return pathlib.Path(folders[0])
    if folders:
        return pathlib.Path(os.path.commonpath(folders))
    raise RuntimeError(f"marl train {config}: could not find the run folder in its output:\n{completed.stdout}")
