#pragma once
// TensorBoard event files (scalars), written without TensorFlow: each record is
//   uint64 length | uint32 masked_crc32c(length) | data | uint32 masked_crc32c(data)
// where data is a serialised tensorflow.Event protocol buffer (wall_time = 1, step = 2,
// file_version = 3, summary = 5 { repeated value = 1 { tag = 1, simple_value = 2 } },
// session_log = 6 { status = 1 }),
// and masked_crc(c) = ((c >> 15) | (c << 17)) + 0xa282ead8 with CRC-32C (Castagnoli).
// `tensorboard --logdir runs` then shows the training curves of every run.

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <span>
#include <string>
#include <vector>

namespace marl {

std::uint32_t crc32c(std::span<const std::uint8_t> bytes);
std::uint32_t masked_crc32c(std::span<const std::uint8_t> bytes);

class TensorBoardWriter {
 public:
  // Opens a new event file "events.out.tfevents.<seconds>.marl" in `folder` (created).
  explicit TensorBoardWriter(const std::filesystem::path& folder);
  // One event holding every (tag, value) pair at `step`. NaN values are skipped.
  void write_scalars(std::int64_t step, const std::map<std::string, double>& values);
  // A SessionLog START event at `step`: TensorBoard then drops the events of earlier files from
  // `step` on. A resumed run writes one at the first episode after its checkpoint, so the
  // episodes that the killed invocation logged past it are not shown twice.
  void write_session_start(std::int64_t step);
  void flush();
  const std::filesystem::path& path() const { return path_; }

 private:
  void write_record(const std::string& data);
  std::filesystem::path path_;
  std::ofstream out_;
};

// Reading event files back (tests, tools): every scalar of every event.
struct TensorBoardScalar {
  std::int64_t step = 0;
  std::string tag;
  float value = 0;
};
struct TensorBoardEvents {
  std::vector<TensorBoardScalar> scalars;
  std::vector<std::int64_t> session_starts;  // steps of the SessionLog START events
};
// Throws marl::Error on a bad length or data checksum, naming the file and record.
TensorBoardEvents read_tensorboard_events(const std::filesystem::path& path);
std::vector<TensorBoardScalar> read_tensorboard_scalars(const std::filesystem::path& path);

}  // namespace marl
