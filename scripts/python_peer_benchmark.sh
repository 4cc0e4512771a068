#!/usr/bin/env bash
# Runs the plain PyTorch peer of marl's training-phase benchmark
# (benchmarks/python_peer/dqn_training_phase.py) once per thread count and prints
# "threads=N s_per_1000_env_steps=X" lines, to set beside BM_TrainingPhaseUavbs2x256Prioritized
# from the same machine.
#
# Usage: scripts/python_peer_benchmark.sh [--json-dir DIR] [--network mlp|entity] [THREADS...]
#        (default threads: 1 2; --network entity runs entity_training_phase.py, the peer of
#        BM_TrainingPhaseGeneralCpu, general_cpu.toml's entity network)
#
# The interpreter is $PYTHON, else python3. When PYTHON is not set and python3 cannot import torch
# and numpy, the system interpreter /usr/bin/python3 is tried, and failing that Debian's
# python3-torch and python3-numpy are installed with apt-get: that is libtorch 1.13 on the system
# OpenBLAS, the libtorch marl links, so both sides run the same kernels. Nothing is ever
# pip-installed into the system Python.
set -euo pipefail
cd "$(dirname "$0")/.."

die() { echo "python_peer_benchmark.sh: $*" >&2; exit 1; }

json_dir=""
network=mlp
threads=()
while (($#)); do
  case $1 in
    --json-dir) (($# >= 2)) || die "--json-dir needs a directory"; json_dir=$2; shift 2 ;;
    --json-dir=*) json_dir=${1#*=}; shift ;;
    --network) (($# >= 2)) || die "--network needs mlp or entity"; network=$2; shift 2 ;;
    -h | --help) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) [[ $1 =~ ^[1-9][0-9]*$ ]] || die "not a thread count: '$1'"; threads+=("$1"); shift ;;
  esac
done
((${#threads[@]})) || threads=(1 2)
case $network in
  mlp) peer=benchmarks/python_peer/dqn_training_phase.py ;;
  entity) peer=benchmarks/python_peer/entity_training_phase.py ;;
  *) die "--network takes mlp or entity, got '$network'" ;;
esac

has_torch() { command -v "$1" >/dev/null 2>&1 && "$1" -c 'import torch, numpy' >/dev/null 2>&1; }

install_debian_torch() {
  command -v apt-get >/dev/null 2>&1 || die "no apt-get here: install torch and numpy for python3, or set PYTHON"
  local sudo=()
  if ((EUID != 0)); then
    command -v sudo >/dev/null 2>&1 || die "installing python3-torch needs root or sudo"
    sudo=(sudo)
  fi
  echo "python_peer_benchmark.sh: installing Debian's python3-torch python3-numpy (a few minutes)" >&2
  "${sudo[@]}" apt-get update
  "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends python3-torch python3-numpy
}

if [[ -n ${PYTHON:-} ]]; then
  # An interpreter the caller chose is used as it is, never modified.
  has_torch "$PYTHON" || die "PYTHON=$PYTHON cannot import torch and numpy"
  python=$PYTHON
else
  python=python3
  if ! has_torch "$python"; then
    # python3 on PATH may be a pyenv or virtualenv interpreter that Debian's packages do not reach.
    python=/usr/bin/python3
    has_torch "$python" || install_debian_torch
    has_torch "$python" || die "$python still cannot import torch and numpy after the install"
  fi
fi

# Idle OpenMP threads spin unless told otherwise. marl's scripts set PASSIVE too, and both sides
# must run under the same policy.
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
[[ -z $json_dir ]] || mkdir -p "$json_dir"

versions=$("$python" -c 'import sys, torch; print(f"torch {torch.__version__}, python {sys.version.split()[0]}")')
echo "# $versions ($python), OMP_WAIT_POLICY=$OMP_WAIT_POLICY" >&2
for n in "${threads[@]}"; do
  args=(--threads "$n")
  [[ -z $json_dir ]] || args+=(--json "$json_dir/peer_threads_$n.json")
  echo "threads=$n $("$python" "$peer" "${args[@]}")"
done
