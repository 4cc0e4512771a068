// Checkpoint archives and atomic files.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <optional>
#include <set>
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

// Versions below kOldestReadableArchiveVersion are refused by name, even with a correct
// checksum (version 1 lacked the evaluation summary that resuming needs); the versions up to
// kArchiveFormatVersion are read and reported. (Newer versions:
// Trainer.ReadsCheckpointsOfTheOlderFormatVersion.)
TEST(Archive, FormatVersionsOutsideTheReadableRangeAreRefused) {
  TempDir dir;
  const auto path = dir.path() / "a.ckpt";
  const std::vector<std::uint8_t> payload = {9, 8, 7};
  write_archive_file(path, payload);
  const std::string file = read_text_file(path);
  auto with_version = [&](std::uint32_t version) {
    std::string patched = file;
    for (int byte = 0; byte < 4; ++byte) patched[8 + byte] = static_cast<char>((version >> (8 * byte)) & 0xFF);
    write_file_atomically(path, patched);
  };
  ASSERT_EQ(kOldestReadableArchiveVersion, 2u);
  with_version(1);
  EXPECT_THAT(error_of([&] { read_archive_file(path); }),
              HasSubstr("checkpoint format version 1 is not supported (this build reads versions 2 to " +
                        std::to_string(kArchiveFormatVersion) + ")"));
  with_version(0);
  EXPECT_THAT(error_of([&] { read_archive_file(path); }), HasSubstr("format version 0 is not supported"));
  for (std::uint32_t version = kOldestReadableArchiveVersion; version <= kArchiveFormatVersion; ++version) {
    with_version(version);
    std::uint32_t read_version = 0;
    EXPECT_EQ(read_archive_file(path, &read_version), payload);
    EXPECT_EQ(read_version, version);
  }
}

TEST(Io, AtomicWriteLeavesNoTemporaryFile) {
  TempDir dir;
  write_file_atomically(dir.path() / "sub" / "x.txt", std::string("abc"));
  EXPECT_EQ(read_text_file(dir.path() / "sub" / "x.txt"), "abc");
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path() / "sub")) files += entry.is_regular_file();
  EXPECT_EQ(files, 1);
}

// The folder of a death test in "threadsafe" style, which re-executes the test binary and runs
// the test again from its start in the child: the parent's folder, passed down in the
// environment, so that both processes look at the same files. The parent removes the folder
// and the variable when `own` goes.
struct DeathTestFolder {
  std::optional<TempDir> own;
  std::filesystem::path path;
  DeathTestFolder() {
    if (const char* inherited = std::getenv("MARL_TEST_DEATH_FOLDER")) {
      path = inherited;
    } else {
      own.emplace();
      path = own->path();
      ::setenv("MARL_TEST_DEATH_FOLDER", path.c_str(), 1);
    }
  }
  ~DeathTestFolder() {
    if (own) ::unsetenv("MARL_TEST_DEATH_FOLDER");
  }
};

// A process killed in the middle of replacing a file (the fault hook of io.cc: half the new
// contents written, then SIGKILL) leaves the old contents whole under the file's name and
// the partial new contents only in its temporary. The death test re-executes this test binary
// ("threadsafe" style), so the hook's settings are read fresh in the child.
TEST(Io, AtomicWriteKilledMidwayKeepsTheOldContents) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  const DeathTestFolder dir;
  const auto path = dir.path / "results.txt";
  const std::string old_contents = "the old contents\n";
  const std::string new_contents(4000, 'n');
  { std::ofstream(path) << old_contents; }  // not through write_file_atomically: the hook counts its calls
  EXPECT_EXIT(
      {
        ::setenv("MARL_FAULT_KILL_ON_WRITE", "1", 1);
        write_file_atomically(path, new_contents);
      },
      ::testing::KilledBySignal(SIGKILL), "");
  EXPECT_EQ(read_text_file(path), old_contents);
  std::vector<std::filesystem::path> temporaries;
  for (const auto& entry : std::filesystem::directory_iterator(dir.path))
    if (entry.path() != path) temporaries.push_back(entry.path());
  ASSERT_EQ(temporaries.size(), 1u);
  EXPECT_THAT(temporaries[0].filename().string(), ::testing::StartsWith("results.txt.tmp."));
  EXPECT_EQ(read_text_file(temporaries[0]), new_contents.substr(0, 2000));
}

// The hook's variables are checked like any input: a malformed value stops the first write
// with a message naming the variable and what it expects.
TEST(Io, AMalformedFaultHookValueIsRefused) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  const DeathTestFolder dir;
  for (const auto& [name, value] : std::vector<std::pair<std::string, std::string>>{
           {"MARL_FAULT_KILL_ON_WRITE", "two"}, {"MARL_FAULT_KILL_ON_WRITE", "0"}, {"MARL_FAULT_KILL_AFTER_BYTES", "-3"}}) {
    EXPECT_EXIT(
        {
          if (name != "MARL_FAULT_KILL_ON_WRITE") ::setenv("MARL_FAULT_KILL_ON_WRITE", "1", 1);
          ::setenv(name.c_str(), value.c_str(), 1);
          try {
            write_file_atomically(dir.path / "x.txt", std::string("abc"));
          } catch (const Error& error) {
            std::fprintf(stderr, "%s\n", error.what());
            std::exit(3);
          }
          std::exit(0);
        },
        ::testing::ExitedWithCode(3), name + " \\(fault-injection testing hook\\): expected an integer >= [01], got '" + value + "'");
  }
  EXPECT_FALSE(std::filesystem::exists(dir.path / "x.txt"));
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

// splitmix64 against the reference outputs for state 0 (Vigna's splitmix64.c), and derived
// seeds: distinct over a grid of parents and streams (no two components or runs share a
// stream), and pinned to their values, since every run's learner and exploration seeds are
// derived (framework/train/trainer.cc) and a change would change every committed result.
TEST(Rng, DerivedSeedsDiffer) {
  std::uint64_t state = 0;
  EXPECT_EQ(splitmix64(state), 0xE220A8397B1DCDAFULL);
  EXPECT_EQ(splitmix64(state), 0x6E789E6AA1B965F4ULL);
  EXPECT_EQ(splitmix64(state), 0x06C45D188009454FULL);
  std::set<std::uint64_t> seen;
  for (std::uint64_t parent = 0; parent < 64; ++parent)
    for (std::uint64_t stream = 0; stream < 64; ++stream) seen.insert(derive_seed(parent, stream));
  EXPECT_EQ(seen.size(), 64u * 64u);
  EXPECT_EQ(derive_seed(5, 9), 2089851510053121118ULL);
  EXPECT_EQ(derive_seed(1, 0x1EA4), 11306329960944055216ULL);  // run seed 1's learner seed
}

}  // namespace
}  // namespace marl
