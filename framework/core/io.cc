#include "framework/core/io.h"

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "framework/core/archive.h"
#include "framework/core/error.h"

namespace marl {
namespace {

void write_all(int fd, const std::uint8_t* data, std::size_t size, const std::filesystem::path& path) {
  while (size > 0) {
    const ssize_t written = ::write(fd, data, size);
    if (written < 0) {
      if (errno == EINTR) continue;
      throw Error("cannot write " + path.string() + ": " + std::strerror(errno));
    }
    data += written;
    size -= static_cast<std::size_t>(written);
  }
}

}  // namespace

void write_file_atomically(const std::filesystem::path& path, std::span<const std::uint8_t> contents) {
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  const std::filesystem::path temporary =
      path.string() + ".tmp." + std::to_string(static_cast<long>(::getpid()));
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw Error("cannot create " + temporary.string() + ": " + std::strerror(errno));
  try {
    write_all(fd, contents.data(), contents.size(), temporary);
    if (::fsync(fd) != 0) throw Error("cannot flush " + temporary.string() + ": " + std::strerror(errno));
  } catch (...) {
    ::close(fd);
    ::unlink(temporary.c_str());
    throw;
  }
  ::close(fd);
  if (::rename(temporary.c_str(), path.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    ::unlink(temporary.c_str());
    throw Error("cannot rename " + temporary.string() + " to " + path.string() + ": " + reason);
  }
}

void write_file_atomically(const std::filesystem::path& path, std::string_view contents) {
  write_file_atomically(path, std::span<const std::uint8_t>(
                                  reinterpret_cast<const std::uint8_t*>(contents.data()), contents.size()));
}

std::string read_text_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("cannot open " + path.string() + ": " + std::strerror(errno));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) throw Error("cannot read " + path.string());
  return buffer.str();
}

std::uint32_t crc32(std::span<const std::uint8_t> bytes) {
  static const auto table = [] {
    std::array<std::uint32_t, 256> entries{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320U ^ (c >> 1) : c >> 1;
      entries[i] = c;
    }
    return entries;
  }();
  std::uint32_t crc = 0xFFFFFFFFU;
  for (std::uint8_t byte : bytes) crc = table[(crc ^ byte) & 0xFF] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFU;
}

namespace {
constexpr char kMagic[8] = {'M', 'A', 'R', 'L', 'C', 'K', 'P', 'T'};
constexpr std::size_t kHeaderBytes = 8 + 4 + 8 + 4;
}  // namespace

void write_archive_file(const std::filesystem::path& path, std::span<const std::uint8_t> payload) {
  BinaryWriter header;
  for (char c : kMagic) header.write(c);
  header.write<std::uint32_t>(kArchiveFormatVersion);
  header.write<std::uint64_t>(payload.size());
  header.write<std::uint32_t>(crc32(payload));
  std::vector<std::uint8_t> file = header.take();
  file.insert(file.end(), payload.begin(), payload.end());
  write_file_atomically(path, std::span<const std::uint8_t>(file));
}

std::vector<std::uint8_t> read_archive_file(const std::filesystem::path& path) {
  const std::string contents = read_text_file(path);
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(contents.data()),
                                            contents.size());
  const std::string what = path.string();
  if (bytes.size() < kHeaderBytes)
    throw Error(what + ": not a marl checkpoint (only " + std::to_string(bytes.size()) + " bytes)");
  if (std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
    throw Error(what + ": not a marl checkpoint (bad magic word)");
  BinaryReader header(bytes.subspan(8, kHeaderBytes - 8), what);
  const auto version = header.read<std::uint32_t>();
  const auto size = header.read<std::uint64_t>();
  const auto checksum = header.read<std::uint32_t>();
  if (version != kArchiveFormatVersion)
    throw Error(what + ": checkpoint format version " + std::to_string(version) +
                " is not supported (this build reads version " + std::to_string(kArchiveFormatVersion) + ")");
  if (size != bytes.size() - kHeaderBytes)
    throw Error(what + ": checkpoint is truncated or padded (header says " + std::to_string(size) +
                " payload bytes, file has " + std::to_string(bytes.size() - kHeaderBytes) + ")");
  const auto payload = bytes.subspan(kHeaderBytes);
  if (crc32(payload) != checksum) throw Error(what + ": checkpoint checksum mismatch (file is corrupted)");
  return std::vector<std::uint8_t>(payload.begin(), payload.end());
}

}  // namespace marl
