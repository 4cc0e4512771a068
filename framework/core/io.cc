#include "framework/core/io.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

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

// Testing hook for fault-injection tests (docs/reliability.md), off unless the environment sets
// MARL_FAULT_KILL_ON_WRITE=N: the N-th atomic write of this process (counting only paths that
// contain MARL_FAULT_KILL_MATCHING, when set) writes the first MARL_FAULT_KILL_AFTER_BYTES
// bytes (default: half; clipped to the file's size) of its temporary file, then the process
// raises SIGKILL, as if killed in the middle of writing that file. The variables are read once;
// when the hook is off a write costs one test of a constant flag.
struct FaultKillPlan {
  bool enabled = false;
  long write_number = 0;         // 1-based, among the matching writes
  std::string matching;          // "" = every path
  long long after_bytes = -1;    // -1 = half the file
};

long long parse_fault_variable(const char* name, long long minimum) {
  const char* text = std::getenv(name);
  char* end = nullptr;
  errno = 0;
  const long long value = std::strtoll(text, &end, 10);
  if (errno != 0 || end == text || *end != '\0' || value < minimum)
    throw Error(std::string(name) + " (fault-injection testing hook): expected an integer >= " +
                std::to_string(minimum) + ", got '" + text + "'");
  return value;
}

FaultKillPlan read_fault_kill_plan() {
  FaultKillPlan plan;
  if (std::getenv("MARL_FAULT_KILL_ON_WRITE") == nullptr) return plan;
  plan.enabled = true;
  plan.write_number = static_cast<long>(parse_fault_variable("MARL_FAULT_KILL_ON_WRITE", 1));
  if (const char* matching = std::getenv("MARL_FAULT_KILL_MATCHING")) plan.matching = matching;
  if (std::getenv("MARL_FAULT_KILL_AFTER_BYTES") != nullptr)
    plan.after_bytes = parse_fault_variable("MARL_FAULT_KILL_AFTER_BYTES", 0);
  return plan;
}

const FaultKillPlan& fault_kill_plan() {
  static const FaultKillPlan plan = read_fault_kill_plan();
  return plan;
}

// The number of bytes after which this write is to be killed, or -1 (not this write).
long long fault_kill_point(const std::filesystem::path& path, std::size_t size) {
  const FaultKillPlan& plan = fault_kill_plan();
  if (!plan.enabled) return -1;
  if (!plan.matching.empty() && path.string().find(plan.matching) == std::string::npos) return -1;
  static std::atomic<long> matching_writes{0};
  if (matching_writes.fetch_add(1) + 1 != plan.write_number) return -1;
  const long long whole = static_cast<long long>(size);
  return plan.after_bytes < 0 ? whole / 2 : std::min(plan.after_bytes, whole);
}

// Testing hook for the full-disk test (docs/reliability.md), off unless the environment sets
// MARL_FAULT_ENOSPC_ON_WRITE=N: from the N-th atomic write of this process on (counting only
// paths that contain MARL_FAULT_ENOSPC_MATCHING, when set), every such write fails as on a full
// disk: half its temporary file is written, then the write reports ENOSPC ("No space left on
// device") and the temporary file is removed, as a real failed write is. The disk stays full for
// the rest of the process, as a real one does until space is freed.
bool disk_full_for(const std::filesystem::path& path) {
  static const long from_write = std::getenv("MARL_FAULT_ENOSPC_ON_WRITE") != nullptr
                                     ? static_cast<long>(parse_fault_variable("MARL_FAULT_ENOSPC_ON_WRITE", 1))
                                     : 0;
  if (from_write == 0) return false;
  static const std::string matching =
      std::getenv("MARL_FAULT_ENOSPC_MATCHING") != nullptr ? std::getenv("MARL_FAULT_ENOSPC_MATCHING") : "";
  if (!matching.empty() && path.string().find(matching) == std::string::npos) return false;
  static std::atomic<long> matching_writes{0};
  return matching_writes.fetch_add(1) + 1 >= from_write;
}

}  // namespace

