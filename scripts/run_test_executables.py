#!/usr/bin/env python3
"""Runs the tests of ctest labels with one process per test executable instead of per test.

usage: scripts/run_test_executables.py BUILD_DIR [LABEL ...] [--jobs N] [--timeout SECONDS]

ctest starts every TEST in its own process, and each start loads libtorch: about 1 s in a
Release build and 3 s under AddressSanitizer, which for the sanitizer run (scripts/sanitize.sh)
is most of its test time. This runs each executable once, with a --gtest_filter of exactly the
tests ctest registers for the LABELs (default: every label of tests/minimum_test_counts.txt),
in the working directory and environment ctest would use, N executables at a time (those with
the most tests first). Tests that are not GoogleTest ones run as ctest would run them. Logs and
GoogleTest's XML reports go to BUILD_DIR/test-executables/.

Then the same check as scripts/check_test_results.py: every registered test of each label
passed, none was skipped, and at least the label's minimum of tests/minimum_test_counts.txt.
Exits 1 with the failing executables' output and what is missing otherwise.
"""
import argparse
import concurrent.futures
import json
import os
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import check_test_results  # noqa: E402


def registered(build_dir, label):
    listing = subprocess.run(["ctest", "--test-dir", str(build_dir), "-N", "-L", f"^{label}$", "--show-only=json-v1"],
                             check=True, capture_output=True, text=True).stdout
    return json.loads(listing)["tests"]


def properties_of(test):
    return {entry["name"]: entry["value"] for entry in test.get("properties", [])}


def environment_of(properties):
    environment = dict(os.environ)
    for assignment in properties.get("ENVIRONMENT", []):
        name, _, value = assignment.partition("=")
        environment[name] = value
    return environment


def plan(tests):
    """Jobs: one per GoogleTest executable (its tests' names), one per other test."""
    executables, others = {}, []
    for test in tests:
        command = test["command"]
        filters = [argument for argument in command[1:] if argument.startswith("--gtest_filter=")]
        if filters:
            properties = properties_of(test)
            key = (command[0], properties.get("WORKING_DIRECTORY", "."), tuple(properties.get("ENVIRONMENT", [])))
            executables.setdefault(key, []).append(test["name"])
        else:
            others.append(test)
    return executables, others


def run_logged(command, working_directory, environment, log, timeout):
    """The exit code of `command`, its output in `log`; a message when it ran past `timeout`."""
    with open(log, "w") as output:
        try:
            return subprocess.run(command, cwd=working_directory, stdout=output, stderr=subprocess.STDOUT,
                                  env=environment, timeout=timeout).returncode
        except subprocess.TimeoutExpired:
            return f"timed out after {timeout} s"


def run_executable(key, names, out_dir, timeout):
    executable, working_directory, environment = key
    stem = pathlib.Path(executable).name
    report, log = out_dir / f"{stem}.xml", out_dir / f"{stem}.log"
    report.unlink(missing_ok=True)
    command = [executable, "--gtest_filter=" + ":".join(names), f"--gtest_output=xml:{report}"]
    code = run_logged(command, working_directory, environment_of({"ENVIRONMENT": list(environment)}), log, timeout)
    status = {}
    if report.exists():
        for case in ElementTree.parse(report).getroot().iter("testcase"):
            name = f"{case.get('classname')}.{case.get('name')}"
            failed = case.find("failure") is not None or case.find("error") is not None
            skipped = case.get("result") == "skipped" or case.find("skipped") is not None
            status[name] = "fail" if failed else "notrun" if skipped else "run"
    return stem, code, log, status


def run_other(test, out_dir, timeout):
    properties = properties_of(test)
    log = out_dir / f"{test['name']}.log"
    code = run_logged(test["command"], properties.get("WORKING_DIRECTORY", "."), environment_of(properties), log, timeout)
    return test["name"], code, log, {test["name"]: "run" if code == 0 else "fail"}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("build_dir", type=pathlib.Path)
    parser.add_argument("labels", nargs="*")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--timeout", type=int, default=3600, help="per executable, seconds")
    args = parser.parse_args()
    labels = args.labels or list(check_test_results.read_minimums())
    per_label = {label: registered(args.build_dir, label) for label in labels}
    empty = [label for label, tests in per_label.items() if not tests]
    if empty:
        sys.exit(f"run_test_executables: ctest registers no test labelled {', '.join(empty)} in {args.build_dir}")
    tests = [test for label in labels for test in per_label[label]]
    out_dir = args.build_dir / "test-executables"
    out_dir.mkdir(exist_ok=True)
    executables, others = plan(tests)
    status, failed = {}, []
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = [pool.submit(run_executable, key, names, out_dir, args.timeout)
                   for key, names in sorted(executables.items(), key=lambda item: -len(item[1]))]
        futures += [pool.submit(run_other, test, out_dir, args.timeout) for test in others]
        for future in concurrent.futures.as_completed(futures):
            name, code, log, results = future.result()
            status.update(results)
            passed = sum(outcome == "run" for outcome in results.values())
            print(f"run_test_executables: {name}: {passed} of {len(results)} passed, exit {code}", flush=True)
            if code != 0:
                failed.append((name, code, log))
    for name, code, log in failed:
        print(f"\n===== {name} (exit {code}), the end of {log} =====")
        print("".join(open(log, errors="replace").readlines()[-60:]))
    problems = check_test_results.problems_of(status, {label: [test["name"] for test in tests]
                                                       for label, tests in per_label.items()})
    if failed or problems:
        sys.exit("run_test_executables: " + "\nrun_test_executables: ".join(
            [f"{name} exited with {code}" for name, code, _ in failed] + problems))
    print(f"run_test_executables: all {len(tests)} tests of {', '.join(labels)} passed")


if __name__ == "__main__":
    main()
