#!/usr/bin/env bash
# The learner-speed figures of docs/performance.md, measured side by side in one run on this
# machine, into docs/results/performance/ (or DIR), then the doc's tables regenerated from them:
#   dqn_update.json      BM_DqnUpdate* (torch and native backends, the native one with libxsmm's
#                        products and with the BLAS's), BM_NativePasses* and
#                        BM_NativeFinish* (the native update's matrix passes and its Adam pass
#                        alone) and BM_TorchMatmul1024, the matmul limit of the same libtorch and
#                        BLAS, 1 and 2 threads, 3 repetitions
#   training_phase_P.json  BM_TrainingPhaseUavbs2x256Prioritized* (uavbs N = 40, [256, 256],
#                        batch 256, one update per step), both backends, 1 and 2 threads, under
#                        OMP_WAIT_POLICY P = passive and active
#   peer_P_threads_N.json  the plain PyTorch peer of the training phase (benchmarks/python_peer/)
#   population.json      wall seconds of proposed_cpu: one run per backend (and native without
#                        checkpoints), seeds 1-8 alone one after the other, and 8 seeds in one
#                        process (marl train --seeds 1-8) and as 8 separate processes, 2 at a time
#   wait_policy.json     2-thread updates under PASSIVE, GOMP_SPINCOUNT=10000 and ACTIVE, with
#                        the other core idle and busy (a shell loop)
#
#   entity_update_P.json BM_EntityUpdateGeneralCpu (general_cpu's entity network, N = 40 and 64
#                        slots, 1 and 2 threads) and BM_TorchMatmul1024, under wait policy P
#   gemm.json            BM_Gemm (benchmarks/nn/bench_gemm.cc): each product of one agent's update
#                        at the three sizes and the 1024^3 product, one thread, by the BLAS,
#                        libxsmm and BLIS (where installed); gemm_blis_skx.json the BLIS ones again
#                        under BLIS_ARCH_TYPE=skx
#   end_to_end.json      the training phase end to end, marl's native backend against the peer, each
#                        side at its fastest thread count and wait policy (chosen from one run of
#                        each), then PAIRS alternating pairs (default 3): medians, spread, ratio
#   entity_end_to_end.json  the same for general_cpu.toml's training phase (BM_TrainingPhaseGeneralCpu,
#                        the entity network) against its peer (entity_training_phase.py)
#
# Usage: scripts/benchmark_learner.sh [--out DIR] [--skip-peer] [--pairs N]
#                                     [--only end_to_end|entity_end_to_end|entity|gemm|wait_policy|updates|population]
# Needs a build with benchmarks (scripts/build.sh -DMARL_BUILD_BENCHMARKS=ON); about 17 minutes
# on two cores (--only updates: about 4; --only population: about 2). Run it on an otherwise
# idle machine: every figure is a wall-clock time.
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"

out=docs/results/performance
skip_peer=0
only=""
pairs=3
while (($#)); do
  case $1 in
    --out) out=$2; shift 2 ;;
    --skip-peer) skip_peer=1; shift ;;
    --only) only=$2; shift 2 ;;
    --pairs) [[ ${2:-} =~ ^[1-9][0-9]*$ ]] || { echo "benchmark_learner.sh: --pairs takes a count of at least 1, got '${2:-}'" >&2; exit 2; }
             pairs=$2; shift 2 ;;
    -h | --help) sed -n '2,32p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "benchmark_learner.sh: unknown argument '$1' (allowed: --out DIR, --skip-peer, --pairs N, --only end_to_end|entity_end_to_end|entity|gemm|wait_policy|updates|population)" >&2; exit 2 ;;
  esac
done
bench=build/benchmarks/dqn/marl_dqn_bench
gemm_bench=build/benchmarks/nn/marl_gemm_bench
[[ -x $bench && -x $gemm_bench && -x build/marl ]] || { echo "benchmark_learner.sh: build first: scripts/build.sh -DMARL_BUILD_BENCHMARKS=ON" >&2; exit 1; }
mkdir -p "$out"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

wait_policy() {
  local filter='BM_DqnUpdate(CpuPreset2x128Batch64Prioritized|Cpu2x256Prioritized).*/2/'
  local name setting busy
  for busy in idle busy; do
    for setting in OMP_WAIT_POLICY=PASSIVE GOMP_SPINCOUNT=10000 OMP_WAIT_POLICY=ACTIVE; do
      name="${setting}_${busy}"
      echo "== 2-thread updates, $setting, other core $busy"
      local spinner=""
      if [[ $busy == busy ]]; then
        bash -c 'while :; do :; done' &
        spinner=$!
      fi
      env -u OMP_WAIT_POLICY "$setting" "$bench" --benchmark_filter="$filter" --benchmark_repetitions=3 \
        --benchmark_report_aggregates_only=true --benchmark_out="$tmp/wait_$name.json" --benchmark_out_format=json
      [[ -z $spinner ]] || kill "$spinner"
    done
  done
  python3 - "$tmp" <<'EOF2'
import json, pathlib, sys
tmp = pathlib.Path(sys.argv[1])
merged = {path.stem[len("wait_"):]: json.loads(path.read_text()) for path in sorted(tmp.glob("wait_*.json"))}
(tmp / "wait_policy.json").write_text(json.dumps(merged, indent=1))
for path in tmp.glob("wait_*.json"):
    if path.name != "wait_policy.json":
        path.unlink()
EOF2
}

