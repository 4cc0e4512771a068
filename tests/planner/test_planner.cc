// The planner's exhaustive joint-association search: optimal against brute force on small random
// instances (SINR-like joint feasibility, with and without each pruning), top-K selection, limits.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>

#include "algorithms/planner/joint_search.h"
#include "framework/core/error.h"
#include "framework/core/rng.h"

namespace marl::planner {
namespace {

using ::testing::HasSubstr;

struct BruteForce {
  int assigned = -1;
  double score = 0.0;
  std::int64_t assignments = 0;
};

// Every joint assignment (each agent one of its candidates or none, no duplicates), evaluated.
BruteForce brute_force(const std::vector<std::vector<Candidate>>& candidates, const JointEvaluator& evaluate) {
  BruteForce best;
  std::vector<int> current(candidates.size(), kNone);
  std::function<void(std::size_t, int)> visit = [&](std::size_t agent, int assigned) {
    if (agent == candidates.size()) {
      ++best.assignments;
      const auto value = evaluate(current);
      if (value && (assigned > best.assigned || (assigned == best.assigned && *value > best.score))) {
        best.assigned = assigned;
        best.score = *value;
      }
      return;
    }
    visit(agent + 1, assigned);
    for (const auto& candidate : candidates[agent]) {
      if (std::find(current.begin(), current.begin() + agent, candidate.id) != current.begin() + agent) continue;
      current[agent] = candidate.id;
      visit(agent + 1, assigned + 1);
      current[agent] = kNone;
    }
  };
  visit(0, 0);
  return best;
}

// A random SINR instance: agent m serving user u achieves gain[m][u] / (noise + interference of
// the other transmitting agents at u); feasible when every served user reaches the threshold.
struct SinrInstance {
  int agents = 0, users = 0;
  std::vector<std::vector<double>> gain;
  double noise = 1.0, threshold = 1.0;
  std::vector<std::vector<Candidate>> candidates;

