#!/usr/bin/env bash
# The main job: installs what marl needs, builds it in Release, trains the proposed method
# (Double DQN + prioritized replay + dual action space, cpu preset) on uavbs with N = 20 users
# at an SINR threshold of -4.4 dB, evaluates it greedily against the random learner, prints the
# connection ratio, the slots to full association and the average power, and writes plots to
# runs/main/plots/.
set -euo pipefail
# libtorch's OpenMP threads spin while idle unless told otherwise (see framework/nn/threads.h).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh -DMARL_BUILD_TESTS=OFF -DMARL_BUILD_BENCHMARKS=OFF
rm -rf runs/main
./build/marl train configs/uavbs/proposed_cpu.toml --out runs/main/proposed_cpu
./build/marl train configs/uavbs/random.toml --out runs/main/random
echo
echo "uavbs, N = 20, -4.4 dB: greedy evaluation of the trained proposed method against random actions"
./build/marl compare runs/main/proposed_cpu runs/main/random \
  --metrics connection_ratio,served,steps_to_full,avg_power_w,avg_power_active_w,return
scripts/plot.py runs/main --out runs/main/plots