# The end-to-end figure: marl (native backend) against the Python peer, each at its best. First
# every setting of each side once, alternating sides (threads 1 and 2 under OMP_WAIT_POLICY
# PASSIVE and ACTIVE); then PAIRS pairs at each side's fastest setting, marl then peer, so that a
# drift of the machine reaches both sides alike. Each figure: seconds per 1,000 environment steps.
# end_to_end [OUTPUT MARL_BENCHMARK PEER_NETWORK]: by default the MLP training phase (marl's
# native backend against dqn_training_phase.py); entity_end_to_end passes general_cpu's.
end_to_end() {
  local output=${1:-end_to_end} benchmark=${2:-BM_TrainingPhaseUavbs2x256PrioritizedNative} network=${3:-mlp}
  echo "== end to end ($benchmark): marl against the Python peer, alternating, each at its best"
  python3 - "$tmp/$output.json" "$bench" "$pairs" "$benchmark" "$network" <<'EOF2'
import json, os, statistics, subprocess, sys, tempfile, time

out, bench, pairs, benchmark, network = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
settings = [(threads, policy) for policy in ("PASSIVE", "ACTIVE") for threads in (1, 2)]

def marl(threads, policy):
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        subprocess.run([bench, f"--benchmark_filter={benchmark}/{threads}/",
                        f"--benchmark_out={f.name}", "--benchmark_out_format=json"], check=True,
                       stdout=subprocess.DEVNULL, env=dict(os.environ, OMP_WAIT_POLICY=policy))
        return json.load(open(f.name))["benchmarks"][0]["s_per_1000_env_steps"]

def peer(threads, policy):
    with tempfile.TemporaryDirectory() as folder:
        subprocess.run(["scripts/python_peer_benchmark.sh", "--json-dir", folder, "--network", network, str(threads)],
                       check=True,
                       stdout=subprocess.DEVNULL, env=dict(os.environ, OMP_WAIT_POLICY=policy))
        return json.load(open(f"{folder}/peer_threads_{threads}.json"))["s_per_1000_env_steps"]

sides = {"marl": marl, "peer": peer}
selection = {side: {} for side in sides}
for threads, policy in settings:
    for side, measure in sides.items():
        selection[side][f"{threads} threads, {policy}"] = seconds = measure(threads, policy)
        print(f"selection: {side}, {threads} threads, {policy}: {seconds:.2f} s", flush=True)
best = {side: min(settings, key=lambda s: selection[side][f"{s[0]} threads, {s[1]}"]) for side in sides}
runs = {side: [] for side in sides}
for pair in range(pairs):
    for side, measure in sides.items():
        runs[side].append(measure(*best[side]))
        print(f"pair {pair + 1}: {side} {runs[side][-1]:.2f} s", flush=True)
result = {"date": time.strftime("%Y-%m-%d"), "cpus": os.cpu_count(), "pairs": pairs, "selection": selection,
          "marl_benchmark": benchmark, "peer_network": network}
for side in sides:
    result[side] = {"threads": best[side][0], "omp_wait_policy": best[side][1], "runs_s": runs[side],
                    "median_s": statistics.median(runs[side]), "min_s": min(runs[side]), "max_s": max(runs[side])}
result["ratio_of_medians"] = result["peer"]["median_s"] / result["marl"]["median_s"]
print(f"peer / marl, medians of {pairs} pairs: {result['ratio_of_medians']:.2f}x")
json.dump(result, open(out, "w"), indent=1)
EOF2
}

# The same for general_cpu.toml's entity network (torch backend) against entity_training_phase.py.
entity_end_to_end() {
  end_to_end entity_end_to_end BM_TrainingPhaseGeneralCpu entity
}

# One update of general_cpu's entity network at N = 40 and 64 slots, beside the matmul limit,
# under both wait policies.
entity() {
  local policy lower
  for policy in PASSIVE ACTIVE; do
    lower=$(echo "$policy" | tr 'A-Z' 'a-z')
    echo "== entity-network updates, OMP_WAIT_POLICY=$policy"
    OMP_WAIT_POLICY=$policy "$bench" --benchmark_filter='BM_EntityUpdateGeneralCpu|BM_TorchMatmul1024' \
      --benchmark_repetitions=3 --benchmark_report_aggregates_only=true \
      --benchmark_out="$tmp/entity_update_$lower.json" --benchmark_out_format=json
  done
}

