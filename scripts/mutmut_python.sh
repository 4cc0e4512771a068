#!/usr/bin/env bash
# Mutation testing of the Python package's pure-Python modules (python/marlcpp/*.py) with mutmut 3
# (PyPI) against the Python tests (python/tests), beside the planted-bug list of scripts/mutants.py
# (issue 31). Not part of CI; a full run took 19 minutes on two cores (2 workers).
#   scripts/mutmut_python.sh               # MARL_BUILD_DIR (default build/): its marl binary and example plugin
#   MUTMUT_WORKERS=1 scripts/mutmut_python.sh
#   MUTMUT_TESTS="python/tests/test_aggregates.py python/tests/test_vector_env.py" scripts/mutmut_python.sh
#   MUTMUT_TESTS=python/tests scripts/mutmut_python.sh      # every test, the trainers too: 2 h or more
# What it does, leaving the repository's files as they were:
# 1. A virtual environment .venv-mutmut/ (Debian's python3, --system-site-packages, as
#    scripts/test_python.sh makes .venv-python/) with mutmut, patchelf and `pip install .[test]`:
#    the compiled extension from the same build-python/ cache, the numpy the venv sees kept.
# 2. A snapshot of the marl build (marl, libmarl*.so, the example plugin) in .venv-mutmut/marl-build,
#    its run path set to itself, so a rebuild of build/ during the run changes no verdict.
# 3. mutmut imports the package from ./marlcpp of the folder it runs in (its mutants/ copy), and
#    runs pytest in mutants/ with --rootdir there. So it runs in .venv-mutmut/project, a copy of what
#    the tests read: marlcpp/ (python/marlcpp/*.py with the extension's .so files beside them),
#    python/tests, python/examples and configs/, laid out as in the repository so that conftest.py's
#    repository root is mutants/ and each test's node id (which seeds Hypothesis's derandomized
#    examples) is the one scripts/test_python.sh runs. The configuration is the [tool.mutmut] table
#    written below; the mutants go to mutants/ at the repository root (ignored by git).
# 4. The summary (mutants generated, killed, survived, timeout, suspicious, ...), the functions no
#    selected test calls, and every mutant that survived, timed out or was suspicious (file, line,
#    the mutation) printed, and written to mutants/mutmut_python.txt; the full log of mutmut's run
#    is .venv-mutmut/mutmut-run.log. docs/results/mutmut_python.txt is one full run's, classified.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$(pwd)"
build="$(realpath "${MARL_BUILD_DIR:-build}")"
workers="${MUTMUT_WORKERS:-2}"
venv=.venv-mutmut
python=/usr/bin/python3  # Debian's, as scripts/test_python.sh: its numpy and python3-torch
project="$venv/project"
mutants="$root/mutants"
# The tests mutmut runs (pytest arguments, paths as from the repository root): every Python test
# but those that train a uavbs or corridor network with the marl binary for each test
# (test_plugin_runs.py, and test_policy.py's trained-learner and probe tests: 3 to 8 s of training
# each, and a mutant reruns its tests: a run with every test had done 601 of the 1598 mutants, the
# cheapest, after 20 minutes; two hours or more in all). The network code of policy.py is tested
# through test_policy_tolerance.py, whose one trained run (a DQN MLP, about 5 s) serves its three
# tests; the entity network (Policy._entity_forward), act() and greedy_actions() are left with no
# tests here (mutmut says "no tests"). test_policy.py's quick runs (a failed train, seed folders, a
# baseline with no network) stay. MUTMUT_TESTS=python/tests runs every test.
tests="${MUTMUT_TESTS:-python/tests --ignore=python/tests/test_plugin_runs.py
    --deselect=python/tests/test_policy.py::test_a_loaded_policy_acts_as_the_trained_learner
    --deselect=python/tests/test_policy.py::test_the_probe_catches_weights_that_are_not_the_learners}"
tests="$(echo $tests)"

