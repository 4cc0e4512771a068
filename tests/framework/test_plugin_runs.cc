// Run folders that know their plugins (<run>/plugins.json, framework/train/run_folder.h): a run
// trained with `marl --plugin P` records P, and eval, export, --resume and compare of the run
// need no --plugin; a recorded plugin that moved or changed is refused, naming it.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include "framework/core/io.h"
#include "framework/core/plugin.h"
#include "framework/train/run_folder.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;
using marl::testing::error_of;
using marl::testing::TempDir;

using Result = marl::testing::CommandResult;
Result run_shell(const std::string& command_line) { return marl::testing::run_command(command_line); }

Result run_marl(const std::string& arguments) { return run_shell(std::string(MARL_BINARY_PATH) + " " + arguments); }

const std::string kPlugin = MARL_EXAMPLE_PLUGIN_PATH;
const std::string kConfig = "configs/examples/corridor.toml";

// A small, quick DQN on the plugin's corridor scenario (DQN: `marl export` has a network to write).
std::string small_dqn(int episodes) {
  return " --set 'algo.name=\"dqn\"' --set 'algo.network.hidden=[16]' --set algo.replay.warmup=8 "
         "--set algo.batch_size=8 --set trainer.progress='\"none\"' --set trainer.eval_every=0 "
         "--set trainer.eval_episodes=2 --set trainer.tensorboard=false --set trainer.episodes=" +
         std::to_string(episodes);
}

Result train_with_plugin(const std::string& plugin, const std::string& run, int episodes, const std::string& more = "") {
  return run_marl("--plugin " + plugin + " train " + kConfig + small_dqn(episodes) + " --out " + run + more);
}

nlohmann::json read_json(const fs::path& path) { return nlohmann::json::parse(read_text_file(path)); }

// A copy of the example plugin at another path (the same contents).
fs::path copy_of_plugin(const fs::path& folder) {
  fs::create_directories(folder);
  const fs::path copy = folder / "libcorridor_copy.so";
  fs::copy_file(kPlugin, copy, fs::copy_options::overwrite_existing);
  return copy;
}

// The digest is zlib's CRC-32: the check value of the CRC-32 catalogue, and Python's zlib over
// the whole plugin file.
TEST(PluginDigest, Crc32MatchesTheCheckValueAndPythonsZlib) {
  EXPECT_EQ(crc32_hex("123456789", 9), "cbf43926");
  EXPECT_EQ(crc32_hex("", 0), "00000000");
  const PluginFileDigest digest = plugin_file_digest(kPlugin);
  EXPECT_EQ(digest.bytes, fs::file_size(kPlugin));
  const Result sum = run_shell("python3 -c \"import sys, zlib; print('%08x' % zlib.crc32(open(sys.argv[1], 'rb').read()))\" " +
                               kPlugin);
  ASSERT_EQ(sum.exit_code, 0) << sum.output;
  EXPECT_EQ(sum.output.substr(0, 8), digest.crc32);
  EXPECT_THAT(error_of([] { plugin_file_digest("/nonexistent/libx.so"); }), HasSubstr("/nonexistent/libx.so"));
}

