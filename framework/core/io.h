#pragma once
// File output helpers. Everything marl writes goes through write_file_atomically, so a reader
// (or a resumed run) never sees a half-written file.

#include <filesystem>
#include <span>
#include <string>
#include <string_view>

namespace marl {

// Writes to "<path>.tmp.<pid>", flushes it to disk, then renames it over `path`.
void write_file_atomically(const std::filesystem::path& path, std::string_view contents);
void write_file_atomically(const std::filesystem::path& path, std::span<const std::uint8_t> contents);

// Reads a whole file; throws marl::Error naming the file when it cannot be read.
std::string read_text_file(const std::filesystem::path& path);

}  // namespace marl