# The candidates for the native products, one thread, each product of the update alone.
gemm() {
  echo "== the update's products by each library"
  "$gemm_bench" --benchmark_out="$tmp/gemm.json" --benchmark_out_format=json
  echo "== BLIS again with its Skylake-X kernels (BLIS_ARCH_TYPE=skx)"
  BLIS_ARCH_TYPE=skx "$gemm_bench" --benchmark_filter='BM_Gemm/blis/' --benchmark_out="$tmp/gemm_blis_skx.json" \
    --benchmark_out_format=json
}

updates() {
  echo "== updates against the matmul limit"
  "$bench" --benchmark_filter='BM_DqnUpdate(CpuPreset2x128|Cpu2x256Prioritized|Paper4x1024Prioritized)|BM_NativePasses|BM_NativeFinish|BM_TorchMatmul1024' \
    --benchmark_repetitions=3 --benchmark_report_aggregates_only=true \
    --benchmark_out="$tmp/dqn_update.json" --benchmark_out_format=json
}

population() {
echo "== a population of proposed_cpu runs"
python3 - "$tmp/population.json" <<'EOF'
import json, subprocess, sys, tempfile, time

def timed(command):
    started = time.monotonic()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.monotonic() - started

preset = "configs/uavbs/proposed_cpu.toml"
native = ["--set", 'algo.network.backend="native"']
results = {}
with tempfile.TemporaryDirectory() as scratch:
    results["one_run_torch_s"] = timed(["build/marl", "train", preset, "--out", f"{scratch}/torch"])
    results["one_run_native_s"] = timed(["build/marl", "train", preset, *native, "--out", f"{scratch}/native"])
    # What its checkpoints (every 50 episodes, the replay included) cost that run.
    results["one_run_native_no_checkpoints_s"] = timed(["build/marl", "train", preset, *native, "--set",
                                                        "trainer.checkpoint_every=0", "--out", f"{scratch}/native_0"])
    # Seeds differ in work (an episode lasts until every user is served), so the population is
    # also compared with its own seeds trained alone, one after the other.
    results["each_seed_alone_native_s"] = [
        timed(["build/marl", "train", preset, *native, "--set", f"run.seed={seed}", "--out", f"{scratch}/alone_{seed}"])
        for seed in range(1, 9)]
    results["population_8_native_s"] = timed(["build/marl", "train", preset, *native, "--seeds", "1-8",
                                              "--out", f"{scratch}/population"])
    results["separate_8_native_2_at_a_time_s"] = timed(
        ["bash", "-c", f"printf '%s\\n' {' '.join(str(s) for s in range(1, 9))} | xargs -P2 -I{{}} "
                       f"build/marl train {preset} --set 'algo.network.backend=\"native\"' --set run.seed={{}} "
                       f"--out {scratch}/separate/seed_{{}} > /dev/null"])
for key, value in results.items():
    print(f"{key} = {value}")
json.dump(results, open(sys.argv[1], "w"), indent=2)
EOF
}

# One table again (a run that another user of the machine disturbed): its figures are still
# measured side by side, in that one run.
declare -A only_file=([wait_policy]=wait_policy [updates]=dqn_update [population]=population [end_to_end]=end_to_end
                       [entity]="entity_update_*" [gemm]="gemm*" [entity_end_to_end]=entity_end_to_end)
if [[ -n $only && -n ${only_file[$only]:-} ]]; then
  $only
  cp "$tmp"/${only_file[$only]}.json "$out"/
  python3 scripts/performance_tables.py "$out" --write docs/performance.md
  exit 0
elif [[ -n $only ]]; then
  echo "benchmark_learner.sh: --only takes end_to_end, entity_end_to_end, entity, gemm, wait_policy, updates or population" >&2
  exit 2
fi

gemm
updates
# The training phase on both sides under both OpenMP wait policies: PASSIVE (what marl and the
# scripts set) sleeps idle threads, which this kind of machine is slow to wake; ACTIVE spins.
for policy in PASSIVE ACTIVE; do
  lower=$(echo "$policy" | tr 'A-Z' 'a-z')
  echo "== the training phase, OMP_WAIT_POLICY=$policy"
  OMP_WAIT_POLICY=$policy "$bench" --benchmark_filter='BM_TrainingPhaseUavbs2x256Prioritized' \
    --benchmark_out="$tmp/training_phase_$lower.json" --benchmark_out_format=json
  if ((!skip_peer)); then
    mkdir -p "$tmp/peer_$lower"
    OMP_WAIT_POLICY=$policy scripts/python_peer_benchmark.sh --json-dir "$tmp/peer_$lower" 1 2
    for file in "$tmp/peer_$lower"/*.json; do name=$(basename "$file"); mv "$file" "$tmp/peer_${lower}_${name#peer_}"; done
  fi
done

((skip_peer)) || end_to_end
((skip_peer)) || entity_end_to_end

entity

wait_policy

population

rmdir "$tmp"/peer_* 2>/dev/null || true
cp "$tmp"/*.json "$out"/
python3 scripts/performance_tables.py "$out" --write docs/performance.md
echo "benchmark_learner.sh: results in $out, tables in docs/performance.md"
