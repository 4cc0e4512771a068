// TensorBoard event files: CRC-32C against its published check value, record framing and the
// scalar values read back.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <numeric>

#include "framework/core/io.h"
#include "framework/io/tensorboard.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

std::span<const std::uint8_t> bytes_of(const std::string& text) {
  return {reinterpret_cast<const std::uint8_t*>(text.data()), text.size()};
}

TEST(TensorBoard, Crc32cCheckValueAndMask) {
  // The CRC-32C check value of "123456789" (RFC 3720, appendix B.4).
  EXPECT_EQ(crc32c(bytes_of("123456789")), 0xE3069283u);
  const std::uint32_t crc = 0xE3069283u;
  EXPECT_EQ(masked_crc32c(bytes_of("123456789")), ((crc >> 15) | (crc << 17)) + 0xA282EAD8u);
  EXPECT_EQ(crc32c(bytes_of("")), 0u);
}

TEST(TensorBoard, ScalarsRoundTripWithValidFraming) {
  TempDir dir;
  std::filesystem::path path;
  {
    TensorBoardWriter writer(dir.path());
    path = writer.path();
    writer.write_scalars(1, {{"train/return", 1.5}, {"train/loss", 0.25}});
    writer.write_scalars(2, {{"train/return", -3.0}, {"skipped", NAN}});
  }
  const std::string contents = read_text_file(path);
  // First record: the file_version event. Its length field and both checksums.
  std::uint64_t length;
  std::memcpy(&length, contents.data(), 8);
  std::uint32_t length_crc, data_crc;
  std::memcpy(&length_crc, contents.data() + 8, 4);
  EXPECT_EQ(length_crc, masked_crc32c(bytes_of(contents.substr(0, 8))));
  std::memcpy(&data_crc, contents.data() + 12 + length, 4);
  EXPECT_EQ(data_crc, masked_crc32c(bytes_of(contents.substr(12, length))));
  EXPECT_THAT(contents.substr(12, length), HasSubstr("brain.Event:2"));

  const auto scalars = read_tensorboard_scalars(path);
  ASSERT_EQ(scalars.size(), 3u);
  EXPECT_EQ(scalars[0].step, 1);
  EXPECT_EQ(scalars[0].tag, "train/loss");
  EXPECT_FLOAT_EQ(scalars[0].value, 0.25f);
  EXPECT_EQ(scalars[1].tag, "train/return");
  EXPECT_FLOAT_EQ(scalars[1].value, 1.5f);
  EXPECT_EQ(scalars[2].step, 2);
  EXPECT_FLOAT_EQ(scalars[2].value, -3.0f);

  std::string corrupted = contents;
  corrupted[corrupted.size() - 6] ^= 0x01;
  write_file_atomically(path, corrupted);
  EXPECT_THAT(error_of([&] { read_tensorboard_scalars(path); }), HasSubstr("data checksum mismatch"));
}

TEST(TensorBoard, TrainerWritesTrainingAndEvaluationScalars) {
  TempDir dir;
  const auto config = dir.write("c.toml",
                                "[trainer]\nepisodes = 20\neval_every = 10\neval_episodes = 2\nprogress = \"none\"\n"
                                "[scenario]\nname = \"matrix_game\"\n[algo]\nname = \"random\"\n");
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment(config.string(), {}), options).run();
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(options.run_dir / "tensorboard")) files.push_back(entry.path());
  ASSERT_EQ(files.size(), 1u);
  int train_returns = 0, eval_returns = 0;
  for (const auto& scalar : read_tensorboard_scalars(files[0])) {
    train_returns += scalar.tag == "train/return";
    eval_returns += scalar.tag == "eval/return";
  }
  EXPECT_EQ(train_returns, 20);
  EXPECT_EQ(eval_returns, 2);
  EXPECT_TRUE(read_tensorboard_events(files[0]).session_starts.empty());  // a fresh run starts none
}

// A run killed after its checkpoint has logged episodes that the resumed run trains again. The
// resumed run's file starts with a SessionLog START at the first replayed episode; read as
// TensorBoard reads a folder (files in name order, a START dropping the earlier events from its
// step on), every episode appears once.
TEST(TensorBoard, AResumedRunHidesTheEpisodesLoggedAfterItsCheckpoint) {
  TempDir dir;
  const auto config = dir.write("c.toml",
                                "[trainer]\nepisodes = 30\neval_every = 0\ncheckpoint_every = 10\nprogress = \"none\"\n"
                                "[scenario]\nname = \"matrix_game\"\n[algo]\nname = \"random\"\n");
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  options.stop_after_episodes = 15;  // checkpoints at 10 and 15 (the stop's)
  Trainer(load_experiment(config.string(), {}), options).run();
  // As if killed after episode 15 with the checkpoint of episode 10 the newest.
  std::filesystem::remove(options.run_dir / "checkpoints" / "episode_000000015.ckpt");
  options.resume = true;
  options.stop_after_episodes = -1;
  Trainer(load_experiment(config.string(), {}), options).run();

  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(options.run_dir / "tensorboard")) files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  ASSERT_EQ(files.size(), 2u);
  EXPECT_TRUE(read_tensorboard_events(files[0]).session_starts.empty());
  const TensorBoardEvents resumed = read_tensorboard_events(files[1]);
  EXPECT_EQ(resumed.session_starts, std::vector<std::int64_t>{11});
  std::vector<std::int64_t> shown;  // steps of train/return, as TensorBoard shows them
  for (const auto& file : files) {
    const TensorBoardEvents events = read_tensorboard_events(file);
    for (std::int64_t start : events.session_starts) std::erase_if(shown, [&](std::int64_t step) { return step >= start; });
    for (const auto& scalar : events.scalars)
      if (scalar.tag == "train/return") shown.push_back(scalar.step);
  }
  std::vector<std::int64_t> expected(30);
  std::iota(expected.begin(), expected.end(), 1);
  EXPECT_EQ(shown, expected);
}

}  // namespace
}  // namespace marl
