#!/usr/bin/env bash
# The Python package's tests (python/tests, docs/python.md), as scripts/test.sh runs them:
#   scripts/test_python.sh [BUILD_DIR]     # default build/: its marl binary and example plugin
# 1. A virtual environment .venv-python/ made from Debian's python3 (never the system Python's
#    own site-packages is written to) that sees Debian's numpy and python3-torch, the torch a
#    user's own learner brings (the DQN example's).
# 2. `pip install .[test]`: scikit-build-core compiles libmarl_core.so and the pybind11 extension
#    into build-python/ (kept, so a second run compiles only what changed), with pettingzoo,
#    gymnasium, pytest, rliable (the reference of python/tests/test_aggregates.py) and hypothesis
#    (python/tests/test_properties.py) from PyPI.
# 3. pytest, which must pass every test, skip none, and run at least the count in
#    python/tests/minimum_test_count.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
build="$(realpath "${1:-build}")"
venv=.venv-python
python=/usr/bin/python3  # Debian's: its python3-torch and numpy are what the venv sees
if [[ ! -x "$venv/bin/python" ]]; then "$python" -m venv --system-site-packages "$venv"; fi
export CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}"
# The test extra's rliable brings pandas and statsmodels, which would upgrade the venv's numpy past
# the one Debian's python3-torch is built against: the numpy the venv sees stays.
constraints="$(mktemp)"
trap 'rm -f "$constraints"' EXIT
"$venv/bin/python" -c 'import numpy; print(f"numpy=={numpy.__version__}")' > "$constraints"
"$venv/bin/pip" install --quiet --disable-pip-version-check ".[test]" -c "$constraints"
report="$build/python-tests.xml"
MARL_BUILD_DIR="$build" "$venv/bin/python" -m pytest -q -p no:cacheprovider python/tests --junitxml="$report"
"$venv/bin/python" - "$report" python/tests/minimum_test_count.txt <<'CHECK'
import sys
import xml.etree.ElementTree as ElementTree

suite = ElementTree.parse(sys.argv[1]).getroot()
suite = suite if suite.tag == "testsuite" else suite.find("testsuite")
tests, failures, errors, skipped = (int(suite.get(key, 0)) for key in ("tests", "failures", "errors", "skipped"))
minimum = int(open(sys.argv[2]).read().split()[0])
print(f"test_python: {tests - failures - errors - skipped} of {tests} Python tests passed (minimum {minimum})")
if failures or errors or skipped or tests < minimum:
    sys.exit(f"test_python: {failures} failed, {errors} errors, {skipped} skipped, {tests} run (minimum {minimum})")
CHECK
