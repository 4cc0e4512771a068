#!/usr/bin/env python3
"""The project's own mutation check (docs/reliability.md, "Planted bugs"): plants each one-line bug of
tests/mutants/mutants.toml in turn, rebuilds what it needs, runs the tests that should notice it
and restores the file, whatever happens.

    scripts/mutants.py [--build DIR] [--only ID[,ID..]] [--list] [--jobs N] [--skip-baseline]

DIR (default build-mutants/, configured like the test build on first use) holds the mutants'
builds, so a working build/ is never left with a bug compiled in. First every named test runs on
the tree as it is (the baseline: a test that fails already would "catch" anything), then each
mutant: its file is copied aside, the one line replaced, its targets built, its tests run. A
mutant is caught when a test fails (or runs past its timeout); it survived when all pass. A mutant
whose original text is not found exactly once, or that does not compile, is an error of the list.

Restoring: the original is copied to .mutants-backup/ before it is changed and copied back after
the tests, on an exception, on Ctrl-C and on SIGTERM/SIGHUP; a run killed outright (SIGKILL)
leaves the backup, and the next run restores it before anything else. A restored file gets a new
modification time, so the next build recompiles it.

Python mutants (files under python/marlcpp/) run pytest in .venv-python/ (made by
scripts/test_python.sh) against a copy of the installed package overlaid with the repository's
python/marlcpp/, so the venv itself is never changed.

Exit status: 0 when every mutant was caught, 1 when one survived, 2 on an error of the list or
the baseline. Results go to DIR/mutants.json as well as the terminal."""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib

REPO = pathlib.Path(__file__).resolve().parents[1]
LIST = REPO / "tests" / "mutants" / "mutants.toml"
BACKUP = REPO / ".mutants-backup"
VENV_PYTHON = REPO / ".venv-python" / "bin" / "python"
REQUIRED_KEYS = {"id", "file", "original", "mutated", "tests"}
TEST_TIMEOUT_S = 900


class ListError(Exception):
    """The mutant list is wrong: a missing key, a line not found once, a mutant that does not build."""


def load_mutants(path: pathlib.Path) -> list[dict]:
    with open(path, "rb") as f:
        try:
            data = tomllib.load(f)
        except tomllib.TOMLDecodeError as error:
            raise ListError(f"{path}: {error}") from None
    mutants = data.get("mutant", [])
    seen = set()
    for index, mutant in enumerate(mutants):
        where = f"{path}: [[mutant]] number {index + 1}"
        missing = REQUIRED_KEYS - mutant.keys()
        if missing:
            raise ListError(f"{where} lacks {', '.join(sorted(missing))} (each needs {', '.join(sorted(REQUIRED_KEYS))})")
        unknown = mutant.keys() - REQUIRED_KEYS - {"targets", "why"}
        if unknown:
            raise ListError(f"{where} ({mutant['id']}): unknown keys {', '.join(sorted(unknown))}")
        if mutant["id"] in seen:
            raise ListError(f"{where}: id {mutant['id']!r} is used twice")
        seen.add(mutant["id"])
        if mutant["original"] == mutant["mutated"]:
            raise ListError(f"{where} ({mutant['id']}): mutated equals original")
        python = mutant["file"].startswith("python/marlcpp/")
        if not python and not mutant.get("targets"):
            raise ListError(f"{where} ({mutant['id']}): a C++ mutant needs `targets` (the CMake targets to rebuild)")
    return mutants


# --- restoring ----------------------------------------------------------------------------------

def restore_leftovers() -> None:
    """Puts back any file a killed run left mutated (its original waits in .mutants-backup/)."""
    if not BACKUP.is_dir():
        return
    for saved in BACKUP.rglob("*"):
        if saved.is_file():
            relative = saved.relative_to(BACKUP)
            print(f"mutants: restoring {relative}, left mutated by an interrupted run", flush=True)
            shutil.copyfile(saved, REPO / relative)
            (REPO / relative).touch()
            saved.unlink()
    shutil.rmtree(BACKUP, ignore_errors=True)