# scripts/mutants.py plants its bugs in the tree itself (the original waits in .mutants-backup/):
# no copy is taken while one is planted.
planted() { [[ -d .mutants-backup && -n "$(ls -A .mutants-backup)" ]]; }
if planted; then echo "mutmut_python: .mutants-backup/ is not empty: scripts/mutants.py has a bug planted; run after it" >&2; exit 1; fi
[[ -x "$build/marl" ]] || { echo "mutmut_python: $build/marl is missing: build marl first (scripts/build.sh)" >&2; exit 1; }
if [[ ! -x "$venv/bin/python" ]]; then "$python" -m venv --system-site-packages "$venv"; fi
export CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-$(nproc)}"
constraints="$(mktemp)"
trap 'rm -f "$constraints"' EXIT
"$venv/bin/python" -c 'import numpy; print(f"numpy=={numpy.__version__}")' > "$constraints"
"$venv/bin/pip" install --quiet --disable-pip-version-check "mutmut==3.10.0" "patchelf>=0.17" ".[test]" -c "$constraints"
site="$("$venv/bin/python" -c 'import marlcpp, os; print(os.path.dirname(marlcpp.__file__))')"

# 2. The marl build, copied: marl and libmarl.so find their libraries beside them ($ORIGIN), the
# plugin one folder up.
snapshot="$venv/marl-build"
rm -rf "$snapshot"
mkdir -p "$snapshot/plugins"
cp -L "$build/marl" "$snapshot/marl"
for library in libmarl.so.0.1 libmarl_core.so.0.1; do cp -L "$build/$library" "$snapshot/$library"; done
cp -L "$build/plugins/libmarl_example_corridor.so" "$snapshot/plugins/"
"$venv/bin/patchelf" --set-rpath '$ORIGIN' "$snapshot/marl" "$snapshot/libmarl.so.0.1"
"$venv/bin/patchelf" --set-rpath '$ORIGIN/..' "$snapshot/plugins/libmarl_example_corridor.so"
"$snapshot/marl" --help > /dev/null

# 3. The project mutmut runs in.
rm -rf "$project" "$mutants"
mkdir -p "$project/marlcpp" "$project/python"
cp -p python/marlcpp/*.py "$project/marlcpp/"
cp -p "$site"/_core*.so "$site"/libmarl_core.so.* "$project/marlcpp/"
copies=(python/tests python/examples configs)
for folder in "${copies[@]}"; do cp -rp "$folder" "$project/$folder"; done
find "$project" -name __pycache__ -prune -exec rm -rf {} +
copied() {
    for folder in "${copies[@]}"; do diff -rq --exclude=__pycache__ "$folder" "$project/$folder" > /dev/null || return 1; done
    for f in python/marlcpp/*.py; do cmp -s "$f" "$project/marlcpp/${f##*/}" || return 1; done
}
if planted || ! copied; then
    echo "mutmut_python: python/ or configs/ changed while they were copied (scripts/mutants.py planting a bug?); run again" >&2
    exit 1
fi
# Hypothesis adds the constants of "local" modules (any not under site-packages) to what it draws:
# the mutated copy in mutants/marlcpp is one, the installed package that scripts/test_python.sh
# tests is not. Left so, the property tests draw other examples than they do there (and the clean
# run can fail on an example the project's own runs never draw). This plugin, loaded by the runs
# of mutmut alone, leaves mutants/marlcpp out of those constants.
cat > "$project/mutmut_hypothesis_constants.py" <<'PLUGIN'
"""pytest plugin of scripts/mutmut_python.sh: Hypothesis takes no constants from mutants/marlcpp."""
import pathlib

try:
    from hypothesis.internal.conjecture import providers
except ImportError:  # no Hypothesis: nothing to do
    providers = None

if providers is not None and hasattr(providers, "is_local_module_file"):
    _here = pathlib.Path(__file__).resolve()
    _package = _here.parent / "marlcpp"
    _is_local = providers.is_local_module_file

    def _local_outside_the_mutants(path: str) -> bool:
        resolved = pathlib.Path(path).resolve()
        return _is_local(path) and resolved != _here and not resolved.is_relative_to(_package)

    providers.is_local_module_file = _local_outside_the_mutants
PLUGIN
# SELECTION: mutmut runs, per mutant, the selected tests that call its function (-x: up to the
# first failure); the stats run, the clean run and the forced-fail run run the whole selection.
selection="$(printf '"%s", ' $tests)"
cat > "$project/pyproject.toml" <<TOML
[tool.mutmut]
source_paths = ["marlcpp"]
# Relative: the copy of this file in mutants/ is read by the interpreters that tests start there.
mutants_dir = "../../mutants"
pytest_add_cli_args_test_selection = [${selection%, }]
pytest_add_cli_args = ["-p", "no:cacheprovider", "-p", "mutmut_hypothesis_constants"]
also_copy = ["python", "configs", "mutmut_hypothesis_constants.py"]
# No git baseline: every run is a fresh one (mutants/ is removed first).
use_git_change_detection = false
TOML