TEST(PluginRuns, TrainRecordsItsPluginsAndEvalAndExportLoadThem) {
  TempDir dir;
  const std::string run = (dir.path() / "corridor").string();
  const Result train = train_with_plugin(kPlugin, run, 20);
  ASSERT_EQ(train.exit_code, 0) << train.output;
  const nlohmann::json record = read_json(fs::path(run) / "plugins.json");
  ASSERT_EQ(record["plugins"].size(), 1u) << record.dump();
  const nlohmann::json& plugin = record["plugins"][0];
  EXPECT_EQ(plugin["path"], fs::absolute(kPlugin).lexically_normal().string());
  EXPECT_EQ(plugin["crc32"], plugin_file_digest(kPlugin).crc32);
  EXPECT_EQ(plugin["bytes"], fs::file_size(kPlugin));
  EXPECT_EQ(plugin["api_version"], kPluginApiVersion);
  EXPECT_EQ(plugin["scenarios"], nlohmann::json::array({"corridor"}));

  // Without --plugin, and with it given again (no double registration).
  const Result eval = run_marl("eval " + run + " --episodes 2");
  EXPECT_EQ(eval.exit_code, 0) << eval.output;
  EXPECT_THAT(eval.output, HasSubstr("dqn on corridor"));
  const Result eval_again = run_marl("--plugin " + kPlugin + " eval " + run + " --episodes 2");
  EXPECT_EQ(eval_again.exit_code, 0) << eval_again.output;
  const Result exported = run_marl("export " + run);
  EXPECT_EQ(exported.exit_code, 0) << exported.output;
  EXPECT_TRUE(fs::exists(fs::path(run) / "policy.safetensors"));
  const Result exported_again = run_marl("--plugin " + kPlugin + " export " + run + " --out " + run + "/again.safetensors");
  EXPECT_EQ(exported_again.exit_code, 0) << exported_again.output;
  // The same file at another path, given with --plugin: its contents are the recorded ones.
  const Result from_copy = run_marl("--plugin " + copy_of_plugin(dir.path() / "elsewhere").string() + " eval " + run +
                                    " --episodes 2");
  EXPECT_EQ(from_copy.exit_code, 0) << from_copy.output;

  // A run trained without plugins records none.
  const std::string plain = (dir.path() / "plain").string();
  const Result builtin = run_marl("train configs/matrix_game/climbing.toml --set trainer.episodes=5 "
                                  "--set trainer.progress='\"none\"' --out " + plain);
  ASSERT_EQ(builtin.exit_code, 0) << builtin.output;
  EXPECT_FALSE(fs::exists(fs::path(plain) / "plugins.json"));
}

TEST(PluginRuns, ResumeLoadsTheRecordedPlugins) {
  TempDir dir;
  const std::string run = (dir.path() / "corridor").string();
  const Result first = train_with_plugin(kPlugin, run, 20, " --stop-after 8");
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_THAT(first.output, HasSubstr("stopped early"));
  const Result second = run_marl("train " + kConfig + small_dqn(20) + " --out " + run + " --stop-after 6 --resume");
  ASSERT_EQ(second.exit_code, 0) << second.output;
  EXPECT_THAT(second.output, HasSubstr("(14 episodes"));
  const Result third = train_with_plugin(kPlugin, run, 20, " --resume");  // the flag again
  ASSERT_EQ(third.exit_code, 0) << third.output;
  EXPECT_THAT(third.output, HasSubstr("(20 episodes)"));

  // The run folder from the config (<run.out_dir>/<run.name>), not --out.
  const std::string out_dir = " --set 'run.out_dir=\"" + (dir.path() / "runs").string() + "\"'";
  ASSERT_EQ(run_marl("--plugin " + kPlugin + " train " + kConfig + small_dqn(10) + out_dir + " --stop-after 4").exit_code, 0);
  const Result from_config = run_marl("train " + kConfig + small_dqn(10) + out_dir + " --resume");
  ASSERT_EQ(from_config.exit_code, 0) << from_config.output;
  EXPECT_THAT(from_config.output, HasSubstr("(10 episodes)"));
  EXPECT_TRUE(fs::exists(dir.path() / "runs" / "corridor" / "plugins.json"));

  // Without the record, the flag is needed as before (a run from before runs recorded their
  // plugins); resuming it with the flag records it.
  fs::remove(dir.path() / "runs" / "corridor" / "plugins.json");
  const Result unrecorded = run_marl("train " + kConfig + small_dqn(12) + out_dir + " --resume");
  EXPECT_NE(unrecorded.exit_code, 0);
  EXPECT_THAT(unrecorded.output, HasSubstr("--plugin"));
  ASSERT_EQ(run_marl("--plugin " + kPlugin + " train " + kConfig + small_dqn(12) + out_dir + " --resume").exit_code, 0);
  EXPECT_TRUE(fs::exists(dir.path() / "runs" / "corridor" / "plugins.json"));
}

