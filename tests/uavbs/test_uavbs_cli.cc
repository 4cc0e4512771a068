// `marl probe uavbs` and `marl rollout` through the marl binary.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <sys/wait.h>

#include "framework/train/experiment.h"
#include "scenarios/uavbs/uavbs_env.h"
#include "tests/framework/test_helpers.h"

namespace marl::uavbs {
namespace {

using ::testing::HasSubstr;
using marl::testing::TempDir;
using nlohmann::json;

using Result = marl::testing::CommandResult;

Result run_marl(const std::string& arguments) {
  return marl::testing::run_command(std::string(MARL_BINARY_PATH) + " " + arguments);
}

std::vector<json> json_lines(const std::string& text) {
  std::vector<json> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty() && line[0] == '{') lines.push_back(json::parse(line));
  return lines;
}

TEST(UavbsCli, ProbeAnswersEveryInputFormAndReportsMalformedLines) {
  TempDir dir;
  const auto input = dir.write("in.jsonl",
                               "{\"user\":[20,20,1],\"uav\":[50,20,2.5]}\n"
                               "{\"user\":[20,20,16],\"uav\":[50,20,2.5]}\n"
                               "{\"links\":[{\"uav\":[50,20,2.5],\"user\":[20,20,1]},{\"uav\":[20,50,2.5],\"user\":[20,30,1]}]}\n"
                               "{\"speed_mps\":20}\n"
                               "{\"user\":[20,20\n"
                               "{\"user\":[60,20,1],\"uav\":[50,20,2.5]}\n"
                               "{\"speed_mps\":0}\n");
  const Result result = run_marl("probe uavbs < " + input.string());
  EXPECT_EQ(result.exit_code, 1) << result.output;
  const auto lines = json_lines(result.output);
  ASSERT_EQ(lines.size(), 7u) << result.output;
  EXPECT_NEAR(lines[0]["pl_db"].get<double>(), 91.986, 1e-3);
  EXPECT_NEAR(lines[0]["pl_b_db"].get<double>(), 67.974, 1e-3);
  EXPECT_NEAR(lines[0]["pl_wall_db"].get<double>(), 14.0, 1e-4);
  EXPECT_NEAR(lines[0]["pl_in_db"].get<double>(), 10.012, 1e-3);
  EXPECT_NEAR(lines[0]["theta_rad"].get<double>(), 0.049958, 1e-6);
  EXPECT_NEAR(lines[0]["d_out_m"].get<double>(), 10.0125, 1e-4);
  EXPECT_EQ(lines[0]["n_floor"].get<int>(), 0);
  EXPECT_NEAR(lines[0]["p_int"][0].get<double>(), 40.0, 1e-12);
  EXPECT_NEAR(lines[0]["snr_db"].get<double>(), 20 - 91.986 + 120, 1e-3);
  EXPECT_NEAR(lines[1]["pl_db"].get<double>(), 132.276, 1e-3);
  EXPECT_NEAR(lines[1]["pl_floor_db"].get<double>(), 38.430, 1e-3);
  EXPECT_EQ(lines[1]["n_floor"].get<int>(), 2);
  ASSERT_EQ(lines[2]["sinr_db"].size(), 2u);
  EXPECT_EQ(lines[2]["mcs"].size(), 2u);
  EXPECT_EQ(lines[2]["rate_mbps"].size(), 2u);
  EXPECT_LT(lines[2]["sinr_db"][0].get<double>(), lines[0]["snr_db"].get<double>());
  EXPECT_NEAR(lines[3]["hover_w"].get<double>(), 128.920, 1e-3);
  EXPECT_NEAR(lines[3]["propulsion_w"].get<double>(), 170.330, 1e-3);
  EXPECT_THAT(lines[4]["error"].get<std::string>(), HasSubstr("line 5"));
  EXPECT_EQ(lines[4]["line"].get<int>(), 5);
  EXPECT_THAT(lines[5]["error"].get<std::string>(), HasSubstr("line 6: user"));
  EXPECT_NEAR(lines[6]["propulsion_w"].get<double>(), 128.920, 1e-3);

  // --set changes the model.
  const auto one = dir.write("one.jsonl", "{\"user\":[20,20,1],\"uav\":[50,20,2.5]}\n");
  const Result changed = run_marl("probe uavbs --set channel.g1=0 < " + one.string());
  EXPECT_EQ(changed.exit_code, 0) << changed.output;
  EXPECT_NEAR(json_lines(changed.output).at(0)["pl_db"].get<double>(), 91.986 - 14.0, 1e-3);
}

TEST(UavbsCli, RolloutWritesTheTraceAndRejectsMaskedActions) {
  TempDir dir;
  const std::string config = "configs/uavbs/layout_file.toml";
  // Legal actions for a few slots, chosen with the same environment in process.
  const Experiment experiment = load_experiment(config, {});
  auto base = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  auto& env = dynamic_cast<UavbsEnv&>(*base);
  env.reset(derive_seed(experiment.seed, 0));
  std::string actions;
  const int A = env.spec().num_actions;
  int slots = 0;
  for (; slots < 4 && !env.terminated(); ++slots) {
    std::vector<int> joint;
    for (int m = 0; m < 4; ++m) {
      int chosen = -1;
      for (int a = A - 1; a >= 0 && chosen < 0; --a)
        if (env.action_masks()[m * A + a]) chosen = a;
      joint.push_back(chosen);
    }
    env.step(joint);
    actions += json(joint).dump() + "\n";
  }
  const auto actions_file = dir.write("actions.jsonl", actions);
  const auto trace_file = dir.path() / "trace.jsonl";
  const Result result = run_marl("rollout " + config + " --actions " + actions_file.string() + " --trace " + trace_file.string());
  ASSERT_EQ(result.exit_code, 0) << result.output;
  std::ifstream in(trace_file);
  std::stringstream text;
  text << in.rdbuf();
  const auto lines = json_lines(text.str());
  ASSERT_EQ(lines.size(), static_cast<std::size_t>(slots + 1));
  EXPECT_TRUE(lines[0]["reset"].get<bool>());
  EXPECT_EQ(lines[0]["positions"].size(), 4u);
  EXPECT_EQ(lines[0]["positions"][0], json::array({50.0, 20.0, 2.5}));
  EXPECT_EQ(lines[0]["masks"][0].size(), 7u + 8u);  // padding slots omitted
  EXPECT_NEAR(lines[0]["energy_j"][0].get<double>(), 321206.4, 1e-6);
  for (int t = 0; t < slots; ++t) {
    const json& slot = lines[t + 1];
    EXPECT_EQ(slot["t"].get<int>(), t);
    for (const char* key : {"actions", "requests", "served", "positions", "energy_j", "rewards", "reward_terms",
                            "masks", "terminated", "truncated"})
      EXPECT_TRUE(slot.contains(key)) << key;
    for (const char* key : {"individual", "common", "zeta1", "zeta2", "energy"})
      EXPECT_EQ(slot["reward_terms"][key].size(), 4u) << key;
  }
  const json& first = lines[1];
  ASSERT_FALSE(first["requests"].empty());  // the layout's start positions give candidates
  for (const auto& request : first["requests"])
    for (const char* key : {"uav", "user", "sinr_db", "success"}) EXPECT_TRUE(request.contains(key)) << key;
  EXPECT_EQ(lines.back()["terminated"].get<bool>(), env.terminated());

  // At a 90 dB threshold nobody is a candidate: hover is legal, association requests are masked.
  const auto hover = dir.write("hover.jsonl", "[0,0,0,0]\n[0,0,0,0]\n");
  const Result masked = run_marl("rollout " + config + " --actions " + hover.string() +
                                 " --set scenario.channel.sinr_threshold_db=90");
  EXPECT_EQ(masked.exit_code, 0) << masked.output;
  // A masked action names the line, the slot and the agent.
  const auto bad2 = dir.write("bad2.jsonl", "[0,0,0,0]\n[0,0,9,0]\n");
  const Result rejected = run_marl("rollout " + config + " --actions " + bad2.string() +
                                   " --set scenario.channel.sinr_threshold_db=90");
  EXPECT_NE(rejected.exit_code, 0);
  EXPECT_THAT(rejected.output, HasSubstr("slot 1, agent 2: action 9 is masked"));
  EXPECT_THAT(rejected.output, HasSubstr("bad2.jsonl:2"));
  // The trace on stdout when --trace is absent.
  const auto lines_stdout = json_lines(masked.output);
  EXPECT_EQ(lines_stdout.size(), 3u);
}

}  // namespace
}  // namespace marl::uavbs
