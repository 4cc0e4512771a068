// Regression tests of the parsers of user input: each input here was mishandled, found by the
// libFuzzer targets of tests/fuzz/ or by review of the parsers while writing them, and the test
// requires the behaviour now in place. tests/fuzz/README.md lists the findings.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "framework/train/trainer.h"
#include "scenarios/uavbs/uavbs_inputs.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

// UBSan: reading an empty vector or string (an empty `last_eval` in every checkpoint written
// before the first evaluation) passed memcpy a null destination.
TEST(ParserRegressions, ArchiveReadsEmptyStringsAndVectors) {
  BinaryWriter out;
  out.write_string("");
  out.write_vector(std::vector<double>{});
  out.write_string("after");
  BinaryReader in(out.bytes(), "memory");
  EXPECT_EQ(in.read_string(), "");
  EXPECT_TRUE(in.read_vector<double>().empty());
  EXPECT_EQ(in.read_string(), "after");
  EXPECT_TRUE(in.at_end());
}

// `extends = "."` (or any folder) loaded as an empty config, and a device such as /dev/zero
// was read until memory ran out; both are refused, naming the extending file.
TEST(ParserRegressions, ConfigsAndExtendsMustBeRegularFiles) {
  TempDir dir;
  const auto config = dir.write("config.toml", "extends = \".\"\n[scenario]\nname = \"matrix_game\"\n");
  EXPECT_THAT(error_of([&] { config::load_config_file(config.string()); }),
              HasSubstr("config.toml:1:1: extends \"" + dir.path().string() + "/.\": not a regular file"));
  dir.write("device.toml", "extends = \"/dev/zero\"\n");
  EXPECT_THAT(error_of([&] { config::load_config_file((dir.path() / "device.toml").string()); }),
              HasSubstr("extends \"/dev/zero\": not a regular file"));
  EXPECT_THAT(error_of([&] { config::load_config_file(dir.path().string()); }), HasSubstr("not a regular file"));
}

uavbs::UavbsConfig default_uavbs_config() {
  return uavbs::UavbsConfig::from_params(validate_scenario_table(registries().scenarios.get("uavbs"), {}));
}

// A probe line that is not UTF-8 ended `marl probe` with an uncaught json type_error (the
// parse error quotes the bytes it read, and dumping them as JSON threw) instead of answering
// the line with an error and going on.
TEST(ParserRegressions, ProbeAnswersNonUtf8LinesWithValidJson) {
  const uavbs::Prober prober(default_uavbs_config());
  for (const std::string line : {"{\"user\":\"\xff\"}", "\xc3(", "[1,\xfe]"}) {
    const uavbs::Prober::Answer answer = prober.answer_line(line, 3);
    EXPECT_TRUE(answer.error);
    ASSERT_TRUE(nlohmann::json::accept(answer.json)) << answer.json;
    EXPECT_THAT(nlohmann::json::parse(answer.json)["error"].get<std::string>(), HasSubstr("line 3: malformed JSON"));
  }
  const auto fine = prober.answer_line("{\"speed_mps\":2}", 4);
  EXPECT_FALSE(fine.error);
  EXPECT_TRUE(nlohmann::json::parse(fine.json).contains("propulsion_w"));
}

// A rollout action above 2^32 was narrowed to int and wrapped: 4294967303 played action 7.
TEST(ParserRegressions, RolloutRefusesActionsThatDoNotFitAnInt) {
  const Experiment experiment =
      load_experiment("configs/uavbs/default.toml", {"scenario.users.count=8", "scenario.uav.count=2"});
  auto base = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  auto& env = dynamic_cast<uavbs::UavbsEnv&>(*base);
  env.reset(1);
  // The first slot of the dual action space associates: actions 7 + i (user slot i).
  EXPECT_EQ(uavbs::read_rollout_actions("[7, 8]", "a.jsonl:1: slot 0", env), (std::vector<int>{7, 8}));
  for (const std::string big : {"4294967303", "9223372036854775807", "18446744073709551615", "-4294967289"})
    EXPECT_THAT(error_of([&] { uavbs::read_rollout_actions("[7, " + big + "]", "a.jsonl:2: slot 0", env); }),
                HasSubstr("a.jsonl:2: slot 0, agent 1: action " + big + " is outside [0, "))
        << big;
}

// fuzz_rollout: a number beyond a double (8.80e777) made nlohmann's parser throw out_of_range,
// not parse_error, which escaped both readers: `marl rollout` stopped with a message naming
// neither file nor line, and `marl probe` stopped answering.
TEST(ParserRegressions, NumbersBeyondADoubleAreMalformedJson) {
  const Experiment experiment = load_experiment("configs/uavbs/default.toml", {"scenario.uav.count=2"});
  auto base = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  auto& env = dynamic_cast<uavbs::UavbsEnv&>(*base);
  env.reset(1);
  EXPECT_THAT(error_of([&] { uavbs::read_rollout_actions("[7, 8.80e777]", "a.jsonl:4: slot 0", env); }),
              HasSubstr("a.jsonl:4: slot 0: malformed JSON: "));
  const uavbs::Prober prober(default_uavbs_config());
  const auto answer = prober.answer_line("{\"speed_mps\": 1e999}", 2);
  EXPECT_TRUE(answer.error);
  EXPECT_THAT(nlohmann::json::parse(answer.json)["error"].get<std::string>(), HasSubstr("line 2: malformed JSON"));
}

// fuzz_checkpoint: a checkpoint with a correct CRC loaded whatever episode count it held,
// whatever its name said, so a file copied over another resumed from the wrong episode.
TEST(ParserRegressions, CheckpointMustHoldTheEpisodesItsNameSays) {
  TempDir dir;
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  const std::vector<std::string> sets = {"trainer.episodes=4", "trainer.eval_every=0", "trainer.eval_episodes=1",
                                         "trainer.checkpoint_every=4", "trainer.progress=none",
                                         "trainer.tensorboard=false"};
  Trainer(load_experiment("configs/matrix_game/climbing.toml", sets), options).run();
  const auto folder = options.run_dir / "checkpoints";
  const Experiment experiment = load_experiment("configs/matrix_game/climbing.toml", sets);
  const auto env = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  const auto learner = make_learner(*experiment.algorithm, env->spec(), experiment.algo_params, LearnerContext{});
  EXPECT_EQ(load_latest_checkpoint(options.run_dir, *learner), 4);
  std::filesystem::rename(folder / "episode_000000004.ckpt", folder / "episode_000000009.ckpt");
  EXPECT_THAT(error_of([&] { load_latest_checkpoint(options.run_dir, *learner); }),
              HasSubstr("episode_000000009.ckpt: corrupted or incompatible checkpoint data at byte"));
  EXPECT_THAT(error_of([&] { load_latest_checkpoint(options.run_dir, *learner); }),
              HasSubstr("it holds 4 episodes, but its name is episode_000000009.ckpt"));
}

}  // namespace
}  // namespace marl
