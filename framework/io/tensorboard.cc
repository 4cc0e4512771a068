#include "framework/io/tensorboard.h"

#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fmt/format.h>

#include "framework/core/error.h"
#include "framework/core/io.h"

namespace marl {
namespace {

// Protocol buffer wire format: varints, 64-bit and 32-bit fixed fields, length-delimited fields.
void put_varint(std::string& out, std::uint64_t value) {
  while (value >= 0x80) {
    out.push_back(static_cast<char>((value & 0x7F) | 0x80));
    value >>= 7;
  }
  out.push_back(static_cast<char>(value));
}
void put_key(std::string& out, int field, int wire_type) { put_varint(out, (static_cast<std::uint64_t>(field) << 3) | wire_type); }
void put_bytes(std::string& out, int field, const std::string& bytes) {
  put_key(out, field, 2);
  put_varint(out, bytes.size());
  out += bytes;
}
template <typename T>
void put_fixed(std::string& out, int field, T value) {
  put_key(out, field, sizeof(T) == 8 ? 1 : 5);
  char raw[sizeof(T)];
  std::memcpy(raw, &value, sizeof(T));
  out.append(raw, sizeof(T));
}

std::string event(double wall_time, std::int64_t step, const std::string& file_version, const std::string& summary) {
  std::string out;
  put_fixed<double>(out, 1, wall_time);
  put_key(out, 2, 0);
  put_varint(out, static_cast<std::uint64_t>(step));
  if (!file_version.empty()) put_bytes(out, 3, file_version);
  if (!summary.empty()) put_bytes(out, 5, summary);
  return out;
}

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::span<const std::uint8_t> as_bytes(const std::string& text) {
  return {reinterpret_cast<const std::uint8_t*>(text.data()), text.size()};
}

// Minimal reader of the same wire format.
struct Cursor {
  const std::string& data;
  std::size_t at = 0;
  bool done() const { return at >= data.size(); }
  std::uint64_t varint() {
    std::uint64_t value = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (at >= data.size()) throw Error("truncated varint");
      const auto byte = static_cast<std::uint8_t>(data[at++]);
      value |= static_cast<std::uint64_t>(byte & 0x7F) << shift;
      if (!(byte & 0x80)) return value;
    }
    throw Error("varint too long");
  }
  std::string bytes() {
    const auto length = varint();
    if (length > data.size() - at) throw Error("truncated field");
    std::string out = data.substr(at, length);
    at += length;
    return out;
  }
  template <typename T>
  T fixed() {
    if (data.size() - at < sizeof(T)) throw Error("truncated fixed field");
    T value;
    std::memcpy(&value, data.data() + at, sizeof(T));
    at += sizeof(T);
    return value;
  }
  void skip(int wire_type) {
    if (wire_type == 0) varint();
    else if (wire_type == 1) fixed<std::uint64_t>();
    else if (wire_type == 2) bytes();
    else if (wire_type == 5) fixed<std::uint32_t>();
    else throw Error("unsupported wire type " + std::to_string(wire_type));
  }
};

}  // namespace

std::uint32_t crc32c(std::span<const std::uint8_t> bytes) {
  static const auto table = [] {
    std::array<std::uint32_t, 256> entries{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0x82F63B78U ^ (c >> 1) : c >> 1;  // reflected Castagnoli
      entries[i] = c;
    }
    return entries;
  }();
  std::uint32_t crc = 0xFFFFFFFFU;
  for (std::uint8_t byte : bytes) crc = table[(crc ^ byte) & 0xFF] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFU;
}

std::uint32_t masked_crc32c(std::span<const std::uint8_t> bytes) {
  const std::uint32_t crc = crc32c(bytes);
  return ((crc >> 15) | (crc << 17)) + 0xA282EAD8U;
}

TensorBoardWriter::TensorBoardWriter(const std::filesystem::path& folder) {
  std::filesystem::create_directories(folder);
  const double wall = now_seconds();
  // A fresh file per writer (a resumed run adds one); the counter keeps names unique.
  for (int attempt = 0;; ++attempt) {
    path_ = folder / (attempt ? fmt::format("events.out.tfevents.{}.marl.{}", static_cast<long long>(wall), attempt)
                              : fmt::format("events.out.tfevents.{}.marl", static_cast<long long>(wall)));
    if (!std::filesystem::exists(path_)) break;
  }
  out_.open(path_, std::ios::binary);
  if (!out_) throw Error("cannot create " + path_.string());
  write_record(event(wall, 0, "brain.Event:2", ""));
  flush();
}

