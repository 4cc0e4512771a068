#pragma once
// The consensus-based bundle algorithm (CBBA; Choi, Brunet & How, 2009, "Consensus-Based
// Decentralized Auctions for Robust Task Allocation"), as a generic component: no scenario,
// no torch. A scenario supplies the score of an agent's path (an ordered list of tasks); CBBA
// alternates
//
//   phase 1, bundle construction: each agent greedily adds the task of highest marginal score
//     (the best insertion of the task into its path) among those it can outbid, until its
//     bundle holds `bundle_size` tasks or no task is left that it can outbid;
//   phase 2, consensus: each agent sends its winning bids y, winners z and time stamps s to its
//     neighbours on the communication graph; the receiver updates, resets or leaves each task by
//     the published decision table (Table 1 of the paper), and releases its bundle from the
//     first task it was outbid on onward,
//
// until no agent's bundle, bids or winners change for a diameter's worth of rounds (the graph's
// diameter) or the round limit is reached. With scores that have diminishing marginal gains
// (DMG) CBBA converges to the sequential greedy assignment, which is conflict-free and within
// 50% of the optimum.
//
// Ties between equal bids go to the lower agent index, everywhere, so that ties cannot stall
// the consensus.

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

namespace marl::cbba {

inline constexpr int kNoAgent = -1;

// ---------------------------------------------------------------- communication graphs

enum class GraphKind { Full, Ring, Line };
// "full", "ring", "line" (throws marl::Error naming the choices otherwise).
GraphKind parse_graph_kind(const std::string& name);
std::string to_string(GraphKind kind);

// An undirected communication graph: agent i hears agent k in a round when they are neighbours.
class CommGraph {
 public:
  // The full graph (everyone hears everyone), the ring (0-1-...-(n-1)-0) or the line (0-1-...-(n-1)).
  static CommGraph make(GraphKind kind, int agents);
  // A custom graph from neighbour lists; throws marl::Error unless it is symmetric, without
  // self-loops and connected.
  explicit CommGraph(std::vector<std::vector<int>> neighbours);

  int size() const { return static_cast<int>(neighbours_.size()); }
  const std::vector<int>& neighbours(int agent) const { return neighbours_[agent]; }
  bool adjacent(int a, int b) const;
  // The longest shortest path (0 for a single agent): rounds for news to reach everyone.
  int diameter() const { return diameter_; }

 private:
  std::vector<std::vector<int>> neighbours_;
  int diameter_ = 0;
};

// ---------------------------------------------------------------- scores and state

// The score of `agent` executing `path` in that order (an empty path scores 0). CBBA's
// marginal score of task j for agent i is max over insertion positions n of
// score(i, path ⊕_n j) - score(i, path); a task whose marginal score is not positive is never
// bid on (a way to make a task ineligible for an agent).
using PathScore = std::function<double(int agent, std::span<const int> path)>;

struct Options {
  int bundle_size = 1;     // L: the most tasks one agent's bundle holds
  int max_rounds = 1000;   // round limit (one round: bundle construction, then one exchange)
  // Bid warping (Johnson, Ponda, Choi & How, 2012; not in the 2009 paper): an agent's bid on a
  // task is capped by its bid on the previous task of its bundle, which keeps the consensus
  // convergent for scores that violate DMG. Without effect when the scores have DMG.
  bool warp_bids = false;
};

// What one agent knows and holds; y, z are per task, s per agent.
struct AgentState {
  std::vector<int> bundle;    // tasks in the order they were added
  std::vector<int> path;      // the same tasks in execution order
  std::vector<double> bids;   // bundle[n]'s own marginal score when it was added
  std::vector<double> y;      // winning bid per task, as this agent believes (0: none)
  std::vector<int> z;         // winner per task (kNoAgent: none)
  std::vector<double> s;      // time stamp of the latest information from each agent
};

// True when bid (y_a, agent z_a) beats (y_b, agent z_b): the higher bid, equal bids to the
// lower agent index; any positive bid beats "no winner".
bool outbids(double y_a, int z_a, double y_b, int z_b);

// ---------------------------------------------------------------- the decision table

enum class Action { Update, Reset, Leave };
std::string to_string(Action action);

// The receiver action of Table 1 (Choi, Brunet & How, 2009) for one task: `receiver` i holds
// (y_i, z_i) and time stamps s_i, the message from `sender` k carries (y_k, z_k) and s_k.
// Update: y_i = y_k, z_i = z_k; Reset: y_i = 0, z_i = none; Leave: unchanged. A comparison of
// bids uses outbids() (ties to the lower agent index).
Action decide(int receiver, int sender, double y_k, int z_k, std::span<const double> s_k, double y_i, int z_i,
              std::span<const double> s_i);

// ---------------------------------------------------------------- the solver

struct Result {
  std::vector<std::vector<int>> bundles;  // per agent, in the order added
  std::vector<std::vector<int>> paths;    // per agent, in execution order
  std::vector<int> winners;               // per task: the agent whose bundle holds it, or kNoAgent
  std::vector<double> winning_bids;       // per task: that agent's bid (0: unassigned)
  std::vector<double> agent_scores;       // score(i, paths[i])
  double total_score = 0.0;
  int rounds = 0;              // rounds run
  bool converged = false;      // stable for a diameter's worth of rounds within the limit
  bool consensus = false;      // every agent ended with the same winners z
  bool conflict_free = false;  // no task in two bundles
  std::int64_t messages = 0;   // messages sent (one per agent per neighbour per round)
};

class Solver {
 public:
  Solver(int agents, int tasks, PathScore score, CommGraph graph, Options options);

  // Runs rounds until convergence or the round limit, from the current state.
  Result run();

  // The two phases, exposed for tests and for scenarios that interleave them with their own
  // steps. build_bundle is phase 1 for one agent (returns whether its bundle changed);
  // exchange() is one synchronous round of phase 2 for all agents (everyone sends its state of
  // the round's start), followed by every agent's bundle release.
  bool build_bundle(int agent);
  void exchange();

  // The receiver side of one message, task by task (Table 1), followed by nothing else: the
  // time stamps and the bundle release are exchange()'s. Returns the number of tasks changed.
  int receive(int receiver, int sender, const AgentState& message);
  // Releases agent's bundle from the first task it no longer wins onward (those after it are
  // reset: y = 0, z = none). Returns whether anything was released.
  bool release_bundle(int agent);

  const AgentState& state(int agent) const { return agents_[agent]; }
  AgentState& mutable_state(int agent) { return agents_[agent]; }
  const CommGraph& graph() const { return graph_; }
  int time() const { return time_; }
  Result result() const;

 private:
  // Best insertion of `task` into `path`: the position and the marginal score.
  std::pair<int, double> best_insertion(int agent, const std::vector<int>& path, double path_score, int task) const;

  int num_agents_, num_tasks_;
  PathScore score_;
  CommGraph graph_;
  Options options_;
  std::vector<AgentState> agents_;
  int time_ = 0;
  int rounds_ = 0;
  bool converged_ = false;
  std::int64_t messages_ = 0;
};

// Convenience: a fresh solver run to the end.
Result solve(int agents, int tasks, const PathScore& score, const CommGraph& graph, const Options& options);

}  // namespace marl::cbba
