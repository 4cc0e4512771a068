// The cbba and planner adapters on uavbs (scenarios/uavbs/baselines/): legal actions through whole episodes, the planner's
// lower bound ceil(N / M) on the slots to full association, its refusal of the forced-request
// dual space, and their figures over 50 layouts against reference values and the random learner.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string_view>
#include <fmt/format.h>

#include "scenarios/uavbs/baselines/region_snr_table.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "framework/train/trainer.h"
#include "scenarios/uavbs/uavbs_env.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

Experiment uavbs_experiment(const TempDir& dir, const std::string& algo, const std::string& scenario_extra) {
  const auto path = dir.write(algo + ".toml", "[run]\nseed = 4\n[trainer]\nepisodes = 1\nprogress = \"none\"\n"
                                              "[scenario]\nname = \"uavbs\"\nusers.layout = \"per_episode\"\n" +
                                                  scenario_extra + "\n[algo]\nname = \"" + algo + "\"\n");
  return load_experiment(path.string(), {});
}

struct Outcome {
  double connection = 0.0, steps_to_full = 0.0;
  int full = 0, episodes = 0;
};

Outcome play(const Experiment& e, int episodes) {
  auto env = e.scenario->make(e.scenario_params, e.seed);
  auto learner = make_learner(*e.algorithm, env->spec(), e.algo_params, LearnerContext{});
  Outcome outcome;
  const auto results = evaluate(*env, *learner, 500, episodes);
  for (const auto& result : results) {
    outcome.connection += result.metrics.scalars.at("connection_ratio");
    const double steps = result.metrics.scalars.at("steps_to_full");
    if (!std::isnan(steps) && steps >= 0) {
      outcome.steps_to_full += steps;
      ++outcome.full;
    }
  }
  outcome.episodes = episodes;
  outcome.connection /= episodes;
  if (outcome.full) outcome.steps_to_full /= outcome.full;
  return outcome;
}

TEST(UavbsBaselines, StepTowardMovesAlongTheLargestDifference) {
  using uavbs::baselines::step_toward;
  EXPECT_EQ(step_toward({0, 0, 0}, {3, 1, 0}), 1);   // +x
  EXPECT_EQ(step_toward({3, 0, 0}, {0, 1, 0}), 2);   // -x
  EXPECT_EQ(step_toward({0, 0, 0}, {1, 4, 2}), 3);   // +y
  EXPECT_EQ(step_toward({0, 5, 0}, {0, 1, 2}), 4);   // -y
  EXPECT_EQ(step_toward({0, 0, 0}, {0, 0, 2}), 5);   // +z
  EXPECT_EQ(step_toward({0, 0, 9}, {0, 0, 2}), 6);   // -z
  EXPECT_EQ(step_toward({2, 2, 2}, {2, 2, 2}), uavbs::kHover);
  EXPECT_EQ(step_toward({2, 2, 2}, {-1, -1, -1}), uavbs::kHover);
}

TEST(UavbsBaselines, CbbaPlaysLegalEpisodesOnEveryGraph) {
  TempDir dir;
  // Random actions serve 85% of 20 users at -4.4 dB (ComparisonOverThresholdsAndLayouts); CBBA
  // serves nearly all on every communication graph (a failure to reach consensus would not).
  for (const char* graph : {"full", "ring", "line"}) {
    auto e = uavbs_experiment(dir, "cbba", "users.count = 20");
    const Experiment with_graph = load_experiment(e.source, {std::string("algo.graph=\"") + graph + "\""});
    const Outcome outcome = play(with_graph, 4);
    std::printf("[uavbs] cbba on the %s graph: connection %.3f, full %d/%d\n", graph, outcome.connection, outcome.full,
                outcome.episodes);
    EXPECT_GE(outcome.connection, 0.95) << graph;
  }
}

TEST(UavbsBaselines, PlannerNeedsToBeAbleToHold) {
  TempDir dir;
  const Experiment e = uavbs_experiment(dir, "planner", "users.count = 20");
  auto env = e.scenario->make(e.scenario_params, e.seed);
  auto learner = make_learner(*e.algorithm, env->spec(), e.algo_params, LearnerContext{});
  EXPECT_THAT(error_of([&] { learner->attach(*env); }), HasSubstr("allow_hover_in_association"));
}

