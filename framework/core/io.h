#pragma once
// File output helpers. Everything marl writes goes through write_file_atomically, so a reader
// (or a resumed run) never sees a half-written file.

#include <filesystem>
#include <span>
#include <string>
#include <string_view>

namespace marl {

// Writes to "<path>.tmp.<pid>", flushes it to disk, then renames it over `path`.
// Testing hook: MARL_FAULT_KILL_ON_WRITE=N (with optional MARL_FAULT_KILL_MATCHING and
// MARL_FAULT_KILL_AFTER_BYTES) SIGKILLs the process in the middle of its N-th write (io.cc,
// docs/reliability.md).
void write_file_atomically(const std::filesystem::path& path, std::string_view contents);
void write_file_atomically(const std::filesystem::path& path, std::span<const std::uint8_t> contents);

// Removes the temporary files ("<name>.tmp.<pid>") that interrupted atomic writes left under
// `dir` (and its subfolders when `recursive`): those of this process, which is not writing any
// while it calls this, and those of processes that no longer run. Returns how many it removed.
// A resumed run or sweep calls it, so that killed runs leave no litter behind.
std::size_t remove_abandoned_temporaries(const std::filesystem::path& dir, bool recursive);

// Reads a whole file; throws marl::Error naming the file when it cannot be read.
std::string read_text_file(const std::filesystem::path& path);

}  // namespace marl
