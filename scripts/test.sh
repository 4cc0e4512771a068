#!/usr/bin/env bash
# Installs what marl needs, builds it and runs the whole test suite.
set -euo pipefail
# libtorch's OpenMP threads spin while idle unless told otherwise (see framework/nn/threads.h).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
cd "$(dirname "$0")/.."
scripts/install_deps.sh
# Tests and benchmarks are switched on explicitly: scripts/run.sh configures the same build/ without
# them, and CMake would otherwise keep its cached choice.
scripts/build.sh -DMARL_BUILD_TESTS=ON -DMARL_BUILD_BENCHMARKS=ON
# Every test of the labels unit, learning and mpi, one process per test executable rather than
# per test (scripts/run_test_executables.py: ctest's per-test processes each load libtorch).
# It fails unless every registered test passed, none was skipped, and each label reached its
# minimum count (tests/minimum_test_counts.txt). `ctest --test-dir build` runs the same tests
# one by one.
scripts/run_test_executables.py build --jobs "$(nproc)" --timeout 1800
# The Python package (python/, docs/python.md): built with pip into a venv, tested with PettingZoo's
# own API tests and against this build's marl binary.
scripts/test_python.sh build
