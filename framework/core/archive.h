#pragma once
// A small binary archive for checkpoints: a writer that appends plain values, vectors and
// strings to a byte buffer, and a reader that checks every read against the buffer's end, so
// a truncated or corrupted file is refused with a clear error instead of loading garbage.
// Files carry a magic word, a format version, the payload size and a CRC-32 of the payload.

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "framework/core/error.h"
#include "framework/core/rng.h"

namespace marl {

class BinaryWriter {
 public:
  template <typename T>
    requires std::is_trivially_copyable_v<T>
  void write(const T& value) {
    const auto* bytes = reinterpret_cast<const std::uint8_t*>(&value);
    buffer_.insert(buffer_.end(), bytes, bytes + sizeof(T));
  }
  template <typename T>
    requires std::is_trivially_copyable_v<T>
  void write_span(std::span<const T> values) {
    write<std::uint64_t>(values.size());
    const auto* bytes = reinterpret_cast<const std::uint8_t*>(values.data());
    buffer_.insert(buffer_.end(), bytes, bytes + values.size_bytes());
  }
  template <typename T>
  void write_vector(const std::vector<T>& values) {
    write_span(std::span<const T>(values));
  }
  void write_string(std::string_view text) {
    write_span(std::span<const char>(text.data(), text.size()));
  }
  // A named section marker; the reader checks it, which catches files written by another
  // version of a component.
  void write_tag(std::string_view tag) { write_string(tag); }

  // Room for `bytes` more without reallocating: a writer of a large block (the replay) asks
  // once, rather than letting the buffer grow by doubling and copying what it holds.
  void reserve_more(std::size_t bytes) { buffer_.reserve(buffer_.size() + bytes); }

  const std::vector<std::uint8_t>& bytes() const { return buffer_; }
  std::vector<std::uint8_t> take() { return std::move(buffer_); }

 private:
  std::vector<std::uint8_t> buffer_;
};

class BinaryReader {
 public:
  // `what` names the source (a file path) in error messages.
  BinaryReader(std::span<const std::uint8_t> bytes, std::string what)
      : bytes_(bytes), what_(std::move(what)) {}

  template <typename T>
    requires std::is_trivially_copyable_v<T>
  T read() {
    require(sizeof(T));
    T value;
    std::memcpy(&value, bytes_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return value;
  }
  template <typename T>
    requires std::is_trivially_copyable_v<T>
  std::vector<T> read_vector() {
    const auto count = read<std::uint64_t>();
    if (count > (bytes_.size() - offset_) / (sizeof(T) == 0 ? 1 : sizeof(T)))
      fail("a vector of " + std::to_string(count) + " elements does not fit in the remaining " +
           std::to_string(bytes_.size() - offset_) + " bytes");
    std::vector<T> values(count);
    // An empty vector's data() may be null, which memcpy must not get even for 0 bytes.
    if (count > 0) std::memcpy(values.data(), bytes_.data() + offset_, count * sizeof(T));
    offset_ += count * sizeof(T);
    return values;
  }
  // Reads a vector that must have exactly `expected` elements.
  template <typename T>
  std::vector<T> read_vector(std::size_t expected, std::string_view name) {
    auto values = read_vector<T>();
    if (values.size() != expected)
      fail(std::string(name) + " has " + std::to_string(values.size()) + " elements, expected " +
           std::to_string(expected));
    return values;
  }
  std::string read_string() {
    auto chars = read_vector<char>();
    return std::string(chars.begin(), chars.end());
  }
  void expect_tag(std::string_view tag) {
    const std::string found = read_string();
    if (found != tag) fail("expected section '" + std::string(tag) + "', found '" + found + "'");
  }
  bool at_end() const { return offset_ == bytes_.size(); }
  std::size_t position() const { return offset_; }  // bytes read so far
  void expect_end() const {
    if (!at_end())
      fail(std::to_string(bytes_.size() - offset_) + " unexpected bytes after the last section");
  }
  [[noreturn]] void fail(const std::string& problem) const {
    throw Error(what_ + ": corrupted or incompatible checkpoint data at byte " +
                std::to_string(offset_) + ": " + problem);
  }

 private:
  void require(std::size_t count) const {
    if (bytes_.size() - offset_ < count)
      fail("truncated (needs " + std::to_string(count) + " more bytes, " +
           std::to_string(bytes_.size() - offset_) + " left)");
  }

  std::span<const std::uint8_t> bytes_;
  std::size_t offset_ = 0;
  std::string what_;
};

// CRC-32 (IEEE 802.3 polynomial) of a byte range.
std::uint32_t crc32(std::span<const std::uint8_t> bytes);

// Writes `payload` to `path` atomically (temporary file, fsync, rename) inside a framed file:
// magic "MARLCKPT", format version, payload size, CRC-32, payload.
void write_archive_file(const std::filesystem::path& path, std::span<const std::uint8_t> payload);
// Reads a file written by write_archive_file, checking magic, version, size and checksum. Any
// version from kOldestReadableArchiveVersion to kArchiveFormatVersion is accepted; `version`
// (when given) receives the file's, for readers of sections that changed.
std::vector<std::uint8_t> read_archive_file(const std::filesystem::path& path, std::uint32_t* version = nullptr);

// The format history (the trainer's section, framework/train/trainer.cc, reads each):
//   2: the trainer section also holds the latest evaluation summary;
//   3: ... and the final evaluation's act() latency (summary.json "inference").
inline constexpr std::uint32_t kArchiveFormatVersion = 3;
inline constexpr std::uint32_t kOldestReadableArchiveVersion = 2;

// A generator's full state, for checkpoints.
inline void write_rng_state(BinaryWriter& out, const Rng::State& state) {
  for (auto word : state.words) out.write(word);
  out.write<std::uint8_t>(state.has_spare_normal ? 1 : 0);
  out.write(state.spare_normal);
}
inline Rng::State read_rng_state(BinaryReader& in) {
  Rng::State state;
  for (auto& word : state.words) word = in.read<std::uint64_t>();
  state.has_spare_normal = in.read<std::uint8_t>() != 0;
  state.spare_normal = in.read<double>();
  return state;
}

}  // namespace marl