start=$(date +%s)
log="$venv/mutmut-run.log"
status=0
(cd "$project" && MARL_BUILD_DIR="$root/$snapshot" PYTHONDONTWRITEBYTECODE=1 \
    "$root/$venv/bin/mutmut" run --max-children "$workers") 2>&1 | tr '\r' '\n' | grep -v '^\s*$' > "$log" || status=$?
elapsed=$(( $(date +%s) - start ))
tail -n 30 "$log"
if [[ $status != 0 ]]; then echo "mutmut_python: mutmut run failed (exit $status); its output: $log" >&2; exit "$status"; fi

# 4. The summary and the survivors, from mutmut's own records (mutants/marlcpp/*.py.meta: each
# mutant's exit code and where in the file it is) and its diff of each surviving mutant.
commit="$(git rev-parse --short HEAD)"
git diff --quiet HEAD -- python/marlcpp python/tests || commit="$commit with uncommitted changes to python/"
cd "$project"
"$root/$venv/bin/python" - "$mutants" "$elapsed" "$workers" "$tests" "$commit" <<'REPORT'
import json
import pathlib
import sys
from collections import Counter

from mutmut.mutation.diff_apply import get_diff_for_mutant
from mutmut.stats import status_by_exit_code

mutants, elapsed, workers, tests, commit = pathlib.Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
counts, per_file, listed, untested = Counter(), {}, [], {}
for meta in sorted((mutants / "marlcpp").glob("*.py.meta")):
    record = json.loads(meta.read_text())
    source = pathlib.Path("marlcpp") / meta.name[: -len(".meta")]
    statuses = Counter()
    for name, code in record["exit_code_by_key"].items():
        status = status_by_exit_code[code]
        statuses[status] += 1
        if status in ("killed", "caught by type check"):
            continue
        line = (record["source_span_by_key"].get(name) or [0])[0]
        if status == "no tests":  # listed by function: no selected test calls it
            function = name.split(".", 2)[2].partition("__mutmut_")[0]
            lines_of = untested.setdefault((f"python/{source}", function), [])
            lines_of.append(line)
            continue
        diff = get_diff_for_mutant(name, path=str(source)).split("\n")[3:]
        removed = " / ".join(text[1:].strip() for text in diff if text.startswith("-"))
        added = " / ".join(text[1:].strip() for text in diff if text.startswith("+"))
        listed.append((f"python/{source}", line, status, name.split(".", 2)[2], f"{removed or '(nothing)'}  ->  {added or '(removed)'}"))
    counts += statuses
    per_file[f"python/{source}"] = statuses
total = sum(counts.values())
checked = total - counts["not checked"] - counts["skipped"] - counts["no tests"]
lines = [
    f"mutmut 3.10.0 on python/marlcpp/*.py at {commit}; {workers} worker(s); {elapsed // 60} min {elapsed % 60} s",
    f"tests: {tests}",
    f"mutants generated: {total}",
]
lines += [f"{status}: {counts[status]}" for status in ("killed", "survived", "timeout", "suspicious", "no tests", "segfault", "not checked")]
if checked:
    lines.append(f"killed or timed out, of the mutants with tests: {100 * (counts['killed'] + counts['timeout']) / checked:.1f}%")
lines.append("")
lines.append("per file: generated killed survived timeout suspicious no-tests")
for path, statuses in per_file.items():
    lines.append(f"  {path}: {sum(statuses.values())} {statuses['killed']} {statuses['survived']} {statuses['timeout']} "
                 f"{statuses['suspicious']} {statuses['no tests']}")
lines.append("")
lines.append(f"functions no selected test calls ({counts['no tests']} mutants): file:lines  function  mutants")
for (path, function), where in sorted(untested.items(), key=lambda u: (u[0][0], min(u[1]))):
    lines.append(f"{path}:{min(where)}-{max(where)}  {function}  {len(where)}")
lines.append("")
lines.append(f"mutants that survived, timed out or were suspicious ({len(listed)}): file:line  status  mutant  original  ->  mutated")
for path, line, status, name, change in sorted(listed, key=lambda m: (m[0], m[1], m[3])):
    lines.append(f"{path}:{line}  {status}  {name}  {change}")
text = "\n".join(lines) + "\n"
(mutants / "mutmut_python.txt").write_text(text)
print(text, end="")
REPORT
