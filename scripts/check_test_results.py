#!/usr/bin/env python3
"""Checks that a ctest run tested what it should: CI must not pass having run nothing.

usage: scripts/check_test_results.py BUILD_DIR JUNIT_XML [LABEL ...]

JUNIT_XML is ctest's --output-junit file. For each LABEL (default: every label in
tests/minimum_test_counts.txt) the run must hold every test ctest registers under that label,
each run to a pass (a GTEST_SKIP shows as "notrun": the README's install step provides what the
skipping tests need, MPI and matplotlib, so a skip means something is missing), and at least the
label's minimum count. Exits 1 naming what is wrong; prints the counts per label otherwise.
"""
import pathlib
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

ROOT = pathlib.Path(__file__).resolve().parent.parent
MINIMUMS = ROOT / "tests" / "minimum_test_counts.txt"


def read_minimums():
    minimums = {}
    for number, line in enumerate(MINIMUMS.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) != 2 or not fields[1].isdigit():
            sys.exit(f"{MINIMUMS}:{number}: expected 'LABEL COUNT', got '{line}'")
        minimums[fields[0]] = int(fields[1])
    return minimums


def registered_tests(build_dir, label):
    listing = subprocess.run(["ctest", "--test-dir", str(build_dir), "-N", "-L", f"^{label}$"],
                             check=True, capture_output=True, text=True).stdout
    return re.findall(r"^\s*Test\s+#\d+: (\S+)\s*$", listing, flags=re.MULTILINE)


def problems_of(status, tests_per_label):
    """What is wrong with a run: `status` maps test names to "run" (passed), "fail" or "notrun";
    `tests_per_label` maps each label checked to the tests registered under it."""
    minimums = read_minimums()
    unknown = [label for label in tests_per_label if label not in minimums]
    if unknown:
        return [f"{MINIMUMS}: no minimum for label(s) {', '.join(unknown)} (it has {', '.join(minimums)})"]
    problems = []
    for label, tests in tests_per_label.items():
        missing = [name for name in tests if name not in status]
        not_passed = [f"{name} ({status[name]})" for name in tests if name in status and status[name] != "run"]
        passed = len(tests) - len(missing) - len(not_passed)
        print(f"check_test_results: label {label}: {passed} of {len(tests)} registered tests passed "
              f"(minimum {minimums[label]})")
        if missing:
            problems.append(f"label {label}: {len(missing)} registered test(s) did not run: {', '.join(missing[:10])}")
        if not_passed:
            problems.append(f"label {label}: {len(not_passed)} test(s) skipped or not passed: {', '.join(not_passed[:10])}")
        if passed < minimums[label]:
            problems.append(f"label {label}: {passed} test(s) passed, fewer than the {minimums[label]} of {MINIMUMS.name}")
    return problems


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    build_dir, junit = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
    labels = sys.argv[3:] or list(read_minimums())
    try:
        cases = ElementTree.parse(junit).getroot().iter("testcase")
    except (OSError, ElementTree.ParseError) as error:
        sys.exit(f"{junit}: cannot read ctest's JUnit output: {error}")
    status = {case.get("name"): case.get("status") for case in cases}
    problems = problems_of(status, {label: registered_tests(build_dir, label) for label in labels})
    if problems:
        sys.exit("check_test_results: " + "\ncheck_test_results: ".join(problems))


if __name__ == "__main__":
    main()
