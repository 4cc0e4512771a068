#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz/ (clang, ASan + UBSan, in build-fuzz/) and runs each
# for a bounded time from its seed corpus tests/fuzz/corpus/<target>/. Prints the executions of
# every target and fails on any finding: a crash, a sanitizer report, an exception other than
# marl::Error, a broken property, a leak, or an input that runs past 10 s or 2 GiB.
#   scripts/fuzz.sh            # 60 s per target
#   scripts/fuzz.sh 20         # 20 s per target
#   scripts/fuzz.sh 60 fuzz_probe fuzz_layout   # only these targets
# Findings are kept as build-fuzz/findings/<target>-crash-<sha1> (replay one with
# build-fuzz/<target> FILE); inputs that found new coverage go to build-fuzz/corpus/<target>/.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
shift || true
build=build-fuzz

# clang and its libFuzzer/sanitizer runtimes (Debian 12: clang 14).
packages=(clang libclang-rt-14-dev cmake ccache libeigen3-dev nlohmann-json3-dev libfmt-dev libtomlplusplus-dev)
missing=()
for package in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" || missing+=("$package")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  echo "fuzz: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update
  $sudo apt-get install -y --no-install-recommends "${missing[@]}"
fi

cmake -S tests/fuzz -B "$build" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo > /dev/null
cmake --build "$build" -j"$(nproc)"

targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for dir in tests/fuzz/corpus/*/; do targets+=("$(basename "$dir")"); done
fi

export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=1:detect_stack_use_after_return=1:strict_string_checks=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
mkdir -p "$build/findings" "$build/logs"
failed=()
summary=()
for target in "${targets[@]}"; do
  corpus="$build/corpus/$target"
  mkdir -p "$corpus"
  log="$build/logs/$target.log"
  echo "fuzz: $target for ${seconds} s"
  status=0
  "$build/$target" "$corpus" "tests/fuzz/corpus/$target" -max_total_time="$seconds" -timeout=10 \
    -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$build/findings/$target-" > "$log" 2>&1 || status=$?
  executions="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)"
  rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)"
  inputs="$(find "$corpus" -type f | wc -l)"
  if [ "$status" -ne 0 ]; then
    failed+=("$target")
    summary+=("$(printf '%-16s %12s executions %8s/s  %5s corpus inputs  FINDING (exit %s, %s)' \
      "$target" "${executions:-?}" "${rate:-?}" "$inputs" "$status" "$log")")
    grep -E "ERROR|SUMMARY|property violated|terminate called|what\(\)|Test unit written" "$log" | head -20 || true
  else
    summary+=("$(printf '%-16s %12s executions %8s/s  %5s corpus inputs  ok' "$target" "${executions:-?}" "${rate:-?}" "$inputs")")
  fi
done
echo
echo "fuzz: ${seconds} s per target"
printf '%s\n' "${summary[@]}"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: findings in ${failed[*]} (inputs in $build/findings/)"
  exit 1
fi
echo "fuzz: no findings"
