#include "framework/core/compute_threads.h"

#include <dlfcn.h>
#include <malloc.h>
#include <sched.h>

#include <algorithm>
#include <mutex>
#include <string>
#include <thread>

#include "framework/core/error.h"

namespace marl {
namespace {

struct ComputeThreadsState {
  std::mutex mutex;
  ComputeThreadsBackend backend;
  int threads = 1;
};

ComputeThreadsState& state() {
  static ComputeThreadsState instance;
  return instance;
}

}  // namespace

void install_compute_threads_backend(ComputeThreadsBackend backend) {
  std::lock_guard lock(state().mutex);
  state().backend = std::move(backend);
}

void set_compute_threads(int threads) {
  if (threads < 1) throw Error("compute threads must be >= 1, got " + std::to_string(threads));
  std::lock_guard lock(state().mutex);
  state().threads = threads;
  if (state().backend.set) state().backend.set(threads);
}

int compute_threads() {
  std::lock_guard lock(state().mutex);
  return state().backend.get ? state().backend.get() : state().threads;
}

BlasKernels blas_kernels() {
  // Looked up in the loaded libraries: the core does not link a BLAS, libtorch and the native
  // kernels load OpenBLAS as libblas.so.3.
  using Text = char* (*)();
  BlasKernels kernels;
  if (auto config = reinterpret_cast<Text>(dlsym(RTLD_DEFAULT, "openblas_get_config")))
    if (const char* text = config()) kernels.library = text;
  if (auto core = reinterpret_cast<Text>(dlsym(RTLD_DEFAULT, "openblas_get_corename")))
    if (const char* text = core()) kernels.core = text;
  using ConstText = const char* (*)();
  if (auto target = reinterpret_cast<ConstText>(dlsym(RTLD_DEFAULT, "marl_libxsmm_target")))
    if (const char* text = target()) kernels.libxsmm_target = text;
  return kernels;
}

int usable_cores() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (::sched_getaffinity(0, sizeof(set), &set) == 0 && CPU_COUNT(&set) > 0) return CPU_COUNT(&set);
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

bool tune_malloc_for_tensors() {
  // Setting M_MMAP_THRESHOLD also turns off glibc's dynamic threshold adjustment.
  const bool mmap_ok = mallopt(M_MMAP_THRESHOLD, 32 * 1024 * 1024) == 1;
  const bool trim_ok = mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024) == 1;
  return mmap_ok && trim_ok;
}

}  // namespace marl