class Planted:
    """Context manager: the mutant's line replaced on entry, the original back on exit."""

    def __init__(self, mutant: dict):
        self.path = REPO / mutant["file"]
        self.saved = BACKUP / mutant["file"]
        self.mutant = mutant

    def __enter__(self):
        text = self.path.read_text()
        count = text.count(self.mutant["original"])
        if count != 1:
            raise ListError(f"{self.mutant['id']}: the original text occurs {count} times in {self.mutant['file']} "
                            f"(it must occur once): {self.mutant['original']!r}")
        self.saved.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(self.path, self.saved)
        self.path.write_text(text.replace(self.mutant["original"], self.mutant["mutated"]))
        return self

    def __exit__(self, *exc):
        if self.saved.is_file():
            shutil.copyfile(self.saved, self.path)
            self.path.touch()  # newer than the mutant's objects: the next build recompiles it
            self.saved.unlink()
        return False


def terminate_on_signals() -> None:
    """SIGTERM and SIGHUP unwind like Ctrl-C, so the `with Planted` block restores the file."""
    def handler(number, _frame):
        raise KeyboardInterrupt(f"signal {number}")
    for number in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(number, handler)


# --- building and testing -----------------------------------------------------------------------

def configure(build: pathlib.Path) -> None:
    cache = build / "CMakeCache.txt"
    if cache.is_file():
        # A folder configured for another checkout (copied or moved) would build that one.
        for line in cache.read_text(errors="replace").splitlines():
            if line.startswith("CMAKE_HOME_DIRECTORY:INTERNAL="):
                source = pathlib.Path(line.split("=", 1)[1])
                if source.resolve() != REPO:
                    raise ListError(f"{build} is configured for {source}, not {REPO}: remove it or pass another --build")
        return
    print(f"mutants: configuring {build} (Release, tests on)", flush=True)
    launcher = ["-DCMAKE_CXX_COMPILER_LAUNCHER=ccache"] if shutil.which("ccache") else []
    subprocess.run(["cmake", "-S", str(REPO), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release",
                    "-DMARL_BUILD_TESTS=ON", *launcher], check=True)