void TensorBoardWriter::write_record(const std::string& data) {
  std::string header(8, '\0');
  const std::uint64_t length = data.size();
  std::memcpy(header.data(), &length, 8);
  const std::uint32_t length_crc = masked_crc32c(as_bytes(header));
  const std::uint32_t data_crc = masked_crc32c(as_bytes(data));
  out_.write(header.data(), 8);
  out_.write(reinterpret_cast<const char*>(&length_crc), 4);
  out_.write(data.data(), static_cast<std::streamsize>(data.size()));
  out_.write(reinterpret_cast<const char*>(&data_crc), 4);
  if (!out_) throw Error("cannot write " + path_.string());
}

void TensorBoardWriter::write_scalars(std::int64_t step, const std::map<std::string, double>& values) {
  std::string summary;
  for (const auto& [tag, value] : values) {
    if (std::isnan(value)) continue;
    std::string entry;
    put_bytes(entry, 1, tag);
    put_fixed<float>(entry, 2, static_cast<float>(value));
    put_bytes(summary, 1, entry);
  }
  if (summary.empty()) return;
  write_record(event(now_seconds(), step, "", summary));
}

void TensorBoardWriter::write_session_start(std::int64_t step) {
  std::string session_log;
  put_key(session_log, 1, 0);
  put_varint(session_log, 1);  // SessionLog.START
  std::string data = event(now_seconds(), step, "", "");
  put_bytes(data, 6, session_log);
  write_record(data);
}

void TensorBoardWriter::flush() { out_.flush(); }

std::vector<TensorBoardScalar> read_tensorboard_scalars(const std::filesystem::path& path) {
  return read_tensorboard_events(path).scalars;
}

TensorBoardEvents read_tensorboard_events(const std::filesystem::path& path) {
  const std::string contents = read_text_file(path);
  TensorBoardEvents events;
  std::vector<TensorBoardScalar>& scalars = events.scalars;
  std::size_t at = 0;
  for (int record = 0; at < contents.size(); ++record) {
    const std::string where = fmt::format("{}: record {}", path.string(), record);
    if (contents.size() - at < 12) throw Error(where + ": truncated header");
    const std::string header = contents.substr(at, 8);
    std::uint64_t length;
    std::uint32_t length_crc;
    std::memcpy(&length, header.data(), 8);
    std::memcpy(&length_crc, contents.data() + at + 8, 4);
    if (masked_crc32c(as_bytes(header)) != length_crc) throw Error(where + ": length checksum mismatch");
    if (contents.size() - at - 12 < length + 4) throw Error(where + ": truncated data");
    const std::string data = contents.substr(at + 12, length);
    std::uint32_t data_crc;
    std::memcpy(&data_crc, contents.data() + at + 12 + length, 4);
    if (masked_crc32c(as_bytes(data)) != data_crc) throw Error(where + ": data checksum mismatch");
    at += 12 + length + 4;
    try {
      Cursor cursor{data};
      std::int64_t step = 0;
      bool session_start = false;
      std::vector<std::pair<std::string, float>> values;
      while (!cursor.done()) {
        const auto key = cursor.varint();
        const int field = static_cast<int>(key >> 3), wire = static_cast<int>(key & 7);
        if (field == 2 && wire == 0) {
          step = static_cast<std::int64_t>(cursor.varint());
        } else if (field == 5 && wire == 2) {
          const std::string summary = cursor.bytes();
          Cursor values_cursor{summary};
          while (!values_cursor.done()) {
            const auto value_key = values_cursor.varint();
            if ((value_key >> 3) != 1 || (value_key & 7) != 2) {
              values_cursor.skip(static_cast<int>(value_key & 7));
              continue;
            }
            const std::string entry = values_cursor.bytes();
            Cursor entry_cursor{entry};
            std::pair<std::string, float> value;
            while (!entry_cursor.done()) {
              const auto entry_key = entry_cursor.varint();
              if (entry_key == ((1u << 3) | 2)) value.first = entry_cursor.bytes();
              else if (entry_key == ((2u << 3) | 5)) value.second = entry_cursor.fixed<float>();
              else entry_cursor.skip(static_cast<int>(entry_key & 7));
            }
            values.push_back(value);
          }
        } else if (field == 6 && wire == 2) {
          const std::string session_log = cursor.bytes();
          Cursor status_cursor{session_log};
          while (!status_cursor.done()) {
            const auto status_key = status_cursor.varint();
            if (status_key == ((1u << 3) | 0)) session_start = status_cursor.varint() == 1;
            else status_cursor.skip(static_cast<int>(status_key & 7));
          }
        } else {
          cursor.skip(wire);
        }
      }
      for (auto& [tag, value] : values) scalars.push_back({step, tag, value});
      if (session_start) events.session_starts.push_back(step);
    } catch (const Error& error) {
      throw Error(where + ": malformed event: " + error.what());
    }
  }
  return events;
}

}  // namespace marl
