#!/usr/bin/env bash
# Installs what marl needs, builds it and runs the whole test suite with ctest.
set -euo pipefail
# libtorch's OpenMP threads spin while idle unless told otherwise (see framework/nn/threads.h).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
# --no-tests=error: a build that registered no tests fails instead of passing empty; the check
# then requires every registered test to have passed (none skipped) and each label's minimum
# count (tests/minimum_test_counts.txt).
ctest --test-dir build --output-on-failure -j"$(nproc)" --timeout 900 --no-tests=error \
  --output-junit "$(pwd)/build/ctest-results.xml"
scripts/check_test_results.py build build/ctest-results.xml