// Reference figures over 50 layouts (evaluation seeds 500..549, users.layout = "per_episode"):
// connection ratio, layouts fully associated, mean slots to full association. They were
// measured with this test; both baselines are deterministic given the layout, so a change
// beyond the tolerances below is a change of behaviour (of the adapters, of CBBA or of the
// scenario) to explain, and then to re-measure here.
struct Reference {
  int users;
  const char* threshold;
  Outcome planner, cbba;
};
const Reference kReferences[] = {
    {20, "qpsk", {1.000, 6.26, 50, 50}, {0.997, 6.88, 49, 50}},
    {20, "16qam", {1.000, 7.42, 50, 50}, {0.917, 8.44, 39, 50}},
    {20, "64qam", {1.000, 8.18, 50, 50}, {0.863, 8.97, 31, 50}},
    {40, "qpsk", {1.000, 11.60, 50, 50}, {0.998, 12.69, 49, 50}},
    {40, "16qam", {1.000, 13.34, 50, 50}, {0.947, 15.35, 37, 50}},
    {40, "64qam", {1.000, 14.54, 50, 50}, {0.812, 16.45, 22, 50}},
};

// The value of one of Table III's named thresholds (mcs.h).
double named_threshold_db(std::string_view name) {
  for (const uavbs::NamedSinrThreshold& threshold : uavbs::named_sinr_thresholds())
    if (threshold.name == name) return threshold.sinr_db();
  throw std::invalid_argument("no named SINR threshold " + std::string(name));
}

void expect_near_reference(const char* name, const Outcome& measured, const Outcome& reference) {
  EXPECT_NEAR(measured.connection, reference.connection, 0.02) << name;
  EXPECT_NEAR(measured.full, reference.full, 2) << name;
  EXPECT_NEAR(measured.steps_to_full, reference.steps_to_full, 0.5) << name;
}

// N = 20 and 40 users at the three thresholds, 50 layouts each; cbba and random on the dual
// space, the planner on the flat space. Besides the reference figures: the planner never beats
// its lower bound ceil(N / M), serves every layout, and CBBA sits between it and random actions.
TEST(UavbsBaselines, ComparisonOverThresholdsAndLayouts) {
  TempDir dir;
  const int layouts = 50;
  for (const Reference& reference : kReferences) {
    const int users = reference.users;
    const char* threshold = reference.threshold;
    SCOPED_TRACE(fmt::format("N = {}, {}", users, threshold));
    const std::string base =
        fmt::format("users.count = {}\nchannel.sinr_threshold_db = {}", users, named_threshold_db(threshold));
    const Outcome planner = play(uavbs_experiment(dir, "planner", base + "\naction_space = \"flat\""), layouts);
    const Outcome cbba = play(uavbs_experiment(dir, "cbba", base), layouts);
    const Outcome random = play(uavbs_experiment(dir, "random", base), layouts);
    const int bound = (users + 3) / 4;  // ceil(N / M), M = 4
    auto line = [&](const char* name, const Outcome& o) {
      std::printf("[uavbs] N=%d %-5s %-7s connection %.3f, full %2d/%d, slots to full %5.2f\n", users, threshold, name,
                  o.connection, o.full, o.episodes, o.full ? o.steps_to_full : NAN);
    };
    line("planner", planner);
    line("cbba", cbba);
    line("random", random);
    expect_near_reference("planner", planner, reference.planner);
    expect_near_reference("cbba", cbba, reference.cbba);
    EXPECT_EQ(planner.full, layouts);
    EXPECT_GE(planner.steps_to_full, bound);
    EXPECT_GE(cbba.steps_to_full, planner.steps_to_full);
    EXPECT_GE(planner.connection, cbba.connection);
    EXPECT_GE(cbba.connection, random.connection + 0.1);
  }
}

}  // namespace
}  // namespace marl
