#!/usr/bin/env bash
# Builds marl against libtorch 2.x from PyPI's `torch` wheel (a CUDA build; Debian's libtorch-dev
# is 1.13 and CPU-only), so that `algo.device = "cuda"` can run where a GPU is.
#
#   scripts/build_torch2.sh [--test] [BUILD_DIR]      # default BUILD_DIR: build-torch2
#
# 1. A virtual environment .venv-torch2/ (never the system Python) with torch==$MARL_TORCH_VERSION
#    (default below; about 5 GB with the CUDA runtime packages it pulls in).
# 2. CMake finds that libtorch through torch.utils.cmake_prefix_path. TORCH_CUDA_ARCH_LIST names
#    the GPU architectures to build for (default "8.0;9.0": A100, H100/H200), so configuring
#    needs no GPU; the CUDA toolkit (nvcc) must be installed.
# 3. Builds everything but the benchmarks; with --test, runs the whole CPU test suite against it
#    (scripts/run_test_executables.py, as scripts/test.sh does).
# The code compiles against both libtorch 1.13 and 2.x (framework/nn/nn.cc guards the one API
# difference it meets, the key of an optimizer's per-parameter state).
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
cd "$(dirname "$0")/.."
run_tests=0
if [[ "${1:-}" == "--test" ]]; then run_tests=1; shift; fi
build="${1:-build-torch2}"
version="${MARL_TORCH_VERSION:-2.15.0}"
venv=.venv-torch2

scripts/install_deps.sh
if [[ ! -x "$venv/bin/python" ]]; then python3 -m venv "$venv"; fi
if ! "$venv/bin/python" -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '$version')" 2> /dev/null; then
  "$venv/bin/pip" install --quiet "torch==$version"
fi
prefix="$("$venv/bin/python" -c 'import torch; print(torch.utils.cmake_prefix_path)' 2> /dev/null)"
echo "build_torch2: libtorch $("$venv/bin/python" -c 'import torch; print(torch.__version__)' 2> /dev/null) from $prefix"
export TORCH_CUDA_ARCH_LIST="${TORCH_CUDA_ARCH_LIST:-8.0;9.0}"
# TorchConfig.cmake looks for its libraries on the system paths before its own folder, where
# Debian's libtorch-dev would win: name the wheel's libraries (CMakeLists.txt checks them).
libraries="$("$venv/bin/python" -c 'import torch, os; print(os.path.join(os.path.dirname(torch.__file__), "lib"))' 2> /dev/null)"
found=()
for name in torch torch_cpu torch_cuda c10 c10_cuda; do
  if [[ -f "$libraries/lib$name.so" ]]; then found+=("-D${name}_LIBRARY=$libraries/lib$name.so"); fi
done
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DMARL_BUILD_TESTS=ON -DMARL_BUILD_BENCHMARKS=OFF \
  -DCMAKE_PREFIX_PATH="$prefix" -DTORCH_LIBRARY="$libraries/libtorch.so" "${found[@]}"
cmake --build "$build" -j"$(nproc)"
if [[ $run_tests -eq 1 ]]; then
  scripts/run_test_executables.py "$build" --jobs "$(nproc)" --timeout 1800
fi
