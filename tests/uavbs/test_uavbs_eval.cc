// The uavbs side of the evaluation protocol: the metrics every table reports, the trace records
// (UavbsEnv::trace_record_json, shared with `marl rollout`), the trainer's eval_trace.json, and
// scripts/plot.py drawing the paper's figures from a run folder.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <set>
#include <sys/wait.h>

#include "framework/core/io.h"
#include "framework/train/experiment.h"
#include "framework/experiments/marl_eval_export.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"
#include "scenarios/uavbs/uavbs_env.h"
#include "tests/framework/test_helpers.h"

namespace marl::uavbs {
namespace {

namespace fs = std::filesystem;
using marl::testing::TempDir;
using nlohmann::json;

// The layout file preset: 8 users, fixed start positions that see candidates at once.
struct LayoutEnv {
  explicit LayoutEnv(const std::vector<std::string>& sets = {}) : experiment(load_experiment("configs/uavbs/layout_file.toml", sets)) {}
  Experiment experiment;
  std::unique_ptr<MultiAgentEnv> base = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  UavbsEnv& env = dynamic_cast<UavbsEnv&>(*base);
};

// Per agent the highest legal action: an association whenever there is a candidate.
std::vector<int> highest_legal(const UavbsEnv& env) {
  const int A = env.spec().num_actions;
  std::vector<int> joint;
  for (int m = 0; m < env.uav_count(); ++m) {
    int chosen = -1;
    for (int a = A - 1; a >= 0 && chosen < 0; --a)
      if (env.action_masks()[m * A + a]) chosen = a;
    joint.push_back(chosen);
  }
  return joint;
}

void expect_positions(const json& record, std::span<const Vec3> positions, const std::string& where) {
  ASSERT_EQ(record.size(), positions.size()) << where;
  for (std::size_t m = 0; m < positions.size(); ++m)
    for (int axis = 0; axis < 3; ++axis)
      EXPECT_DOUBLE_EQ(record[m][axis].get<double>(), positions[m][axis]) << where << " uav " << m << " axis " << axis;
}

TEST(UavbsEval, MetricsGiveTheSuccessRateAndTheLinkQuality) {
  LayoutEnv served;
  served.env.reset(1);
  while (!served.env.terminated() && !served.env.truncated()) served.env.step(highest_legal(served.env));
  const EpisodeMetrics metrics = served.env.metrics();
  const bool all = metrics.scalars.at("served") == served.env.user_count();
  EXPECT_EQ(metrics.scalars.at("full_association"), all ? 1.0 : 0.0);
  EXPECT_EQ(std::isnan(metrics.scalars.at("steps_to_full")), !all);
  ASSERT_FALSE(served.env.associations().empty());
  double sinr = 0.0, rate = 0.0;
  for (const Association& a : served.env.associations()) {
    sinr += a.sinr_db;
    rate += a.rate_mbps;
  }
  const double count = static_cast<double>(served.env.associations().size());
  EXPECT_DOUBLE_EQ(metrics.scalars.at("association_sinr_db_mean"), sinr / count);
  EXPECT_DOUBLE_EQ(metrics.scalars.at("association_rate_mbps_mean"), rate / count);
  EXPECT_GE(metrics.scalars.at("association_sinr_db_mean"), served.env.sinr_threshold_db());

  // At a 90 dB threshold nobody is ever a candidate: no success, no link quality.
  LayoutEnv idle({"scenario.channel.sinr_threshold_db=90"});
  idle.env.reset(1);
  for (int t = 0; t < 3; ++t) idle.env.step(std::vector<int>(4, kHover));
  const EpisodeMetrics none = idle.env.metrics();
  EXPECT_EQ(none.scalars.at("served"), 0.0);
  EXPECT_EQ(none.scalars.at("full_association"), 0.0);
  EXPECT_TRUE(std::isnan(none.scalars.at("association_sinr_db_mean")));
  EXPECT_TRUE(std::isnan(none.scalars.at("association_rate_mbps_mean")));
}

TEST(UavbsEval, TraceRecordsMatchTheEnvironmentAndDecodeTheActions) {
  // The flat action space allows moves and associations in every slot.
  LayoutEnv layout({"scenario.action_space=\"flat\""});
  UavbsEnv& env = layout.env;
  env.reset(1);
  const json reset = json::parse(env.trace_record_json());
  EXPECT_TRUE(reset["reset"].get<bool>());
  expect_positions(reset["positions"], env.uav_positions_m(), "reset");
  expect_positions(reset["users"], env.user_positions_m(), "reset users");
  EXPECT_EQ(reset["masks"][0].size(), static_cast<std::size_t>(kMoveActionCount + env.user_count()));

  // Odd slots: association requests; even slots: moves of every kind.
  bool saw_move = false, saw_association = false;
  for (int t = 0; t < 12 && !env.terminated(); ++t) {
    std::vector<int> joint = highest_legal(env);
    const int A = env.spec().num_actions;
    for (int m = 0; m < env.uav_count() && t % 2 == 0; ++m) {
      const int wanted = 1 + (t / 2 + m) % 6;  // +x .. -z
      if (env.action_masks()[m * A + wanted]) joint[m] = wanted;
    }
    env.step(joint);
    const json record = json::parse(env.trace_record_json());
    const std::string where = "slot " + std::to_string(t);
    EXPECT_EQ(record["t"].get<int>(), t);
    EXPECT_EQ(record["actions"].get<std::vector<int>>(), joint) << where;
    expect_positions(record["positions"], env.uav_positions_m(), where);
    EXPECT_EQ(record["served"].get<std::vector<int>>(),
              std::vector<int>(env.last_served().begin(), env.last_served().end())) << where;
    for (int m = 0; m < env.uav_count(); ++m) {
      const json& decoded = record["decoded"][m];
      if (joint[m] >= kMoveActionCount) {
        saw_association = true;
        EXPECT_EQ(decoded["mode"], "associate") << where;
        EXPECT_EQ(decoded["user"].get<int>(), joint[m] - kMoveActionCount) << where;
      } else {
        saw_move = saw_move || joint[m] != kHover;
        EXPECT_EQ(decoded["mode"], "move") << where;
        EXPECT_EQ(decoded["move"].get<std::string>(), env.spec().action_names[joint[m]]) << where;
      }
    }
    EXPECT_EQ(record["terminated"].get<bool>(), env.terminated());
  }
  EXPECT_TRUE(saw_move);
  EXPECT_TRUE(saw_association);
}

// A short run of the random learner on the 8-user layout, evaluated before training too.
fs::path train_small_run(const fs::path& folder, const std::vector<std::string>& extra = {},
                         const std::string& preset = "configs/uavbs/random.toml") {
  std::vector<std::string> sets = {"scenario.users.count=8",     "trainer.episodes=2",   "trainer.eval_every=1",
                                   "trainer.eval_episodes=2",    "trainer.eval_at_start=true",
                                   "trainer.progress=\"none\"", "trainer.tensorboard=false", "trainer.threads=1"};
  sets.insert(sets.end(), extra.begin(), extra.end());
  TrainOptions options;
  options.run_dir = folder;
  Trainer(load_experiment(preset, sets), options).run();
  return folder;
}

TEST(UavbsEval, TheFinalEvaluationTraceReplaysOnTheEnvironment) {
  TempDir dir;
  const fs::path run = train_small_run(dir.path() / "run");
  const json trace = json::parse(read_text_file(run / "eval_trace.json"));
  const json& records = trace["records"];
  EXPECT_EQ(trace["scenario"], "uavbs");
  EXPECT_EQ(trace["train_episode"], 2);
  ASSERT_EQ(records.size(), trace["steps"].get<std::size_t>() + 1);
  ASSERT_GE(records.size(), 2u);

  // Replay the recorded joint actions on a fresh environment from the recorded seed.
  const Experiment experiment = load_run_experiment(run);
  auto base = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  auto& env = dynamic_cast<UavbsEnv&>(*base);
  env.reset(trace["seed"].get<std::uint64_t>());
  expect_positions(records[0]["positions"], env.uav_positions_m(), "reset");
  int served = 0;
  for (std::size_t k = 1; k < records.size(); ++k) {
    env.step(records[k]["actions"].get<std::vector<int>>());
    expect_positions(records[k]["positions"], env.uav_positions_m(), "slot " + std::to_string(k - 1));
    served += static_cast<int>(records[k]["served"].size());
  }
  EXPECT_TRUE(env.terminated() || env.truncated());
  // The trace is the first evaluation episode: its served count is that row of eval.csv.
  const auto summary = json::parse(read_text_file(run / "summary.json"));
  EXPECT_EQ(summary["evaluation"]["protocol"], "fixed");  // users.layout = "fixed"
  // The scenario describes its protocol (EnvSpec::evaluation_protocol), the trainer does not.
  EXPECT_THAT(summary["evaluation"]["description"].get<std::string>(),
              ::testing::HasSubstr("the run's own layout, drawn from run.seed"));
  EXPECT_EQ(summary["final_eval_series"]["served_cumulative"]["mean"].size(), 60u);
  EXPECT_EQ(static_cast<double>(served), env.metrics().scalars.at("served"));
  EXPECT_EQ(summary["final_eval_series"]["served_cumulative"]["slot"].back(), 60);
}

std::string run_command(const std::string& command, int& exit_code) {
  std::string output;
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return output;
  std::array<char, 4096> buffer;
  while (std::fgets(buffer.data(), buffer.size(), pipe)) output += buffer.data();
  const int status = ::pclose(pipe);
  exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return output;
}

TEST(UavbsEval, CompareAndTheMarlEvalExportAggregateOverTrainingSeeds) {
  // users.layout = "fixed": each training seed has its own layout, so spread over runs is spread
  // over layouts.
  TempDir dir;
  const fs::path a = train_small_run(dir.path() / "a", {"run.seed=1"});
  const fs::path b = train_small_run(dir.path() / "b", {"run.seed=2"});
  int exit_code = -1;
  const std::string output = run_command(std::string(MARL_BINARY_PATH) + " compare " + a.string() + " " + b.string() +
                                             " --metrics connection_ratio,avg_power_w", exit_code);
  ASSERT_EQ(exit_code, 0) << output;
  EXPECT_THAT(output, ::testing::HasSubstr("random x2: mean [95% CI] (n)"));
  const auto mean_of = [](const fs::path& run, const char* metric) {
    return json::parse(read_text_file(run / "summary.json"))["final_eval"][metric]["mean"].get<double>();
  };
  const double x = mean_of(a, "avg_power_w"), y = mean_of(b, "avg_power_w");
  const std::string expected = fmt::format("{:.3f} [{:.3f}, {:.3f}] (2)", (x + y) / 2, std::min(x, y), std::max(x, y));
  EXPECT_THAT(output, ::testing::HasSubstr(expected)) << output;

  // The marl-eval export of the two runs: the served curve as one metric per slot, a list over
  // the evaluation episodes, and the same metric names in every step of every run.
  Sweep sweep;
  sweep.name = "seeds";
  sweep.folder = dir.path();
  sweep.axes = {"run.seed"};
  sweep.runs = {{"a", "configs/uavbs/random.toml", {"run.seed=1"}, a}, {"b", "configs/uavbs/random.toml", {"run.seed=2"}, b}};
  ASSERT_EQ(write_marl_eval_json(sweep), 2);
  const json exported = json::parse(read_text_file(dir.path() / "marl_eval.json"));
  const json& algorithm = exported["uavbs"]["default"]["random"];
  ASSERT_EQ(algorithm.size(), 2u);
  std::set<std::string> names;
  for (const auto& [run, steps] : algorithm.items()) {
    EXPECT_EQ(steps.size(), 4u) << run;  // evaluations at episodes 0, 1, 2 and absolute_metrics
    for (const auto& [step, metrics] : steps.items()) {
      std::set<std::string> here;
      for (const auto& [metric, values] : metrics.items())
        if (metric != "step_count") here.insert(metric);
      if (names.empty()) names = here;
      EXPECT_EQ(here, names) << run << " " << step;
      for (const char* slot : {"served_cumulative_slot_1", "served_cumulative_slot_60"}) {
        ASSERT_TRUE(metrics.contains(slot)) << run << " " << step;
        // Two evaluation episodes; the absolute metric's re-evaluation has 10 x 2.
        EXPECT_EQ(metrics[slot].size(), step == "absolute_metrics" ? 20u : 2u) << run << " " << step;
      }
    }
  }
  // Slot 60 is where each episode ended (the horizon or full association): its served count.
  const TableFile eval = TableFile::read_all(a / "eval.csv");
  const json& last = algorithm["run_1"]["absolute_metrics"];
  EXPECT_EQ(last["served_cumulative_slot_60"], last["served"]);
  EXPECT_EQ(eval.rows().back().at("served"), TableFile::format_number(last["served"][1].get<double>()));
}

TEST(UavbsEval, EvalOnMoreUsersTakesTheEntityNetworkAndRefusesTheMlp) {
  TempDir dir;
  // Two training episodes (no update yet: the replay warms up over 500 transitions).
  const std::vector<std::string> small{"scenario.users.count_range=[6, 8]", "scenario.users.max_count=8"};
  const fs::path entity = train_small_run(dir.path() / "entity", small, "configs/uavbs/general_cpu.toml");
  const std::string marl = std::string(MARL_BINARY_PATH);
  const std::string more = " --set scenario.users.max_count=12 --set scenario.users.count_range=[11,12] --episodes 2";
  int exit_code = -1;
  std::string output = run_command(marl + " eval " + entity.string() + more + " --out more_users.json", exit_code);
  ASSERT_EQ(exit_code, 0) << output;
  EXPECT_THAT(output, ::testing::HasSubstr("with scenario.users.max_count=12"));
  const json result = json::parse(read_text_file(entity / "more_users.json"));
  EXPECT_EQ(result["scenario_overrides"].size(), 2u);
  EXPECT_EQ(result["eval_episodes"], 2);
  EXPECT_TRUE(result["metrics"].contains("connection_ratio")) << result.dump();
  EXPECT_FALSE(fs::exists(entity / "evaluation.json"));  // --out, not the default file

  // The MLP of the proposed preset reads 6 + 3 N_max entries: refused, naming why.
  const fs::path mlp = train_small_run(dir.path() / "mlp", {"scenario.users.layout=\"per_episode\"",
                                                           "scenario.users.max_count=8"},
                                       "configs/uavbs/proposed_cpu.toml");
  output = run_command(marl + " eval " + mlp.string() + " --set scenario.users.max_count=12 --episodes 1", exit_code);
  EXPECT_NE(exit_code, 0) << output;
  EXPECT_THAT(output, ::testing::HasSubstr("network.kind = \"mlp\" reads the whole observation"));
  // Another user count within the trained N_max needs no new network, even for the MLP.
  output = run_command(marl + " eval " + mlp.string() + " --set scenario.users.count=5 --episodes 1 --out five.json",
                       exit_code);
  EXPECT_EQ(exit_code, 0) << output;
  // Only scenario keys may change.
  output = run_command(marl + " eval " + mlp.string() + " --set algo.learning_rate=0.1", exit_code);
  EXPECT_NE(exit_code, 0);
  EXPECT_THAT(output, ::testing::HasSubstr("only scenario.* keys may change"));
}

bool debian_matplotlib() {
  return std::system("/usr/bin/python3 -c 'import matplotlib, numpy' > /dev/null 2>&1") == 0;
}

TEST(UavbsEval, PlotPyDrawsTheFiguresOfARunFolder) {
  if (!debian_matplotlib()) GTEST_SKIP() << "python3-matplotlib (Debian) is not installed";
  TempDir dir;
  const fs::path run = train_small_run(dir.path() / "run");
  const fs::path out = dir.path() / "plots";
  int exit_code = -1;
  const std::string output =
      run_command("/usr/bin/python3 scripts/plot.py " + run.string() + " --out " + out.string(), exit_code);
  ASSERT_EQ(exit_code, 0) << output;
  std::vector<std::string> pngs;
  for (const auto& entry : fs::directory_iterator(out))
    if (entry.path().extension() == ".png") pngs.push_back(entry.path().filename().string());
  for (const char* prefix : {"training_return", "eval_metrics", "fig10_cumulative_association", "fig11_steps_to_full",
                             "fig12_power_before_after", "fig13_trajectories", "fig14_action_timeline"}) {
    const auto found = std::find_if(pngs.begin(), pngs.end(), [&](const std::string& name) { return name.rfind(prefix, 0) == 0; });
    ASSERT_NE(found, pngs.end()) << prefix << " missing; plot.py said:\n" << output;
    const std::string bytes = read_text_file(out / *found);
    EXPECT_GT(bytes.size(), 5000u) << *found;
    EXPECT_EQ(bytes.substr(1, 3), "PNG") << *found;
  }
}

// --average-over KEY: runs that differ in KEY (and the seed) are one curve, labelled by what
// still tells the groups apart; the per-condition uavbs figures are left out. A key no run has
// is refused.
TEST(UavbsEval, PlotPyAveragesCurvesOverTheConditionsNamed) {
  using ::testing::HasSubstr;
  if (!debian_matplotlib()) GTEST_SKIP() << "python3-matplotlib (Debian) is not installed";
  TempDir dir;
  for (const char* users : {"6", "8"})
    for (const char* threshold : {"-4.4", "10.0"})
      train_small_run(dir.path() / "runs" / (std::string(users) + "_" + threshold),
                      {std::string("scenario.users.count=") + users, std::string("scenario.channel.sinr_threshold_db=") + threshold});
  const fs::path out = dir.path() / "plots";
  int exit_code = -1;
  const std::string output = run_command("/usr/bin/python3 scripts/plot.py " + (dir.path() / "runs").string() +
                                             " --average-over scenario.users.count --out " + out.string(),
                                         exit_code);
  ASSERT_EQ(exit_code, 0) << output;
  std::vector<std::string> pngs;
  for (const auto& entry : fs::directory_iterator(out)) pngs.push_back(entry.path().filename().string());
  std::sort(pngs.begin(), pngs.end());
  EXPECT_EQ(pngs, (std::vector<std::string>{"eval_metrics.png", "training_return.png"})) << output;
  // Two curves, one per threshold, each over the two user counts.
  EXPECT_THAT(output, HasSubstr("training_return.png (2 curves: random sinr_threshold_db=-4.4 (2 runs); "
                                "random sinr_threshold_db=10.0 (2 runs))"));
  const std::string refused = run_command("/usr/bin/python3 scripts/plot.py " + (dir.path() / "runs").string() +
                                              " --average-over scenario.no_such_key --out " + out.string(),
                                          exit_code);
  EXPECT_NE(exit_code, 0);
  EXPECT_THAT(refused, HasSubstr("--average-over scenario.no_such_key: no run's config.toml has this key"));
}

}  // namespace
}  // namespace marl::uavbs
