#!/usr/bin/env bash
# Builds marl with AddressSanitizer + UndefinedBehaviorSanitizer (g++, -DMARL_SANITIZE=ON) in
# build-asan/ and runs every unit test under them; any sanitizer report fails the run. The
# tests labelled "learning" (training runs of seconds to minutes, 5-20x slower under ASan) are
# neither built nor run.
#   scripts/sanitize.sh            # configure, build, test
#   scripts/sanitize.sh -R Config  # extra arguments go to ctest
set -euo pipefail
cd "$(dirname "$0")/.."
root="$(pwd)"
build="${MARL_SANITIZE_BUILD_DIR:-build-asan}"
# libtorch's OpenMP threads spin while idle unless told otherwise (see framework/nn/threads.h).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"

# Runtime options, also in force while the build runs the test executables to list their tests.
# libtorch, libgomp and the other Debian libraries are not instrumented; lsan.supp names only
# their frames (tests/sanitizer/README.md says why each entry is there).
#  - detect_leaks: LeakSanitizer, with lsan.supp for what those libraries keep for the life of
#    the process;
#  - detect_stack_use_after_return, check_initialization_order, strict_init_order,
#    strict_string_checks: checks ASan leaves off by default.
asan_options=(
  detect_leaks=1
  detect_stack_use_after_return=1
  check_initialization_order=1
  strict_init_order=1
  strict_string_checks=1
  halt_on_error=1
  abort_on_error=0
)
export ASAN_OPTIONS="$(IFS=:; echo "${asan_options[*]}")"
export LSAN_OPTIONS="suppressions=$root/tests/sanitizer/lsan.supp:print_suppressions=0"
# UBSan reports are fatal at compile time (-fno-sanitize-recover), so none can be suppressed.
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"

# -O1 instead of Release's -O3: the level the sanitizers' documentation suggests (precise
# reports, tests fast enough), and less compile time for a build that CI starts cold. Without
# -DNDEBUG, unlike every other build: this is the run in which marl's assert() checks hold.
scripts/install_deps.sh  # a no-op when the packages are there (after scripts/test.sh, in .ci/run)
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release "-DCMAKE_CXX_FLAGS_RELEASE=-O1" -DMARL_SANITIZE=ON \
  -DMARL_BUILD_BENCHMARKS=OFF
# Only what the unit tests need (marl_unit_tests depends on every test executable labelled
# "unit", which depend on the marl binary and the example plugin).
cmake --build "$build" -j"$(nproc)" --target marl_unit_tests
# Sanitized tests use 2-3x the memory and time: one test executable per core. With no extra
# arguments (CI), each executable runs once for all its unit tests rather than once per test
# (under ASan every start costs about 3 s of loading libtorch), and every unit test must pass,
# none skipped (scripts/run_test_executables.py). With arguments, ctest runs them one by one.
if [[ $# -eq 0 ]]; then
  scripts/run_test_executables.py "$build" unit --jobs "$(nproc)" --timeout 3600
else
  ctest --test-dir "$build" -L unit --output-on-failure -j"$(nproc)" --timeout 1800 --no-tests=error "$@"
fi