TEST(PluginRuns, PopulationsRecordThemInEachRunAndResumeAndCompareWithoutTheFlag) {
  TempDir dir;
  const std::string root = (dir.path() / "population").string();
  const Result first = run_marl("--plugin " + kPlugin + " train " + kConfig + small_dqn(12) + " --seeds 1-2 --out " +
                                root + " --stop-after 5");
  ASSERT_EQ(first.exit_code, 0) << first.output;
  for (const char* seed : {"seed_1", "seed_2"})
    EXPECT_EQ(read_json(fs::path(root) / seed / "plugins.json")["plugins"][0]["crc32"], plugin_file_digest(kPlugin).crc32)
        << seed;
  const Result resumed = run_marl("train " + kConfig + small_dqn(12) + " --seeds 1-2 --out " + root + " --resume");
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_THAT(resumed.output, HasSubstr("seed 2: " + root + "/seed_2 (12 episodes"));

  // compare reads results only: no plugin is loaded, the two seeds pool as one method...
  const std::string a = root + "/seed_1", b = root + "/seed_2";
  const Result compare = run_marl("compare " + a + " " + b);
  ASSERT_EQ(compare.exit_code, 0) << compare.output;
  EXPECT_THAT(compare.output, HasSubstr("dqn x2"));
  // ...unless their plugins' contents differ: another build of the scenario is another method.
  nlohmann::json record = read_json(fs::path(b) / "plugins.json");
  record["plugins"][0]["crc32"] = std::string(8, '0');
  write_file_atomically(fs::path(b) / "plugins.json", record.dump(2));
  const Result apart = run_marl("compare " + a + " " + b);
  ASSERT_EQ(apart.exit_code, 0) << apart.output;
  EXPECT_THAT(apart.output, Not(HasSubstr("dqn x2")));
  EXPECT_THAT(apart.output, HasSubstr("differ in more than their seed"));
}

TEST(PluginRuns, SweepsRecordThemInEachRun) {
  TempDir dir;
  const fs::path sweep = dir.write("corridor_sweep.toml", "[sweep]\nname = \"c\"\nout_dir = \"" + (dir.path() / "out").string() +
                                                              "\"\nconfigs = [\"" + fs::absolute(kConfig).string() +
                                                              "\"]\nset = [\"trainer.episodes=6\", \"trainer.eval_episodes=2\", "
                                                              "\"trainer.tensorboard=false\"]\n[grid]\n\"run.seed\" = [1, 2]\n");
  const Result result = run_marl("--plugin " + kPlugin + " sweep " + sweep.string() + " --jobs 2");
  ASSERT_EQ(result.exit_code, 0) << result.output;
  int runs = 0;
  for (const auto& entry : fs::directory_iterator(dir.path() / "out" / "c" / "runs")) {
    ++runs;
    const nlohmann::json record = read_json(entry.path() / "plugins.json");
    EXPECT_EQ(record["plugins"][0]["path"], fs::absolute(kPlugin).lexically_normal().string()) << entry.path();
    EXPECT_EQ(run_marl("eval " + entry.path().string() + " --episodes 1").exit_code, 0) << entry.path();
  }
  EXPECT_EQ(runs, 2);
}

