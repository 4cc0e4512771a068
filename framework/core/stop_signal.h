#pragma once
// SIGINT and SIGTERM as a request to stop cleanly. Once install_stop_handlers() has run, the
// first such signal only records itself: the trainer finishes the episode in progress, writes a
// checkpoint and its files and returns, and the command exits with 128 + the signal (130, 143)
// and says how to resume. A second signal stops the process at once (the default action), for a
// user who does not want to wait.

namespace marl {

// Installs the handlers (idempotent). Commands that train call it; library users who want
// signals to stop a Trainer cleanly may too.
void install_stop_handlers();

// The signal that asked to stop (SIGINT or SIGTERM), or 0.
int stop_requested();

// Records a stop request as the handler does (for tests, and for code that stops on its own
// terms); 0 clears it.
void request_stop(int signal_number);

// "SIGINT", "SIGTERM", or "a signal" (the handler is installed for those two only).
const char* stop_signal_name(int signal_number);

}  // namespace marl
