// The cbba and planner adapters on uavbs: legal actions through whole episodes, the planner's
// lower bound ceil(N / M) on the slots to full association, its refusal of the forced-request
// dual space, and a small comparison with the random learner (printed).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "algorithms/planner/uavbs_support.h"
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
  auto learner = e.algorithm->make(env->spec(), e.algo_params, LearnerContext{});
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
  using planner::step_toward;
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
  for (const char* graph : {"full", "ring", "line"}) {
    auto e = uavbs_experiment(dir, "cbba", "users.count = 20");
    const Experiment with_graph = load_experiment(e.source, {std::string("algo.graph=\"") + graph + "\""});
    const Outcome outcome = play(with_graph, 2);
    EXPECT_GT(outcome.connection, 0.0) << graph;
  }
}

TEST(UavbsBaselines, PlannerNeedsToBeAbleToHold) {
  TempDir dir;
  const Experiment e = uavbs_experiment(dir, "planner", "users.count = 20");
  auto env = e.scenario->make(e.scenario_params, e.seed);
  auto learner = e.algorithm->make(env->spec(), e.algo_params, LearnerContext{});
  EXPECT_THAT(error_of([&] { learner->attach(*env); }), HasSubstr("allow_hover_in_association"));
}

// The comparison: N = 20 and 40 users, the three thresholds, 50 layouts each (evaluation
// seeds 500..549 with users.layout = "per_episode"); cbba and random on the dual space, the
// planner on the flat space. Prints connection ratio, the share of layouts fully associated and
// the mean slots to full association, and checks the planner against ceil(N / M).
TEST(UavbsBaselines, ComparisonOverThresholdsAndLayouts) {
  TempDir dir;
  const int layouts = 50;
  for (int users : {20, 40})
    for (const char* threshold : {"qpsk", "16qam", "64qam"}) {
      const std::string base = "users.count = " + std::to_string(users) + "\nchannel.sinr_threshold = \"" + threshold + "\"";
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
      std::printf("[uavbs] N=%d %-5s planner slots to full %.2f vs the bound ceil(N/M) = %d\n", users, threshold,
                  planner.full ? planner.steps_to_full : NAN, bound);
      if (planner.full) {
        EXPECT_GE(planner.steps_to_full, bound);
      }
      EXPECT_GE(planner.connection + 1e-12, random.connection) << users << " " << threshold;
    }
}

}  // namespace
}  // namespace marl
