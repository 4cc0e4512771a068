// Checkpoint archives and atomic files.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <string>
#include <vector>

#include "framework/core/archive.h"
#include "framework/core/io.h"
#include "framework/core/rng.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

TEST(Archive, Crc32CheckValue) {
  const std::string text = "123456789";
  EXPECT_EQ(crc32(std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(text.data()), text.size())),
            0xCBF43926u);
}

TEST(Archive, RoundTrip) {
  BinaryWriter out;
  out.write_tag("section");
  out.write<std::int64_t>(-42);
  out.write_vector(std::vector<float>{1.5f, 2.5f});
  out.write_string("hello");
  BinaryReader in(out.bytes(), "memory");
  in.expect_tag("section");
  EXPECT_EQ(in.read<std::int64_t>(), -42);
  EXPECT_EQ(in.read_vector<float>(2, "floats"), (std::vector<float>{1.5f, 2.5f}));
  EXPECT_EQ(in.read_string(), "hello");
  EXPECT_TRUE(in.at_end());
}

TEST(Archive, TruncatedAndWrongDataAreRefused) {
  BinaryWriter out;
  out.write_tag("section");
  out.write_vector(std::vector<double>(10, 1.0));
  const auto bytes = out.bytes();
  const std::vector<std::uint8_t> truncated(bytes.begin(), bytes.end() - 3);
  BinaryReader in(truncated, "ckpt");
  in.expect_tag("section");
  EXPECT_THAT(error_of([&] { in.read_vector<double>(); }), HasSubstr("ckpt: corrupted or incompatible checkpoint data"));
  BinaryReader wrong_tag(bytes, "ckpt");
  EXPECT_THAT(error_of([&] { wrong_tag.expect_tag("other"); }), HasSubstr("expected section 'other', found 'section'"));
  BinaryReader wrong_size(bytes, "ckpt");
  wrong_size.expect_tag("section");
  EXPECT_THAT(error_of([&] { wrong_size.read_vector<double>(3, "weights"); }), HasSubstr("weights has 10 elements, expected 3"));
}

TEST(Archive, FileFramingDetectsCorruption) {
  TempDir dir;
  const auto path = dir.path() / "a.ckpt";
  const std::vector<std::uint8_t> payload = {1, 2, 3, 4, 5, 6, 7, 8};
  write_archive_file(path, payload);
  EXPECT_EQ(read_archive_file(path), payload);

  std::string contents = read_text_file(path);
  contents.back() ^= 0x40;
  write_file_atomically(path, contents);
  EXPECT_THAT(error_of([&] { read_archive_file(path); }), HasSubstr("checksum mismatch"));
  write_file_atomically(path, contents.substr(0, contents.size() - 2));
  EXPECT_THAT(error_of([&] { read_archive_file(path); }), HasSubstr("truncated"));
  write_file_atomically(path, std::string("not a checkpoint at all, just text"));
  EXPECT_THAT(error_of([&] { read_archive_file(path); }), HasSubstr("bad magic"));
  EXPECT_THAT(error_of([&] { read_archive_file(dir.path() / "missing.ckpt"); }), HasSubstr("cannot open"));
}

TEST(Io, AtomicWriteLeavesNoTemporaryFile) {
  TempDir dir;
  write_file_atomically(dir.path() / "sub" / "x.txt", std::string("abc"));
  EXPECT_EQ(read_text_file(dir.path() / "sub" / "x.txt"), "abc");
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path() / "sub")) files += entry.is_regular_file();
  EXPECT_EQ(files, 1);
}

// The pid of a process that has exited and been reaped, so that no process has it (until the
// kernel hands it out again, which takes a full turn of the pid space).
long exited_pid() {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  int status = 0;
  ::waitpid(child, &status, 0);
  return static_cast<long>(child);
}

TEST(Io, AbandonedTemporariesAreRemovedAndLiveOnesKept) {
  TempDir dir;
  const std::string own = std::to_string(::getpid()), dead = std::to_string(exited_pid());
  const std::vector<std::string> abandoned = {"eval.csv.tmp." + own, "summary.json.tmp." + dead};
  // pid 1 runs as long as the machine does: its temporary may still be being written.
  const std::vector<std::string> kept = {"results.csv.tmp.1", "notes.tmp.abc", "plain.tmp", "data.csv", ".tmp." + dead};
  for (const auto& name : abandoned) dir.write(name, "partial");
  for (const auto& name : kept) dir.write(name, "keep");
  std::filesystem::create_directories(dir.path() / "checkpoints");
  dir.write("checkpoints/episode_000000010.ckpt.tmp." + dead, "torn");

  EXPECT_EQ(remove_abandoned_temporaries(dir.path(), /*recursive=*/false), 2u);
  for (const auto& name : abandoned) EXPECT_FALSE(std::filesystem::exists(dir.path() / name)) << name;
  for (const auto& name : kept) EXPECT_TRUE(std::filesystem::exists(dir.path() / name)) << name;
  EXPECT_TRUE(std::filesystem::exists(dir.path() / "checkpoints" / ("episode_000000010.ckpt.tmp." + dead)));

  EXPECT_EQ(remove_abandoned_temporaries(dir.path(), /*recursive=*/true), 1u);
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "checkpoints" / ("episode_000000010.ckpt.tmp." + dead)));
  for (const auto& name : kept) EXPECT_TRUE(std::filesystem::exists(dir.path() / name)) << name;
  EXPECT_EQ(remove_abandoned_temporaries(dir.path() / "missing", true), 0u);
}

TEST(Rng, SameSeedSameStreamDifferentSeedDifferent) {
  Rng a(7), b(7), c(8);
  for (int i = 0; i < 100; ++i) {
    const auto x = a.next();
    EXPECT_EQ(x, b.next());
    if (i == 0) {
      EXPECT_NE(x, c.next());
    }
  }
}

TEST(Rng, UniformIntIsUnbiasedAndInRange) {
  Rng rng(3);
  std::vector<int> counts(6, 0);
  constexpr int kDraws = 60000;
  for (int i = 0; i < kDraws; ++i) ++counts[rng.uniform_int(6)];
  // Chi-square with 5 degrees of freedom; 20.5 is the 0.999 quantile.
  double chi2 = 0.0;
  for (int c : counts) chi2 += (c - kDraws / 6.0) * (c - kDraws / 6.0) / (kDraws / 6.0);
  EXPECT_LT(chi2, 20.5);
  for (int i = 0; i < 1000; ++i) {
    const auto v = rng.uniform_int(-3, 3);
    EXPECT_GE(v, -3);
    EXPECT_LE(v, 3);
  }
}

TEST(Rng, NormalHasUnitVarianceAndStateRestores) {
  Rng rng(11);
  double sum = 0, squares = 0;
  constexpr int kDraws = 40000;
  for (int i = 0; i < kDraws; ++i) {
    const double x = rng.normal();
    sum += x;
    squares += x * x;
  }
  EXPECT_NEAR(sum / kDraws, 0.0, 0.03);
  EXPECT_NEAR(squares / kDraws, 1.0, 0.03);
  rng.normal();  // leaves a spare value in the state
  const Rng::State state = rng.state();
  const double next = rng.normal();
  Rng other(0);
  other.set_state(state);
  EXPECT_EQ(other.normal(), next);
}

TEST(Rng, DerivedSeedsDiffer) {
  EXPECT_NE(derive_seed(1, 0), derive_seed(1, 1));
  EXPECT_NE(derive_seed(1, 0), derive_seed(2, 0));
  EXPECT_EQ(derive_seed(5, 9), derive_seed(5, 9));
}

}  // namespace
}  // namespace marl
