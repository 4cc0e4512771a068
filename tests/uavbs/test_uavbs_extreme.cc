// Extreme but valid uavbs configs (issue 8, item 4): 1 user and 1 UAV, an SINR threshold above
// any reachable SINR, a horizon of one slot and a zero-energy battery, each trained and evaluated
// through the trainer with the dqn cpu preset (proposed_cpu, a few episodes) and the random, cbba
// and planner baselines. Every run finishes and its metrics are the ones the scenario's
// definitions imply (scenarios/uavbs/MODEL.md section 8, scenarios/uavbs/README.md).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/train/experiment.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"
#include "scenarios/uavbs/uavbs_env.h"
#include "tests/framework/test_helpers.h"

namespace marl::uavbs {
namespace {

namespace fs = std::filesystem;
using marl::testing::TempDir;

struct Preset {
  std::string algorithm;
  std::string path;
  std::vector<std::string> sets;
};

// Three evaluation episodes at the end, no checkpoints or TensorBoard files (not under test).
std::vector<Preset> presets() {
  const std::vector<std::string> common = {"trainer.eval_every=0", "trainer.eval_episodes=3", "trainer.checkpoint_every=0",
                                           "trainer.tensorboard=false", "trainer.progress=none"};
  auto with = [&](std::vector<std::string> sets) {
    sets.insert(sets.begin(), common.begin(), common.end());
    return sets;
  };
  // The dqn cpu preset with a smaller network and warm-up, so that 3 episodes include updates.
  return {{"dqn", "configs/uavbs/proposed_cpu.toml",
           with({"trainer.episodes=3", "algo.network.hidden=[32, 32]", "algo.batch_size=16", "algo.replay.warmup=16"})},
          {"random", "configs/uavbs/random.toml", with({})},
          {"cbba", "configs/uavbs/cbba.toml", with({})},
          {"planner", "configs/uavbs/planner.toml", with({})}};
}

struct Outcome {
  std::string algorithm;
  nlohmann::json summary;
  TableFile train, eval;
  int horizon = 0, users = 0, uavs = 0;
  double slot_s = 0.0;
};

double number(const TableFile::Row& row, const std::string& key) {
  const auto found = row.find(key);
  return found == row.end() ? NAN : std::stod(found->second);
}

// Every cell of a table is a finite number or empty (undefined).
void expect_finite_cells(const TableFile& table, const std::string& what) {
  for (std::size_t i = 0; i < table.rows().size(); ++i)
    for (const auto& [column, text] : table.rows()[i]) {
      double value = NAN;
      try {
        value = std::stod(text);
      } catch (const std::exception&) {
      }
      EXPECT_TRUE(std::isfinite(value)) << what << " row " << i + 1 << " column " << column << ": '" << text << "'";
    }
}

// The final evaluation's statistics are finite, except those of a metric never defined.
void expect_sensible_summary(const nlohmann::json& summary, const std::string& what) {
  ASSERT_TRUE(summary["finished"].get<bool>()) << what;
  ASSERT_TRUE(summary["final_eval"].is_object()) << what;
  for (const auto& [metric, stats] : summary["final_eval"].items()) {
    const bool defined = stats["defined"].get<double>() > 0;
    for (const auto& [name, value] : stats.items()) {
      if (name == "count" || name == "defined") continue;
      if (defined)
        EXPECT_TRUE(value.is_number() && std::isfinite(value.get<double>())) << what << ": " << metric << "." << name;
      else
        EXPECT_TRUE(value.is_null()) << what << ": " << metric << "." << name << " of a metric never defined";
    }
  }
}

// Trains and evaluates each preset with the extreme keys on top.
std::vector<Outcome> run_all(const TempDir& dir, const std::vector<std::string>& extreme) {
  std::vector<Outcome> outcomes;
  for (const Preset& preset : presets()) {
    std::vector<std::string> sets = preset.sets;
    sets.insert(sets.end(), extreme.begin(), extreme.end());
    const Experiment experiment = load_experiment(preset.path, sets);
    const UavbsConfig config = UavbsConfig::from_params(experiment.scenario_params);
    TrainOptions options;
    options.run_dir = dir.path() / preset.algorithm;
    const TrainOutcome trained = Trainer(experiment, options).run();
    EXPECT_TRUE(trained.finished) << preset.algorithm;
    Outcome outcome;
    outcome.algorithm = preset.algorithm;
    outcome.summary = nlohmann::json::parse(read_text_file(options.run_dir / "summary.json"));
    outcome.train = TableFile::read_all(options.run_dir / "train.csv");
    // The final evaluation's rows (a preset may also evaluate before training).
    const TableFile every_evaluation = TableFile::read_all(options.run_dir / "eval.csv");
    expect_finite_cells(every_evaluation, preset.algorithm + " eval.csv");
    for (const auto& row : every_evaluation.rows())
      if (number(row, "train_episode") == static_cast<double>(trained.episodes_done)) outcome.eval.add_row({}, row);
    outcome.horizon = config.max_steps;
    outcome.users = config.users.count;
    outcome.uavs = config.uav_count;
    outcome.slot_s = config.slot_s;
    expect_finite_cells(outcome.train, preset.algorithm + " train.csv");
    expect_sensible_summary(outcome.summary, preset.algorithm);
    EXPECT_EQ(outcome.eval.size(), 3u) << preset.algorithm;
    outcomes.push_back(std::move(outcome));
  }
  return outcomes;
}

const nlohmann::json& final_stat(const Outcome& outcome, const std::string& metric) {
  return outcome.summary["final_eval"][metric];
}

// Identities every episode satisfies whatever the config: the ratio is served / N, the slots to
// full association are defined exactly when everyone was served (and are then the episode's
// length), the average power is the mean over UAVs of the energy over the window T * slot_s.
void expect_consistent_episodes(const Outcome& o) {
  for (const auto& row : o.eval.rows()) {
    const double served = number(row, "served"), steps = number(row, "steps");
    EXPECT_DOUBLE_EQ(number(row, "connection_ratio"), served / o.users) << o.algorithm;
    if (served == o.users) {
      EXPECT_EQ(number(row, "steps_to_full"), steps) << o.algorithm;
    } else {
      EXPECT_TRUE(std::isnan(number(row, "steps_to_full"))) << o.algorithm;
      EXPECT_EQ(steps, o.horizon) << o.algorithm << ": an episode short of full association runs to the horizon";
    }
    double energy = 0.0, served_by = 0.0;
    for (int m = 0; m < o.uavs; ++m) {
      energy += number(row, "energy_j_uav" + std::to_string(m));
      served_by += number(row, "served_by_uav" + std::to_string(m));
    }
    EXPECT_NEAR(number(row, "energy_total_j"), energy, 1e-9 * std::max(1.0, energy)) << o.algorithm;
    EXPECT_EQ(served_by, served) << o.algorithm;
    EXPECT_NEAR(number(row, "avg_power_w"), energy / o.uavs / (o.horizon * o.slot_s), 1e-9 * std::max(1.0, energy))
        << o.algorithm;
  }
}

TEST(UavbsExtreme, OneUserOneUav) {
  TempDir dir;
  for (const Outcome& o : run_all(dir, {"scenario.users.count=1", "scenario.users.max_count=1", "scenario.uav.count=1"})) {
    expect_consistent_episodes(o);
    for (const auto& row : o.eval.rows()) {
      EXPECT_THAT(number(row, "served"), ::testing::AnyOf(0.0, 1.0)) << o.algorithm;
      EXPECT_GT(number(row, "avg_power_w"), 0.0) << o.algorithm << ": one UAV flies or hovers";
    }
    // With full information and 60 slots the lone UAV reaches its only user in every episode.
    if (o.algorithm == "cbba" || o.algorithm == "planner") {
      EXPECT_EQ(final_stat(o, "connection_ratio")["mean"], 1.0) << o.algorithm;
      EXPECT_EQ(final_stat(o, "steps_to_full")["defined"], 1.0) << o.algorithm;
    }
  }
}

TEST(UavbsExtreme, ThresholdAboveAnyReachableSinrServesNobody) {
  // The premise: no link comes near 100 dB (SINR <= SNR <= P_I - sigma^2 - the least path loss).
  const Experiment probe = load_experiment("configs/uavbs/random.toml", {"scenario.users.layout=per_episode"});
  UavbsEnv env(UavbsConfig::from_params(probe.scenario_params), 1);
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    env.reset(seed);
    for (double snr : env.snr_db()) EXPECT_LT(snr, 90.0);
  }
  TempDir dir;
  for (const Outcome& o : run_all(dir, {"scenario.channel.sinr_threshold_db=100"})) {
    expect_consistent_episodes(o);
    for (const auto& row : o.eval.rows()) EXPECT_EQ(number(row, "served"), 0.0) << o.algorithm;
    EXPECT_EQ(final_stat(o, "connection_ratio")["mean"], 0.0) << o.algorithm;
    // Slots to full association: undefined in every episode (a success rate of 0).
    EXPECT_EQ(final_stat(o, "steps_to_full")["defined"], 0.0) << o.algorithm;
    EXPECT_EQ(final_stat(o, "steps_to_full")["count"], 0.0) << o.algorithm;
    EXPECT_TRUE(final_stat(o, "steps_to_full")["mean"].is_null()) << o.algorithm;
    EXPECT_EQ(final_stat(o, "steps")["mean"], 60.0) << o.algorithm;
    EXPECT_GT(final_stat(o, "avg_power_w")["mean"].get<double>(), 0.0) << o.algorithm;
  }
}

TEST(UavbsExtreme, HorizonOfOneSlot) {
  TempDir dir;
  for (const Outcome& o : run_all(dir, {"scenario.episode.max_steps=1"})) {
    expect_consistent_episodes(o);
    for (const auto& row : o.train.rows()) EXPECT_EQ(number(row, "steps"), 1.0) << o.algorithm;
    for (const auto& row : o.eval.rows()) {
      EXPECT_EQ(number(row, "steps"), 1.0) << o.algorithm;
      // One slot: at most one user per UAV, so 20 users are never all served.
      EXPECT_LE(number(row, "served"), o.uavs) << o.algorithm;
      // Every UAV flies the whole (single-slot) window: the two power figures agree.
      EXPECT_GT(number(row, "avg_power_w"), 0.0) << o.algorithm;
      EXPECT_NEAR(number(row, "avg_power_w"), number(row, "avg_power_active_w"), 1e-9) << o.algorithm;
    }
    EXPECT_EQ(final_stat(o, "steps_to_full")["defined"], 0.0) << o.algorithm;
  }
}

TEST(UavbsExtreme, ZeroEnergyBatteryGroundsEveryUavFromTheFirstSlot) {
  const Experiment probe = load_experiment("configs/uavbs/random.toml", {"scenario.uav.battery_mah=0"});
  UavbsEnv env(UavbsConfig::from_params(probe.scenario_params), 1);
  const StepView view = env.reset(0);
  const int A = env.spec().num_actions;
  for (int m = 0; m < env.uav_count(); ++m) {
    EXPECT_EQ(env.grounded()[m], 1) << "UAV " << m;
    for (int a = 0; a < A; ++a) EXPECT_EQ(view.action_masks[m * A + a], a == kHover ? 1 : 0) << "UAV " << m << " action " << a;
    EXPECT_EQ(view.observations[m * env.spec().obs_dim + 3], 0.0f) << "the energy feature E_m / E0 of an empty battery";
  }
  for (float x : view.observations) EXPECT_TRUE(std::isfinite(x));

  TempDir dir;
  for (const Outcome& o : run_all(dir, {"scenario.uav.battery_mah=0"})) {
    expect_consistent_episodes(o);
    for (const auto& row : o.eval.rows()) {
      EXPECT_EQ(number(row, "served"), 0.0) << o.algorithm;
      EXPECT_EQ(number(row, "energy_total_j"), 0.0) << o.algorithm;
      EXPECT_EQ(number(row, "avg_power_w"), 0.0) << o.algorithm;
      EXPECT_EQ(number(row, "avg_power_active_w"), 0.0) << o.algorithm;
    }
    EXPECT_EQ(final_stat(o, "connection_ratio")["mean"], 0.0) << o.algorithm;
    EXPECT_EQ(final_stat(o, "steps_to_full")["defined"], 0.0) << o.algorithm;
    EXPECT_EQ(final_stat(o, "steps")["mean"], 60.0) << o.algorithm;
  }
}

}  // namespace
}  // namespace marl::uavbs