def build_targets(build: pathlib.Path, targets: list[str], jobs: int) -> tuple[bool, str]:
    if not targets:
        return True, ""
    result = subprocess.run(["cmake", "--build", str(build), "-j", str(jobs), "--target", *targets],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return result.returncode == 0, result.stdout[-4000:]


def find_executable(build: pathlib.Path, name: str) -> pathlib.Path:
    for candidate in build.rglob(name):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    raise ListError(f"test executable {name} not found under {build}: is it among the mutant's targets?")


def python_overlay(workdir: pathlib.Path) -> pathlib.Path:
    """A copy of the venv's installed marlcpp (its compiled modules) with the repository's sources on top."""
    installed = subprocess.run([str(VENV_PYTHON), "-c", "import marlcpp, os; print(os.path.dirname(marlcpp.__file__))"],
                               stdout=subprocess.PIPE, text=True, check=True, cwd="/").stdout.strip()
    overlay = workdir / "marlcpp"
    shutil.rmtree(overlay, ignore_errors=True)
    shutil.copytree(installed, overlay, ignore=shutil.ignore_patterns("__pycache__"))
    for source in (REPO / "python" / "marlcpp").glob("*.py"):
        shutil.copyfile(source, overlay / source.name)
    return workdir


def run_test(build: pathlib.Path, test: str) -> tuple[str, str]:
    """Runs one entry of a mutant's `tests`: "EXECUTABLE[:GTEST_FILTER]" or "pytest:PATH[::NAME][ -k EXPR]".
    Answers ("pass" | "fail" | "timeout", the output's tail)."""
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    with tempfile.TemporaryDirectory(prefix="marl_mutants_") as workdir:
        if test.startswith("pytest:"):
            if not VENV_PYTHON.is_file():
                raise ListError(f"{VENV_PYTHON} is missing: run scripts/test_python.sh once first")
            env["PYTHONPATH"] = str(python_overlay(pathlib.Path(workdir)))
            env["MARL_BUILD_DIR"] = str(REPO / "build") if not (build / "marl").is_file() else str(build)
            command = [str(VENV_PYTHON), "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *test[len("pytest:"):].split()]
        else:
            name, _, gtest_filter = test.partition(":")
            command = [str(find_executable(build, name))] + ([f"--gtest_filter={gtest_filter}"] if gtest_filter else [])
        try:
            result = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
                                    env=env, timeout=TEST_TIMEOUT_S)
        except subprocess.TimeoutExpired as expired:
            return "timeout", (expired.stdout or "")[-2000:] if isinstance(expired.stdout, str) else ""
    return ("pass" if result.returncode == 0 else "fail"), result.stdout[-2000:]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=str(REPO / "build-mutants"), help="build folder for the mutants")
    parser.add_argument("--only", help="comma-separated mutant ids")
    parser.add_argument("--list", action="store_true", help="list the mutants and stop")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--skip-baseline", action="store_true", help="do not run the tests on the unmutated tree first")
    args = parser.parse_args()

    restore_leftovers()
    terminate_on_signals()
    try:
        mutants = load_mutants(LIST)
    except ListError as error:
        print(f"mutants: {error}", file=sys.stderr)
        return 2
    if args.only:
        wanted = args.only.split(",")
        unknown = [w for w in wanted if w not in {m["id"] for m in mutants}]
        if unknown:
            print(f"mutants: no mutant {', '.join(unknown)} in {LIST}", file=sys.stderr)
            return 2
        mutants = [m for m in mutants if m["id"] in wanted]
    if args.list:
        for m in mutants:
            print(f"{m['id']:<40} {m['file']}")
        print(f"{len(mutants)} mutants")
        return 0

    build = pathlib.Path(args.build).resolve()
    results = []
    configured = False
    try:
        configure(build)
        configured = True
        all_targets = sorted({t for m in mutants for t in m.get("targets", [])} | ({"marl"} if any(
            t.startswith("pytest:") for m in mutants for t in m["tests"]) else set()))
        ok, log = build_targets(build, all_targets, args.jobs)
        if not ok:
            print(f"mutants: the unmutated tree does not build:\n{log}", file=sys.stderr)
            return 2
        if not args.skip_baseline:
            for test in sorted({t for m in mutants for t in m["tests"]}):
                outcome, log = run_test(build, test)
                print(f"mutants: baseline {test}: {outcome}", flush=True)
                if outcome != "pass":
                    print(f"mutants: a test fails on the unmutated tree, so it would catch anything:\n{log}",
                          file=sys.stderr)
                    return 2
        for number, mutant in enumerate(mutants, 1):
            started = time.monotonic()
            with Planted(mutant):
                built, log = build_targets(build, mutant.get("targets", []), args.jobs)
                if not built:
                    raise ListError(f"{mutant['id']} does not compile (a list error, not a catch):\n{log}")
                outcomes = {}
                for test in mutant["tests"]:
                    outcomes[test], _ = run_test(build, test)
                    if outcomes[test] != "pass":
                        break  # caught: the remaining tests need not run
            caught = [t for t, o in outcomes.items() if o != "pass"]
            seconds = time.monotonic() - started
            verdict = "caught" if caught else "SURVIVED"
            print(f"mutants: [{number}/{len(mutants)}] {mutant['id']}: {verdict}"
                  f"{' by ' + caught[0] + ' (' + outcomes[caught[0]] + ')' if caught else ''} ({seconds:.0f} s)", flush=True)
            results.append({"id": mutant["id"], "file": mutant["file"], "caught": bool(caught),
                            "caught_by": caught[0] if caught else None, "seconds": round(seconds, 1)})
    except ListError as error:
        print(f"mutants: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:
        print(f"mutants: interrupted ({stop}); the tree is restored", file=sys.stderr)
        return 130
    finally:
        # The build folder back to the unmutated tree, so that its executables test the real code.
        if results:
            build_targets(build, sorted({t for m in mutants for t in m.get("targets", [])}), args.jobs)
        if configured:  # never into a folder that is not this checkout's build
            (build / "mutants.json").write_text(json.dumps(results, indent=1) + "\n")
    survived = [r["id"] for r in results if not r["caught"]]
    print(f"mutants: {len(results) - len(survived)} of {len(results)} caught"
          + (f"; survived: {', '.join(survived)}" if survived else ""))
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
