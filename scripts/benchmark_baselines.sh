#!/usr/bin/env bash
# One update of every learner family at the cpu presets' and the paper's sizes, side by side in
# one run (docs/performance.md, "One update of each learner"), into
# docs/results/performance/learner_updates.json (or FILE): BM_VdnUpdate and BM_QmixUpdate
# (benchmarks/value_decomposition), BM_IppoUpdate and BM_MappoUpdate (benchmarks/ppo), and for
# reference dqn's BM_DqnUpdate{CpuPreset2x128Batch64,Paper4x1024}Prioritized at 1 thread and
# iac's BM_IacEpisodeUpdate; 1 thread, medians of 3 repetitions.
#
# Usage: scripts/benchmark_baselines.sh [--out FILE]
# Needs a build with benchmarks (the default); about 4 minutes on two cores, on an otherwise idle
# machine.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
out=docs/results/performance/learner_updates.json
while (($#)); do
  case $1 in
    --out) out=$2; shift 2 ;;
    -h | --help) sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "benchmark_baselines.sh: unknown argument '$1' (allowed: --out FILE)" >&2; exit 2 ;;
  esac
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
run() {  # program name [filter]
  "build/benchmarks/$1" --benchmark_filter="${3:-.}" --benchmark_min_time=2 --benchmark_repetitions=3 \
    --benchmark_report_aggregates_only=true --benchmark_out="$tmp/$2.json" --benchmark_out_format=json
}
run value_decomposition/marl_value_decomposition_bench value_decomposition
run ppo/marl_ppo_bench ppo
run dqn/marl_dqn_bench dqn 'BM_DqnUpdate(CpuPreset2x128Batch64Prioritized|Paper4x1024Prioritized)/1/'
run actor_critic/marl_actor_critic_bench iac BM_IacEpisodeUpdate
python3 - "$tmp" "$out" <<'PY'
import json, os, sys
folder, out = sys.argv[1], sys.argv[2]
merged = None
for name in ["value_decomposition", "ppo", "dqn", "iac"]:
    data = json.load(open(os.path.join(folder, name + ".json")))
    if merged is None:
        merged = data
    else:
        merged["benchmarks"] += data["benchmarks"]
partial = out + ".partial"
with open(partial, "w") as f:
    json.dump(merged, f, indent=1)
    f.write("\n")
os.replace(partial, out)
print("wrote", out)
PY
