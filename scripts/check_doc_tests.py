#!/usr/bin/env python3
"""Checks that every test a document cites exists, so that a claim's backing cannot go stale.

usage: scripts/check_doc_tests.py

Reads README.md, docs/*.md and every README.md and MODEL.md under the source folders, collects each
`Suite.Name` and `Suite.*` written in backticks, and looks for TEST(Suite, Name) (or TEST_F,
TEST_P, TYPED_TEST) in tests/ and the component folders, or add_test(NAME Suite.Name) in
their CMakeLists.txt. Exits 1 listing the citations that
name no test (file:line); prints how many it checked otherwise. Runs as the unit test
Docs.CitedTestsExist.
"""
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
SOURCE_FOLDERS = ["algorithms", "framework", "plugins", "scenarios", "tests", "benchmarks", "python", "docs"]
CITATION = re.compile(r"`([A-Z][A-Za-z0-9]*)\.([A-Z][A-Za-z0-9]*|\*)`")
DEFINITION = re.compile(r"\b(?:TEST|TEST_F|TEST_P|TYPED_TEST)\(\s*([A-Za-z0-9_]+)\s*,\s*([A-Za-z0-9_]+)\s*\)")
# Tests that are not GoogleTest ones: add_test(NAME Suite.Name ...) in a CMakeLists.txt.
CMAKE_TEST = re.compile(r"\badd_test\(\s*NAME\s+([A-Za-z0-9_]+)\.([A-Za-z0-9_]+)")


def documents():
    found = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for folder in SOURCE_FOLDERS:
        if (ROOT / folder).is_dir():
            found += sorted([*(ROOT / folder).rglob("README.md"), *(ROOT / folder).rglob("MODEL.md")])
    return [path for path in dict.fromkeys(found) if path.is_file()]


def defined_tests():
    tests = set()
    for folder in SOURCE_FOLDERS:
        if not (ROOT / folder).is_dir():
            continue
        for path in (ROOT / folder).rglob("*.cc"):
            tests.update(DEFINITION.findall(path.read_text(errors="replace")))
        for path in (ROOT / folder).rglob("CMakeLists.txt"):
            tests.update(CMAKE_TEST.findall(path.read_text(errors="replace")))
    return tests


def main():
    tests = defined_tests()
    suites = {suite for suite, _ in tests}
    missing, checked = [], 0
    for document in documents():
        for number, line in enumerate(document.read_text().splitlines(), 1):
            for suite, name in CITATION.findall(line):
                checked += 1
                if (suite, name) not in tests and not (name == "*" and suite in suites):
                    missing.append(f"{document.relative_to(ROOT)}:{number}: `{suite}.{name}` names no test")
    if missing:
        sys.exit("check_doc_tests: " + "\ncheck_doc_tests: ".join(missing))
    print(f"check_doc_tests: {checked} citations of {len(tests)} tests, each found")


if __name__ == "__main__":
    main()