TEST(PluginRuns, AMovedPluginIsRefusedNamingTheRunThePathAndTheWayOn) {
  TempDir dir;
  const fs::path plugin = copy_of_plugin(dir.path() / "lib");
  const std::string run = (dir.path() / "corridor").string();
  ASSERT_EQ(train_with_plugin(plugin.string(), run, 16, " --stop-after 8").exit_code, 0);
  const fs::path moved = dir.path() / "moved" / "libcorridor.so";
  fs::create_directories(moved.parent_path());
  fs::rename(plugin, moved);

  for (const std::string& command : {"eval " + run, "export " + run,
                                     "train " + kConfig + small_dqn(16) + " --out " + run + " --resume"}) {
    const Result refused = run_marl(command);
    EXPECT_EQ(refused.exit_code, 1) << command << "\n" << refused.output;
    EXPECT_THAT(refused.output, HasSubstr(run + ": the run was trained with the plugin " + plugin.string())) << command;
    EXPECT_THAT(refused.output, HasSubstr("which is missing (moved or deleted)")) << command;
    EXPECT_THAT(refused.output, HasSubstr(run + "/plugins.json")) << command;
    EXPECT_THAT(refused.output, HasSubstr("pass --plugin PATH")) << command;
    EXPECT_THAT(refused.output, HasSubstr(plugin_file_digest(moved).crc32)) << command;
  }
  // Where it is now, given with --plugin: the same contents, accepted.
  const Result eval = run_marl("--plugin " + moved.string() + " eval " + run + " --episodes 2");
  EXPECT_EQ(eval.exit_code, 0) << eval.output;
  const Result resumed = run_marl("--plugin " + moved.string() + " train " + kConfig + small_dqn(16) + " --out " + run + " --resume");
  EXPECT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_THAT(resumed.output, HasSubstr("(16 episodes)"));
}

TEST(PluginRuns, AChangedPluginIsRefusedSayingWhatDiffers) {
  TempDir dir;
  const fs::path plugin = copy_of_plugin(dir.path() / "lib");
  const std::string recorded = plugin_file_digest(plugin).crc32;
  const std::string run = (dir.path() / "corridor").string();
  ASSERT_EQ(train_with_plugin(plugin.string(), run, 10).exit_code, 0);
  // Another build: the same library with bytes appended (it still loads).
  std::ofstream(plugin, std::ios::binary | std::ios::app) << "rebuilt";
  const PluginFileDigest now = plugin_file_digest(plugin);
  ASSERT_NE(now.crc32, recorded);

  const Result refused = run_marl("eval " + run);
  EXPECT_EQ(refused.exit_code, 1) << refused.output;
  EXPECT_THAT(refused.output, HasSubstr(run + ": the run was trained with the plugin " + plugin.string()));
  EXPECT_THAT(refused.output, HasSubstr("CRC-32 " + recorded));
  EXPECT_THAT(refused.output, HasSubstr("which has changed since (now CRC-32 " + now.crc32 + ", " +
                                        std::to_string(now.bytes) + " bytes)"));
  EXPECT_THAT(refused.output, Not(HasSubstr("already registered")));
  const Result exported = run_marl("export " + run);
  EXPECT_EQ(exported.exit_code, 1) << exported.output;
  EXPECT_THAT(exported.output, HasSubstr("which has changed since"));
  // The changed file given with --plugin is refused too: it is not what the run was trained with.
  const Result explicit_changed = run_marl("--plugin " + plugin.string() + " eval " + run);
  EXPECT_EQ(explicit_changed.exit_code, 1) << explicit_changed.output;
  EXPECT_THAT(explicit_changed.output, HasSubstr("scenario 'corridor' is already registered here from " + plugin.string() +
                                                 " (CRC-32 " + now.crc32));
  EXPECT_FALSE(fs::exists(fs::path(run) / "evaluation.json"));
  // The original contents, from wherever they are now: accepted.
  const Result original = run_marl("--plugin " + kPlugin + " eval " + run + " --episodes 2");
  EXPECT_EQ(original.exit_code, 0) << original.output;
}

TEST(PluginRuns, AMalformedRecordIsRefusedNamingTheFile) {
  TempDir dir;
  const auto file = dir.write("run/plugins.json", "{\"plugins\": [{\"path\": \"relative/libx.so\"}]}");
  EXPECT_THAT(error_of([&] { read_plugin_record(dir.path() / "run"); }),
              HasSubstr(file.string() + ": plugin 1 (of 1): \"path\" must be an absolute path"));
  dir.write("run/plugins.json", "not json");
  EXPECT_THAT(error_of([&] { read_plugin_record(dir.path() / "run"); }), HasSubstr(file.string() + ": not valid JSON"));
  EXPECT_TRUE(read_plugin_record(dir.path() / "no_such_run").empty());
}

}  // namespace
}  // namespace marl
