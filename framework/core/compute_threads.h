#pragma once
// Compute threads and memory settings of the numerical libraries the learners use, for code that
// links none of them (the trainer, the CLI, sweeps). The framework core (libmarl_core.so) is
// torch-free, so that the Python bindings and scenario plugins can load it without libtorch:
// libtorch's component (framework/nn/nn.cc) installs the thread backend when libmarl.so loads.

#include <functional>
#include <string>

namespace marl {

// Sets how many threads (>= 1) one tensor operation may use: libtorch's intra-op pool, which
// the native kernels' OpenMP regions share (framework/nn/threads.h says why OMP_WAIT_POLICY
// matters). marl::Error for threads < 1. Without a backend (no learner library loaded) only the
// number is kept.
void set_compute_threads(int threads);
// The current number of compute threads (the backend's, or the number last set; 1 at start).
int compute_threads();

// Installed once by the library that owns the thread pool.
struct ComputeThreadsBackend {
  std::function<void(int)> set;
  std::function<int()> get;
};
void install_compute_threads_backend(ComputeThreadsBackend backend);

// The cores this process may run on (its CPU affinity; the hardware's threads if unknown).
int usable_cores();

// The BLAS the process runs its products with, as OpenBLAS names it: openblas_get_config()
// ("OpenBLAS 0.3.21 DYNAMIC_ARCH ...") and openblas_get_corename(), the kernels it chose for this
// CPU at load time ("Haswell", "SkylakeX"; OPENBLAS_CORETYPE overrides the choice). Training
// results depend on them: two kernel sets sum in other orders, and the rounding grows into other
// policies over a run (docs/reproducing.md, "Which BLAS kernels"). Empty strings when no
// OpenBLAS is loaded (another BLAS, or no learner library).
struct BlasKernels {
  std::string library;
  std::string core;
  std::string libxsmm_target;  // the native backend's generated kernels' instruction set; "" without libxsmm
};
BlasKernels blas_kernels();

// Makes glibc's malloc keep freed tensor memory for reuse instead of returning it to the OS.
// By default glibc serves blocks above its mmap threshold (128 KiB at start) with mmap and
// unmaps them on free, so every temporary of a training step (a [4, 256, 128] float
// activation is 512 KiB) page-faults in freshly zeroed pages; in bench_batched_mlp that made a
// batched backward pass 2-4x slower than it is with this setting. Raises the mmap threshold
// to 32 MiB (glibc's maximum) and the trim threshold to 1 GiB. Process-wide: call once at
// startup, before the first tensors are created. Returns false if glibc refused a setting.
bool tune_malloc_for_tensors();

}  // namespace marl