void write_file_atomically(const std::filesystem::path& path, std::span<const std::uint8_t> contents) {
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  const long long kill_after_bytes = fault_kill_point(path, contents.size());
  const std::filesystem::path temporary =
      path.string() + ".tmp." + std::to_string(static_cast<long>(::getpid()));
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw Error("cannot create " + temporary.string() + ": " + std::strerror(errno));
  try {
    if (disk_full_for(path)) {
      write_all(fd, contents.data(), contents.size() / 2, temporary);
      throw Error("cannot write " + temporary.string() + ": " + std::strerror(ENOSPC));
    }
    if (kill_after_bytes >= 0) {
      write_all(fd, contents.data(), static_cast<std::size_t>(kill_after_bytes), temporary);
      ::fsync(fd);  // the partial file reaches the disk, as a real crash could leave it
      ::raise(SIGKILL);
    }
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

namespace {
// The pid of "<name>.tmp.<pid>", or -1 when `filename` is not a temporary of write_file_atomically.
long temporary_owner(const std::string& filename) {
  const std::size_t marker = filename.rfind(".tmp.");
  if (marker == std::string::npos || marker == 0) return -1;
  const std::string digits = filename.substr(marker + 5);
  if (digits.empty() || digits.size() > 9 ||
      !std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; }))
    return -1;
  return std::stol(digits);
}

bool abandoned(long owner) {
  if (owner == static_cast<long>(::getpid())) return true;
  return ::kill(static_cast<pid_t>(owner), 0) != 0 && errno == ESRCH;
}

template <typename Iterator>
std::size_t remove_abandoned(Iterator entries) {
  std::vector<std::filesystem::path> doomed;
  for (const auto& entry : entries) {
    if (!entry.is_regular_file()) continue;
    const long owner = temporary_owner(entry.path().filename().string());
    if (owner > 0 && abandoned(owner)) doomed.push_back(entry.path());
  }
  std::size_t removed = 0;
  for (const auto& path : doomed) {
    std::error_code ignored;  // another resumer may have removed it first
    if (std::filesystem::remove(path, ignored)) ++removed;
  }
  return removed;
}
}  // namespace

std::size_t remove_abandoned_temporaries(const std::filesystem::path& dir, bool recursive) {
  if (!std::filesystem::is_directory(dir)) return 0;
  if (recursive) return remove_abandoned(std::filesystem::recursive_directory_iterator(dir));
  return remove_abandoned(std::filesystem::directory_iterator(dir));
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
  // zlib's CRC-32 (the IEEE 802.3 polynomial, as every version of the checkpoint format) runs
  // at several GB/s; a checkpoint holds the whole replay, tens of megabytes.
  return static_cast<std::uint32_t>(::crc32_z(::crc32_z(0L, Z_NULL, 0), bytes.data(), bytes.size()));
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

std::vector<std::uint8_t> read_archive_file(const std::filesystem::path& path, std::uint32_t* version_read) {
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
  if (version < kOldestReadableArchiveVersion || version > kArchiveFormatVersion)
    throw Error(what + ": checkpoint format version " + std::to_string(version) +
                " is not supported (this build reads versions " + std::to_string(kOldestReadableArchiveVersion) +
                " to " + std::to_string(kArchiveFormatVersion) + ")");
  if (size != bytes.size() - kHeaderBytes)
    throw Error(what + ": checkpoint is truncated or padded (header says " + std::to_string(size) +
                " payload bytes, file has " + std::to_string(bytes.size() - kHeaderBytes) + ")");
  const auto payload = bytes.subspan(kHeaderBytes);
  if (crc32(payload) != checksum) throw Error(what + ": checkpoint checksum mismatch (file is corrupted)");
  if (version_read != nullptr) *version_read = version;
  return std::vector<std::uint8_t>(payload.begin(), payload.end());
}

}  // namespace marl
