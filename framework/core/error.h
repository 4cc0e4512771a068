#pragma once
// The one exception type users see. Its message is complete on its own (which file, key, line
// or slot, and what is allowed), so the CLI prints it as it is and exits non-zero.

#include <stdexcept>
#include <string>

namespace marl {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// An action the environment's mask forbids, or an index outside the action space.
class IllegalActionError : public Error {
 public:
  using Error::Error;
};

}  // namespace marl
