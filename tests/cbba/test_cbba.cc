// CBBA: communication graphs, the consensus decision table, bundle release, convergence to a
// conflict-free assignment on random task_allocation instances for every graph, agreement with
// the sequential greedy assignment, and the 50% guarantee against the brute-force optimum.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>

#include "algorithms/cbba/cbba.h"
#include "framework/core/error.h"
#include "framework/core/rng.h"
#include "scenarios/task_allocation/task_allocation.h"

namespace marl::cbba {
namespace {

using scenarios::TaskAllocationConfig;
using scenarios::TaskAllocationInstance;
using ::testing::HasSubstr;

std::string error_of(const std::function<void()>& body) {
  try {
    body();
  } catch (const Error& error) {
    return error.what();
  }
  ADD_FAILURE() << "expected a marl::Error";
  return "";
}

PathScore score_of(const TaskAllocationInstance& instance) {
  return [&instance](int agent, std::span<const int> path) { return instance.path_score(agent, path); };
}

TaskAllocationInstance random_instance(Rng& rng, int max_agents, int max_tasks, int max_bundle, std::uint64_t seed) {
  TaskAllocationConfig config;
  config.agents = static_cast<int>(rng.uniform_int(1, max_agents));
  config.tasks = static_cast<int>(rng.uniform_int(1, max_tasks));
  config.bundle_size = static_cast<int>(rng.uniform_int(1, max_bundle));
  config.discount = rng.uniform(0.3, 1.0);
  config.length_scale = rng.uniform(0.2, 1.0);
  return TaskAllocationInstance::generate(config, seed);
}

// The sequential greedy assignment: repeatedly the (agent, task) pair of highest marginal score
// among agents with room and free tasks. Under DMG, CBBA converges to it.
double sequential_greedy(const TaskAllocationInstance& instance) {
  std::vector<std::vector<int>> bundles(instance.agents);
  std::vector<int> owner(instance.tasks, -1);
  while (true) {
    int best_agent = -1, best_task = -1;
    double best_gain = 0.0;
    for (int i = 0; i < instance.agents; ++i) {
      if (static_cast<int>(bundles[i].size()) >= instance.bundle_size) continue;
      const double base = instance.bundle_score(i, bundles[i]);
      for (int j = 0; j < instance.tasks; ++j) {
        if (owner[j] >= 0) continue;
        auto with = bundles[i];
        with.push_back(j);
        const double gain = instance.bundle_score(i, with) - base;
        if (gain > best_gain) {
          best_gain = gain;
          best_agent = i;
          best_task = j;
        }
      }
    }
    if (best_agent < 0) break;
    bundles[best_agent].push_back(best_task);
    owner[best_task] = best_agent;
  }
  return instance.assignment_score(owner);
}

// The optimum over every assignment of tasks to agents (or none) with at most L tasks per agent.
double brute_force_optimum(const TaskAllocationInstance& instance) {
  std::vector<int> owner(instance.tasks, -1), load(instance.agents, 0);
  double best = 0.0;
  std::function<void(int)> visit = [&](int task) {
    if (task == instance.tasks) {
      best = std::max(best, instance.assignment_score(owner));
      return;
    }
    owner[task] = -1;
    visit(task + 1);
    for (int agent = 0; agent < instance.agents; ++agent) {
      if (load[agent] >= instance.bundle_size) continue;
      owner[task] = agent;
      ++load[agent];
      visit(task + 1);
      --load[agent];
    }
    owner[task] = -1;
  };
  visit(0);
  return best;
}

void expect_valid_assignment(const Result& result, const TaskAllocationInstance& instance, const std::string& where) {
  EXPECT_TRUE(result.converged) << where << ": " << result.rounds << " rounds";
  EXPECT_TRUE(result.conflict_free) << where;
  EXPECT_TRUE(result.consensus) << where;
  std::vector<int> seen(instance.tasks, 0);
  for (int agent = 0; agent < instance.agents; ++agent) {
    const auto& bundle = result.bundles[agent];
    EXPECT_LE(static_cast<int>(bundle.size()), instance.bundle_size) << where;
    auto sorted_bundle = bundle, sorted_path = result.paths[agent];
    std::sort(sorted_bundle.begin(), sorted_bundle.end());
    std::sort(sorted_path.begin(), sorted_path.end());
    EXPECT_EQ(sorted_bundle, sorted_path) << where << ": the path holds the bundle's tasks";
    for (int task : bundle) {
      ++seen[task];
      EXPECT_EQ(result.winners[task], agent) << where;
    }
  }
  for (int task = 0; task < instance.tasks; ++task) EXPECT_LE(seen[task], 1) << where << ": task " << task;
}

// ---------------------------------------------------------------- graphs

TEST(CbbaGraph, DiametersOfTheStandardGraphs) {
  EXPECT_EQ(CommGraph::make(GraphKind::Full, 1).diameter(), 0);
  EXPECT_EQ(CommGraph::make(GraphKind::Full, 6).diameter(), 1);
  EXPECT_EQ(CommGraph::make(GraphKind::Ring, 6).diameter(), 3);
  EXPECT_EQ(CommGraph::make(GraphKind::Ring, 7).diameter(), 3);
  EXPECT_EQ(CommGraph::make(GraphKind::Ring, 2).diameter(), 1);
  EXPECT_EQ(CommGraph::make(GraphKind::Line, 6).diameter(), 5);
  const auto ring = CommGraph::make(GraphKind::Ring, 5);
  EXPECT_EQ(ring.neighbours(0), (std::vector<int>{1, 4}));
  EXPECT_TRUE(ring.adjacent(4, 0));
  EXPECT_FALSE(ring.adjacent(0, 2));
  const auto line = CommGraph::make(GraphKind::Line, 4);
  EXPECT_EQ(line.neighbours(0), (std::vector<int>{1}));
  EXPECT_EQ(line.neighbours(2), (std::vector<int>{1, 3}));
  EXPECT_EQ(parse_graph_kind("ring"), GraphKind::Ring);
  EXPECT_THAT(error_of([] { parse_graph_kind("star"); }), HasSubstr("\"full\", \"ring\", \"line\""));
}

TEST(CbbaGraph, RefusesAsymmetricOrDisconnectedGraphs) {
  EXPECT_THAT(error_of([] { CommGraph({{1}, {}}); }), HasSubstr("not symmetric"));
  EXPECT_THAT(error_of([] { CommGraph({{1}, {0}, {}}); }), HasSubstr("not connected"));
  EXPECT_THAT(error_of([] { CommGraph(std::vector<std::vector<int>>{{0}}); }), HasSubstr("its own neighbour"));
  EXPECT_EQ(CommGraph({{1, 2}, {0}, {0}}).diameter(), 2);  // a star
}

// ---------------------------------------------------------------- the decision table

// Receiver i = 0, sender k = 1, third agents m = 2 and n = 3.
constexpr int I = 0, K = 1, M = 2, N = 3, NONE = kNoAgent;

struct Stamps {
  std::vector<double> sender{5, 5, 5, 5}, receiver{5, 5, 5, 5};
  // Makes the sender's information about `agent` newer (or older) than the receiver's.
  Stamps& newer(int agent) { sender[agent] = 9; return *this; }
  Stamps& older(int agent) { sender[agent] = 1; return *this; }
};

Action table(double y_k, int z_k, double y_i, int z_i, const Stamps& stamps = {}) {
  return decide(I, K, y_k, z_k, stamps.sender, y_i, z_i, stamps.receiver);
}

TEST(CbbaConsensus, OutbidsBreaksTiesByLowerIndex) {
  EXPECT_TRUE(outbids(2.0, 5, 1.0, 0));
  EXPECT_FALSE(outbids(1.0, 0, 2.0, 5));
  EXPECT_TRUE(outbids(1.0, 0, 1.0, 5));
  EXPECT_FALSE(outbids(1.0, 5, 1.0, 0));
  EXPECT_TRUE(outbids(0.5, 3, 0.0, NONE));
  EXPECT_FALSE(outbids(0.0, NONE, 0.5, 3));
}

TEST(CbbaConsensus, SenderClaimsTheTaskItself) {
  // Both i and k claim the task: the higher bid wins, whatever the time stamps say.
  EXPECT_EQ(table(3, K, 2, I), Action::Update);
  EXPECT_EQ(table(2, K, 3, I), Action::Leave);
  EXPECT_EQ(table(2, K, 3, I, Stamps().newer(K).newer(I)), Action::Leave);
  EXPECT_EQ(table(3, K, 2, I, Stamps().older(K).older(I)), Action::Update);
  EXPECT_EQ(table(2, K, 2, I), Action::Leave);  // equal bids: the lower index (i = 0) keeps it
  // The receiver already credits k, or nobody: take k's bid.
  EXPECT_EQ(table(1, K, 4, K), Action::Update);
  EXPECT_EQ(table(1, K, 0, NONE), Action::Update);
  // The receiver credits m: k's claim wins with newer news of m or a higher bid.
  EXPECT_EQ(table(1, K, 4, M, Stamps().newer(M)), Action::Update);
  EXPECT_EQ(table(5, K, 4, M, Stamps().older(M)), Action::Update);
  EXPECT_EQ(table(1, K, 4, M, Stamps().older(M)), Action::Leave);
}

TEST(CbbaConsensus, SenderCreditsTheReceiver) {
  EXPECT_EQ(table(3, I, 3, I), Action::Leave);
  EXPECT_EQ(table(3, I, 4, K), Action::Reset);  // k thinks i wins, i thinks k wins: nobody knows
  EXPECT_EQ(table(3, I, 4, M, Stamps().newer(M)), Action::Reset);
  EXPECT_EQ(table(3, I, 4, M, Stamps().older(M)), Action::Leave);
  EXPECT_EQ(table(3, I, 0, NONE), Action::Leave);
}

TEST(CbbaConsensus, SenderCreditsAThirdAgent) {
  // i claims the task, k credits m: m's bid must be both newer and higher.
  EXPECT_EQ(table(5, M, 3, I, Stamps().newer(M)), Action::Update);
  EXPECT_EQ(table(2, M, 3, I, Stamps().newer(M)), Action::Leave);
  EXPECT_EQ(table(5, M, 3, I, Stamps().older(M)), Action::Leave);
  // i credits k, k credits m: k knows best about its own loss.
  EXPECT_EQ(table(2, M, 3, K, Stamps().newer(M)), Action::Update);
  EXPECT_EQ(table(2, M, 3, K, Stamps().older(M)), Action::Reset);
  // Both credit m: the newer information about m.
  EXPECT_EQ(table(2, M, 3, M, Stamps().newer(M)), Action::Update);
  EXPECT_EQ(table(2, M, 3, M, Stamps().older(M)), Action::Leave);
  // i credits nobody.
  EXPECT_EQ(table(2, M, 0, NONE, Stamps().newer(M)), Action::Update);
  EXPECT_EQ(table(2, M, 0, NONE, Stamps().older(M)), Action::Leave);
}

TEST(CbbaConsensus, SenderAndReceiverCreditDifferentThirdAgents) {
  // k credits m, i credits n.
  EXPECT_EQ(table(1, M, 4, N, Stamps().newer(M).newer(N)), Action::Update);  // newer about both
  EXPECT_EQ(table(5, M, 4, N, Stamps().newer(M).older(N)), Action::Update);  // newer about m, higher
  EXPECT_EQ(table(1, M, 4, N, Stamps().newer(M).older(N)), Action::Leave);   // newer about m, lower
  EXPECT_EQ(table(1, M, 4, N, Stamps().older(M).newer(N)), Action::Reset);   // newer about n only
  EXPECT_EQ(table(5, M, 4, N, Stamps().older(M).older(N)), Action::Leave);   // older about both
}

TEST(CbbaConsensus, SenderKnowsNoWinner) {
  EXPECT_EQ(table(0, NONE, 3, I), Action::Leave);
  EXPECT_EQ(table(0, NONE, 3, K), Action::Update);  // k itself says it does not hold the task
  EXPECT_EQ(table(0, NONE, 3, M, Stamps().newer(M)), Action::Update);
  EXPECT_EQ(table(0, NONE, 3, M, Stamps().older(M)), Action::Leave);
  EXPECT_EQ(table(0, NONE, 0, NONE), Action::Leave);
}

// ---------------------------------------------------------------- the solver

TEST(CbbaSolver, TwoAgentsClaimingOneTaskResolveToTheHigherBid) {
  // Agent 1 values the single task more; after one exchange agent 0 releases it.
  const PathScore score = [](int agent, std::span<const int> path) { return path.empty() ? 0.0 : 1.0 + agent; };
  Solver solver(2, 1, score, CommGraph::make(GraphKind::Full, 2), {});
  EXPECT_TRUE(solver.build_bundle(0));
  EXPECT_TRUE(solver.build_bundle(1));
  EXPECT_EQ(solver.state(0).bundle, (std::vector<int>{0}));
  EXPECT_EQ(solver.state(1).bundle, (std::vector<int>{0}));
  solver.exchange();
  EXPECT_TRUE(solver.state(0).bundle.empty());
  EXPECT_EQ(solver.state(0).z[0], 1);
  EXPECT_EQ(solver.state(0).y[0], 2.0);
  EXPECT_EQ(solver.state(1).bundle, (std::vector<int>{0}));
  EXPECT_FALSE(solver.build_bundle(0)) << "agent 0 cannot outbid 2.0";
  const Result result = solver.run();
  EXPECT_TRUE(result.converged);
  EXPECT_EQ(result.winners, (std::vector<int>{1}));
  EXPECT_DOUBLE_EQ(result.total_score, 2.0);
}

TEST(CbbaSolver, EqualBidsGoToTheLowerIndexOnEveryGraph) {
  const PathScore score = [](int, std::span<const int> path) { return static_cast<double>(path.size()); };
  for (auto kind : {GraphKind::Full, GraphKind::Ring, GraphKind::Line}) {
    const Result result = solve(4, 2, score, CommGraph::make(kind, 4), {});
    EXPECT_TRUE(result.converged && result.conflict_free && result.consensus) << to_string(kind);
    EXPECT_EQ(result.winners, (std::vector<int>{0, 1})) << to_string(kind);
  }
}

TEST(CbbaSolver, ReleasesTheBundleFromTheFirstOutbidTaskOnward) {
  const PathScore score = [](int, std::span<const int> path) { return static_cast<double>(path.size()); };
  Solver solver(2, 4, score, CommGraph::make(GraphKind::Full, 2), Options{.bundle_size = 4});
  auto& state = solver.mutable_state(0);
  state.bundle = {3, 1, 0, 2};
  state.path = {0, 1, 2, 3};
  state.bids = {4, 3, 2, 1};
  state.y = {2, 3, 1, 4};
  state.z = {0, 0, 0, 0};
  // Agent 1 outbid agent 0 on task 1 (second in the bundle) and on task 2 (fourth).
  state.y[1] = 7;
  state.z[1] = 1;
  state.y[2] = 6;
  state.z[2] = 1;
  EXPECT_TRUE(solver.release_bundle(0));
  EXPECT_EQ(state.bundle, (std::vector<int>{3}));
  EXPECT_EQ(state.path, (std::vector<int>{3}));
  EXPECT_EQ(state.bids, (std::vector<double>{4}));
  // Task 0 came after the lost task: its bid was void and is reset; what agent 0 learnt about
  // tasks 1 and 2 from agent 1 stays.
  EXPECT_EQ(state.z, (std::vector<int>{NONE, 1, 1, 0}));
  EXPECT_EQ(state.y, (std::vector<double>{0, 7, 6, 4}));
  EXPECT_FALSE(solver.release_bundle(0));
}

TEST(CbbaSolver, ConvergesConflictFreeOnRandomInstancesForEveryGraph) {
  Rng rng(2009);
  for (auto kind : {GraphKind::Full, GraphKind::Ring, GraphKind::Line}) {
    int max_rounds_used = 0;
    for (int trial = 0; trial < 60; ++trial) {
      const auto instance = random_instance(rng, 8, 24, 5, 1000 + trial);
      Options options;
      options.bundle_size = instance.bundle_size;
      const Result result =
          solve(instance.agents, instance.tasks, score_of(instance), CommGraph::make(kind, instance.agents), options);
      const std::string where = to_string(kind) + " trial " + std::to_string(trial) + " (" +
                                std::to_string(instance.agents) + " agents, " + std::to_string(instance.tasks) +
                                " tasks, L=" + std::to_string(instance.bundle_size) + ")";
      expect_valid_assignment(result, instance, where);
      // Under DMG CBBA reproduces the sequential greedy assignment, whatever the graph.
      EXPECT_NEAR(result.total_score, sequential_greedy(instance), 1e-9) << where;
      // Every task is taken while some agent has room (all scores are positive).
      int assigned = 0;
      for (int winner : result.winners) assigned += winner != NONE;
      EXPECT_EQ(assigned, std::min(instance.tasks, instance.agents * instance.bundle_size)) << where;
      max_rounds_used = std::max(max_rounds_used, result.rounds);
    }
    std::printf("[cbba] %s graph: at most %d rounds over 60 random instances\n", to_string(kind).c_str(),
                max_rounds_used);
  }
}

TEST(CbbaSolver, AtLeastHalfTheOptimumOnSmallInstances) {
  // The same instances for every graph.
  for (auto kind : {GraphKind::Full, GraphKind::Ring, GraphKind::Line}) {
    double ratio_sum = 0.0, worst = 1.0;
    const int trials = 200;
    for (int trial = 0; trial < trials; ++trial) {
      Rng rng(42 + trial);
      TaskAllocationConfig config;
      config.agents = static_cast<int>(rng.uniform_int(2, 4));
      config.tasks = static_cast<int>(rng.uniform_int(3, 7));
      config.bundle_size = static_cast<int>(rng.uniform_int(1, 3));
      config.discount = rng.uniform(0.3, 1.0);
      config.length_scale = rng.uniform(0.2, 1.0);
      if (std::pow(config.agents + 1.0, config.tasks) > 40000) config.tasks = 5;
      const auto instance = TaskAllocationInstance::generate(config, 5000 + trial);
      Options options;
      options.bundle_size = instance.bundle_size;
      const Result result =
          solve(instance.agents, instance.tasks, score_of(instance), CommGraph::make(kind, instance.agents), options);
      ASSERT_TRUE(result.converged && result.conflict_free);
      const double optimum = brute_force_optimum(instance);
      ASSERT_GT(optimum, 0.0);
      EXPECT_LE(result.total_score, optimum + 1e-9);
      const double ratio = result.total_score / optimum;
      EXPECT_GE(ratio, 0.5) << to_string(kind) << " trial " << trial;
      ratio_sum += ratio;
      worst = std::min(worst, ratio);
    }
    std::printf("[cbba] %s graph: CBBA / brute-force optimum over %d small instances: mean %.4f, worst %.4f\n",
                to_string(kind).c_str(), trials, ratio_sum / trials, worst);
  }
}

TEST(CbbaSolver, BidWarpingKeepsNonDmgScoresConvergent) {
  // A score with synergy (every task after the first is worth more): no DMG.
  Rng rng(7);
  for (auto kind : {GraphKind::Full, GraphKind::Ring, GraphKind::Line}) {
    for (int trial = 0; trial < 30; ++trial) {
      const int agents = static_cast<int>(rng.uniform_int(2, 6)), tasks = static_cast<int>(rng.uniform_int(2, 12));
      std::vector<double> base(static_cast<std::size_t>(agents) * tasks);
      for (auto& b : base) b = rng.uniform(0.1, 1.0);
      const PathScore score = [&](int agent, std::span<const int> path) {
        double total = 0.0;
        for (std::size_t n = 0; n < path.size(); ++n) total += base[agent * tasks + path[n]] * (1.0 + 0.5 * n);
        return total;
      };
      Options options;
      options.bundle_size = 3;
      options.warp_bids = true;
      const Result result = solve(agents, tasks, score, CommGraph::make(kind, agents), options);
      EXPECT_TRUE(result.converged && result.conflict_free && result.consensus) << to_string(kind) << " " << trial;
    }
  }
}

TEST(CbbaSolver, RefusesBadArguments) {
  const PathScore score = [](int, std::span<const int>) { return 0.0; };
  EXPECT_THAT(error_of([&] { Solver(3, 2, score, CommGraph::make(GraphKind::Full, 2), {}); }), HasSubstr("expected 3"));
  EXPECT_THAT(error_of([&] { Solver(2, 2, score, CommGraph::make(GraphKind::Full, 2), Options{.bundle_size = 0}); }),
              HasSubstr("bundle_size"));
  EXPECT_THAT(error_of([&] { Solver(2, 2, PathScore{}, CommGraph::make(GraphKind::Full, 2), {}); }),
              HasSubstr("no score"));
}

TEST(CbbaSolver, StopsAtTheRoundLimit) {
  Rng rng(3);
  const auto instance = random_instance(rng, 8, 20, 4, 77);
  Options options;
  options.bundle_size = instance.bundle_size;
  options.max_rounds = 1;
  const Result result = solve(instance.agents, instance.tasks, score_of(instance),
                              CommGraph::make(GraphKind::Line, instance.agents), options);
  EXPECT_EQ(result.rounds, 1);
  if (instance.agents > 1) {
    EXPECT_FALSE(result.converged);
  }
}

}  // namespace
}  // namespace marl::cbba
