#pragma once
// Process-wide runtime settings for libtorch on the CPU, for code that does not include torch
// (the trainer, the CLI). Implemented in the torch translation unit of framework/nn.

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

// The cores this process may run on (its CPU affinity; the hardware's threads if unknown).
int usable_cores();

// Makes glibc's malloc keep freed tensor memory for reuse instead of returning it to the OS.
// By default glibc serves blocks above its mmap threshold (128 KiB at start) with mmap and
// unmaps them on free, so every temporary of a training step (a [4, 256, 128] float
// activation is 512 KiB) page-faults in freshly zeroed pages; in bench_batched_mlp that made a
// batched backward pass 2-4x slower than it is with this setting. Raises the mmap threshold
// to 32 MiB (glibc's maximum) and the trim threshold to 1 GiB. Process-wide: call once at
// startup, before the first tensors are created. Returns false if glibc refused a setting.
bool tune_malloc_for_tensors();

}  // namespace marl::nn
