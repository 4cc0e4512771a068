#include <unistd.h>

#include <cstdlib>

#include "framework/cli/commands.h"
#include "framework/core/compute_threads.h"

int main(int argc, char** argv) {
  // libtorch's OpenMP runtime reads OMP_WAIT_POLICY when it is loaded, before main(); its
  // default (spinning idle threads) makes multi-threaded tensor work crawl when the cores are
  // shared. Re-execute once with the passive policy unless the user chose one.
  if (std::getenv("OMP_WAIT_POLICY") == nullptr) {
    ::setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    ::execv("/proc/self/exe", argv);  // returns only on failure: carry on as we are
  }
  marl::tune_malloc_for_tensors();
  return marl::cli::main(argc, argv);
}
