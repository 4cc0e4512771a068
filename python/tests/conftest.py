"""Shared fixtures. The tests that compare with the command line or train need marl's own build:
$MARL_BUILD_DIR (default: build/ at the repository root) with its `marl` binary and the example
plugin. scripts/test_python.sh builds both first."""

from __future__ import annotations

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def build_dir() -> pathlib.Path:
    return pathlib.Path(os.environ.get("MARL_BUILD_DIR", REPO / "build"))


@pytest.fixture(scope="session")
def marl_binary(build_dir) -> pathlib.Path:
    binary = build_dir / "marl"
    assert binary.is_file(), f"{binary} is missing: build marl first (scripts/build.sh), or set MARL_BUILD_DIR"
    os.environ["MARL_BINARY"] = str(binary)
    return binary


@pytest.fixture(scope="session")
def repo() -> pathlib.Path:
    return REPO