  double snr(int m, int u) const { return gain[m][u] / noise; }
  std::optional<double> evaluate(std::span<const int> assignment) const {
    double total = 0.0;
    for (int m = 0; m < agents; ++m) {
      const int u = assignment[m];
      if (u == kNone) continue;
      double interference = 0.0;
      for (int other = 0; other < agents; ++other)
        if (other != m && assignment[other] != kNone) interference += gain[other][u];
      const double sinr = gain[m][u] / (noise + interference);
      if (sinr < threshold) return std::nullopt;
      total += std::log2(1.0 + sinr);
    }
    return total;
  }
};

SinrInstance random_sinr_instance(Rng& rng, int max_agents, int max_users, int max_k) {
  SinrInstance instance;
  instance.agents = static_cast<int>(rng.uniform_int(1, max_agents));
  instance.users = static_cast<int>(rng.uniform_int(1, max_users));
  instance.threshold = rng.uniform(0.5, 4.0);
  const int k = static_cast<int>(rng.uniform_int(1, max_k));
  instance.gain.assign(instance.agents, std::vector<double>(instance.users));
  for (auto& row : instance.gain)
    for (auto& g : row) g = std::exp(rng.uniform(-2.0, 3.0));
  for (int m = 0; m < instance.agents; ++m) {
    std::vector<double> scores(instance.users);
    for (int u = 0; u < instance.users; ++u) scores[u] = std::log2(1.0 + instance.snr(m, u));  // an upper bound
    instance.candidates.push_back(top_k(scores, k, std::log2(1.0 + instance.threshold) - 1e-12));
  }
  return instance;
}

TEST(PlannerSearch, OptimalAgainstBruteForceOnRandomSinrInstances) {
  Rng rng(11);
  std::int64_t nodes = 0, evaluations = 0, brute_assignments = 0;
  int instances = 0, with_interference = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const auto instance = random_sinr_instance(rng, 5, 8, 4);
    const JointEvaluator evaluate = [&](std::span<const int> a) { return instance.evaluate(a); };
    const BruteForce expected = brute_force(instance.candidates, evaluate);
    brute_assignments += expected.assignments;
    for (bool monotone : {true, false})
      for (bool bounds : {false, true}) {
        SearchOptions options;
        options.monotone = monotone;
        options.scores_are_bounds = bounds;
        const SearchResult result = search_joint_association(instance.candidates, evaluate, options);
        const std::string where = "trial " + std::to_string(trial) + (monotone ? " monotone" : "") + (bounds ? " bounds" : "");
        ASSERT_TRUE(result.complete) << where;
        EXPECT_EQ(result.assigned, expected.assigned) << where;
        EXPECT_NEAR(result.score, expected.score, 1e-9) << where;
        // The assignment returned is what it claims: feasible, no duplicates, candidates only.
        const auto value = instance.evaluate(result.assignment);
        ASSERT_TRUE(value.has_value()) << where;
        EXPECT_NEAR(*value, result.score, 1e-9) << where;
        int assigned = 0;
        for (int m = 0; m < instance.agents; ++m) {
          const int u = result.assignment[m];
          if (u == kNone) continue;
          ++assigned;
          EXPECT_TRUE(std::any_of(instance.candidates[m].begin(), instance.candidates[m].end(),
                                  [&](const Candidate& c) { return c.id == u; }))
              << where;
          for (int other = 0; other < m; ++other) EXPECT_NE(result.assignment[other], u) << where;
        }
        EXPECT_EQ(assigned, result.assigned) << where;
        if (monotone && bounds) {
          nodes += result.nodes;
          evaluations += result.evaluations;
        }
      }
    ++instances;
    int standalone = 0;
    for (const auto& list : instance.candidates) standalone += !list.empty();
    with_interference += expected.assigned < standalone;
  }
  std::printf("[planner] %d instances (%d where interference limits the association): %lld evaluations with "
              "pruning vs %lld by brute force\n",
              instances, with_interference, static_cast<long long>(evaluations), static_cast<long long>(brute_assignments));
  EXPECT_LT(evaluations, brute_assignments);
  EXPECT_GT(with_interference, 20) << "the instances should exercise the joint rule";
}

TEST(PlannerSearch, OptimalForANonMonotoneRule) {
  // Feasible only when an even number of agents is assigned, scores random per (agent, id).
  Rng rng(5);
  for (int trial = 0; trial < 200; ++trial) {
    const int agents = static_cast<int>(rng.uniform_int(1, 5)), ids = static_cast<int>(rng.uniform_int(1, 6));
    std::vector<std::vector<double>> value(agents, std::vector<double>(ids));
    std::vector<std::vector<Candidate>> candidates(agents);
    for (int m = 0; m < agents; ++m) {
      for (auto& v : value[m]) v = rng.uniform(0.0, 1.0);
      candidates[m] = top_k(value[m], static_cast<int>(rng.uniform_int(0, 3)));
    }
    const JointEvaluator evaluate = [&](std::span<const int> a) -> std::optional<double> {
      int count = 0;
      double total = 0.0;
      for (int m = 0; m < agents; ++m)
        if (a[m] != kNone) {
          ++count;
          total += value[m][a[m]];
        }
      if (count % 2) return std::nullopt;
      return total;
    };
    const BruteForce expected = brute_force(candidates, evaluate);
    SearchOptions options;
    options.monotone = false;
    const SearchResult result = search_joint_association(candidates, evaluate, options);
    EXPECT_EQ(result.assigned, expected.assigned) << trial;
    EXPECT_NEAR(result.score, expected.score, 1e-12) << trial;
  }
}

TEST(PlannerSearch, EmptyAndInfeasibleCases) {
  const JointEvaluator always = [](std::span<const int>) -> std::optional<double> { return 0.0; };
  const auto none = search_joint_association({{}, {}}, always);
  EXPECT_EQ(none.assigned, 0);
  EXPECT_EQ(none.assignment, (std::vector<int>{kNone, kNone}));
  // Two agents wanting the same single candidate: only one gets it.
  const auto shared = search_joint_association({{{7, 1.0}}, {{7, 2.0}}}, [](std::span<const int> a) -> std::optional<double> {
    return (a[0] == 7 ? 1.0 : 0.0) + (a[1] == 7 ? 2.0 : 0.0);
  });
  EXPECT_EQ(shared.assigned, 1);
  EXPECT_EQ(shared.assignment, (std::vector<int>{kNone, 7}));
  const JointEvaluator never = [](std::span<const int>) -> std::optional<double> { return std::nullopt; };
  const auto infeasible = search_joint_association({{{0, 1.0}}}, never);
  EXPECT_EQ(infeasible.assigned, -1);
  EXPECT_EQ(infeasible.assignment, (std::vector<int>{kNone}));
}

TEST(PlannerSearch, NodeLimitReturnsTheBestSoFar) {
  std::vector<std::vector<Candidate>> candidates(6);
  for (auto& list : candidates)
    for (int id = 0; id < 6; ++id) list.push_back({id, 1.0});
  const JointEvaluator evaluate = [](std::span<const int> a) -> std::optional<double> {
    double total = 0.0;
    for (int id : a) total += id == kNone ? 0.0 : 1.0 + 0.01 * id;
    return total;
  };
  SearchOptions options;
  options.max_nodes = 5;
  const auto limited = search_joint_association(candidates, evaluate, options);
  EXPECT_FALSE(limited.complete);
  EXPECT_GE(limited.assigned, 1);
  const auto full = search_joint_association(candidates, evaluate);
  EXPECT_TRUE(full.complete);
  EXPECT_EQ(full.assigned, 6);
}

TEST(PlannerSearch, RefusesDuplicateOrNegativeIds) {
  const JointEvaluator always = [](std::span<const int>) -> std::optional<double> { return 0.0; };
  try {
    search_joint_association({{{1, 0.0}, {1, 0.0}}}, always);
    ADD_FAILURE() << "expected an error";
  } catch (const Error& error) {
    EXPECT_THAT(error.what(), HasSubstr("twice"));
  }
  EXPECT_THROW(search_joint_association({{{-2, 0.0}}}, always), Error);
}

TEST(PlannerTopK, BestFirstWithTiesToTheLowerIndex) {
  const std::vector<double> scores{0.5, 2.0, 1.0, 2.0, -1.0};
  const auto best = top_k(scores, 3);
  ASSERT_EQ(best.size(), 3u);
  EXPECT_EQ(best[0].id, 1);
  EXPECT_EQ(best[1].id, 3);
  EXPECT_EQ(best[2].id, 2);
  EXPECT_EQ(best[2].score, 1.0);
  EXPECT_EQ(top_k(scores, 10, 0.0).size(), 4u);  // the negative score is left out
  EXPECT_EQ(top_k(scores, 10, 0.75).size(), 3u);
  EXPECT_TRUE(top_k(scores, 0).empty());
}

}  // namespace
}  // namespace marl::planner
