#pragma once
// Process-wide runtime settings for libtorch on the CPU, implemented in the torch translation
// unit of framework/nn. The framework core (the trainer, the CLI) does not call these: it calls
// framework/core/compute_threads.h, for which nn.cc installs set_torch_threads as the backend.

#include "framework/core/compute_threads.h"

namespace marl::nn {

// Sets the number of intra-op threads (>= 1) that one torch operation may use.
// Debian's libtorch runs these on OpenMP (libgomp), whose idle threads spin by default. When the
// cores are shared with other work, a 2-thread training step of a small network then waits for
// a core at every barrier: in bench_batched_mlp it took ~500 ms instead of ~5 ms. Run with
// OMP_WAIT_POLICY=PASSIVE in the environment (libgomp reads it at load time, so it cannot be
// set from here) or with 1 thread on a busy machine.
void set_torch_threads(int threads);
// The current number of intra-op threads.
int torch_threads();

// Torch-free process settings, kept here under their old names (framework/core/compute_threads.h).
using marl::tune_malloc_for_tensors;
using marl::usable_cores;

}  // namespace marl::nn
