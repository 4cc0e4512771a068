#include "framework/core/stop_signal.h"

#include <signal.h>

#include <atomic>
#include <cstring>

namespace marl {
namespace {

std::atomic<int> requested{0};

void on_stop_signal(int signal_number) {
  int none = 0;
  if (!requested.compare_exchange_strong(none, signal_number)) {
    // The second signal: the default action (terminate) at once.
    ::signal(signal_number, SIG_DFL);
    ::raise(signal_number);
  }
}

}  // namespace

void install_stop_handlers() {
  struct sigaction action;
  std::memset(&action, 0, sizeof action);
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // system calls in progress go on; the trainer polls the flag
  ::sigaction(SIGINT, &action, nullptr);
  ::sigaction(SIGTERM, &action, nullptr);
}

int stop_requested() { return requested.load(std::memory_order_relaxed); }

void request_stop(int signal_number) { requested.store(signal_number); }

const char* stop_signal_name(int signal_number) {
  switch (signal_number) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    default: return "a signal";
  }
}

}  // namespace marl
