#!/usr/bin/env bash
# Installs what marl needs, builds it in Release and runs the main job: train on the default
# preset, evaluate greedily and print the results.
set -euo pipefail
# libtorch's OpenMP threads spin while idle unless told otherwise (see framework/nn/threads.h).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh -DMARL_BUILD_TESTS=OFF -DMARL_BUILD_BENCHMARKS=OFF
run_dir="runs/main_climbing"
rm -rf "$run_dir"
./build/marl train configs/matrix_game/climbing.toml --out "$run_dir"
./build/marl eval "$run_dir"
