#pragma once
// Shared by the libFuzzer targets (one per parser of user input, tests/fuzz/README.md).
//
// The contract every target checks: an input is either accepted or refused with marl::Error (a
// clear message). Any other exception escapes LLVMFuzzerTestOneInput and aborts, and so does
// a sanitizer report or a broken property (check()): libFuzzer records each as a crash.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "framework/core/error.h"

namespace marl::fuzz {

// A scratch folder of this process (in /dev/shm, or the system temp dir), removed at exit.
const std::filesystem::path& scratch_dir();

// Writes `bytes` to `path` (creating its folder), replacing what was there.
void write_file(const std::filesystem::path& path, std::string_view bytes);

// Splits a multi-file input at lines that are exactly "%%": part i is file i of the input.
// Returns at most `max_parts` parts (the last one keeps any further separators).
std::vector<std::string> split_parts(std::string_view input, std::size_t max_parts);

// The lines of `text` (without their newline).
std::vector<std::string> split_lines(std::string_view text);

// Runs `body`; marl::Error is a clear refusal and returns false, success returns true.
template <typename Body>
bool accepted(Body&& body) {
  try {
    body();
    return true;
  } catch (const marl::Error&) {
    return false;
  }
}

// A property every accepted input must have: prints `what` and aborts when it does not hold.
void check(bool holds, const std::string& what);

inline std::string_view as_text(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

}  // namespace marl::fuzz
