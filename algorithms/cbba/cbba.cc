#include "algorithms/cbba/cbba.h"

#include <algorithm>
#include <deque>
#include <limits>
#include <set>
#include <tuple>

#include "framework/core/error.h"

namespace marl::cbba {

// ---------------------------------------------------------------- graphs

GraphKind parse_graph_kind(const std::string& name) {
  if (name == "full") return GraphKind::Full;
  if (name == "ring") return GraphKind::Ring;
  if (name == "line") return GraphKind::Line;
  throw Error("cbba: unknown communication graph '" + name + "' (one of \"full\", \"ring\", \"line\")");
}

std::string to_string(GraphKind kind) {
  switch (kind) {
    case GraphKind::Full: return "full";
    case GraphKind::Ring: return "ring";
    case GraphKind::Line: return "line";
  }
  return "?";
}

CommGraph CommGraph::make(GraphKind kind, int agents) {
  if (agents < 1) throw Error("cbba: a communication graph needs at least one agent");
  std::vector<std::set<int>> sets(agents);
  auto link = [&](int a, int b) {
    if (a == b) return;
    sets[a].insert(b);
    sets[b].insert(a);
  };
  for (int a = 0; a < agents; ++a) {
    switch (kind) {
      case GraphKind::Full:
        for (int b = a + 1; b < agents; ++b) link(a, b);
        break;
      case GraphKind::Ring:
        link(a, (a + 1) % agents);
        break;
      case GraphKind::Line:
        if (a + 1 < agents) link(a, a + 1);
        break;
    }
  }
  std::vector<std::vector<int>> neighbours(agents);
  for (int a = 0; a < agents; ++a) neighbours[a].assign(sets[a].begin(), sets[a].end());
  return CommGraph(std::move(neighbours));
}

CommGraph::CommGraph(std::vector<std::vector<int>> neighbours) : neighbours_(std::move(neighbours)) {
  const int n = size();
  if (n < 1) throw Error("cbba: a communication graph needs at least one agent");
  for (int a = 0; a < n; ++a) {
    std::sort(neighbours_[a].begin(), neighbours_[a].end());
    for (std::size_t index = 0; index < neighbours_[a].size(); ++index) {
      const int b = neighbours_[a][index];
      if (b < 0 || b >= n) throw Error("cbba: agent " + std::to_string(a) + " has neighbour " + std::to_string(b) + " outside the graph");
      if (b == a) throw Error("cbba: agent " + std::to_string(a) + " is its own neighbour");
      if (index > 0 && neighbours_[a][index - 1] == b)
        throw Error("cbba: agent " + std::to_string(a) + " lists neighbour " + std::to_string(b) + " twice");
    }
  }
  for (int a = 0; a < n; ++a)
    for (int b : neighbours_[a])
      if (!adjacent(b, a))
        throw Error("cbba: the communication graph is not symmetric (" + std::to_string(a) + " hears " +
                    std::to_string(b) + " but not the other way round)");
  // Diameter by breadth-first search from every agent.
  diameter_ = 0;
  for (int source = 0; source < n; ++source) {
    std::vector<int> distance(n, -1);
    std::deque<int> queue{source};
    distance[source] = 0;
    while (!queue.empty()) {
      const int a = queue.front();
      queue.pop_front();
      for (int b : neighbours_[a])
        if (distance[b] < 0) {
          distance[b] = distance[a] + 1;
          queue.push_back(b);
        }
    }
    for (int a = 0; a < n; ++a) {
      if (distance[a] < 0)
        throw Error("cbba: the communication graph is not connected (agent " + std::to_string(a) +
                    " cannot hear agent " + std::to_string(source) + ")");
      diameter_ = std::max(diameter_, distance[a]);
    }
  }
}

bool CommGraph::adjacent(int a, int b) const {
  return std::binary_search(neighbours_[a].begin(), neighbours_[a].end(), b);
}

// ---------------------------------------------------------------- bids and the decision table

bool outbids(double y_a, int z_a, double y_b, int z_b) {
  if (z_a == kNoAgent) return false;
  if (z_b == kNoAgent) return true;
  if (y_a != y_b) return y_a > y_b;
  return z_a < z_b;
}

std::string to_string(Action action) {
  switch (action) {
    case Action::Update: return "update";
    case Action::Reset: return "reset";
    case Action::Leave: return "leave";
  }
  return "?";
}

Action decide(int i, int k, double y_k, int z_k, std::span<const double> s_k, double y_i, int z_i,
              std::span<const double> s_i) {
  // newer(m): the sender's information about agent m is more recent than the receiver's.
  auto newer = [&](int m) { return s_k[m] > s_i[m]; };
  const bool better = outbids(y_k, z_k, y_i, z_i);
  const bool none_i = z_i == kNoAgent;

  if (z_k == k) {  // the sender thinks it wins the task itself
    if (z_i == i) return better ? Action::Update : Action::Leave;
    if (z_i == k || none_i) return Action::Update;
    return newer(z_i) || better ? Action::Update : Action::Leave;  // z_i = m
  }
  if (z_k == i) {  // the sender thinks the receiver wins
    if (z_i == i || none_i) return Action::Leave;
    if (z_i == k) return Action::Reset;
    return newer(z_i) ? Action::Reset : Action::Leave;  // z_i = m
  }
  if (z_k == kNoAgent) {  // the sender knows of no winner
    if (z_i == i || none_i) return Action::Leave;
    if (z_i == k) return Action::Update;
    return newer(z_i) ? Action::Update : Action::Leave;  // z_i = m
  }
  // The sender thinks a third agent m wins.
  const int m = z_k;
  if (z_i == i) return newer(m) && better ? Action::Update : Action::Leave;
  if (z_i == k) return newer(m) ? Action::Update : Action::Reset;
  if (z_i == m || none_i) return newer(m) ? Action::Update : Action::Leave;
  const int n = z_i;  // a fourth agent
  if (newer(m) && newer(n)) return Action::Update;
  if (newer(m) && better) return Action::Update;
  if (newer(n) && s_i[m] > s_k[m]) return Action::Reset;
  return Action::Leave;
}

// ---------------------------------------------------------------- the solver

Solver::Solver(int agents, int tasks, PathScore score, CommGraph graph, Options options)
    : num_agents_(agents), num_tasks_(tasks), score_(std::move(score)), graph_(std::move(graph)), options_(options) {
  if (agents < 1) throw Error("cbba: needs at least one agent");
  if (tasks < 0) throw Error("cbba: negative task count");
  if (graph_.size() != agents)
    throw Error("cbba: the communication graph has " + std::to_string(graph_.size()) + " agents, expected " +
                std::to_string(agents));
  if (options_.bundle_size < 1) throw Error("cbba: bundle_size must be at least 1");
  if (options_.max_rounds < 1) throw Error("cbba: max_rounds must be at least 1");
  if (!score_) throw Error("cbba: no score function");
  agents_.resize(agents);
  for (auto& agent : agents_) {
    agent.y.assign(tasks, 0.0);
    agent.z.assign(tasks, kNoAgent);
    agent.s.assign(agents, 0.0);
  }
}

std::pair<int, double> Solver::best_insertion(int agent, const std::vector<int>& path, double path_score,
                                              int task) const {
  std::vector<int> candidate(path.size() + 1);
  int best_position = -1;
  double best_gain = -std::numeric_limits<double>::infinity();
  for (std::size_t position = 0; position <= path.size(); ++position) {
    std::copy(path.begin(), path.begin() + position, candidate.begin());
    candidate[position] = task;
    std::copy(path.begin() + position, path.end(), candidate.begin() + position + 1);
    const double gain = score_(agent, candidate) - path_score;
    if (gain > best_gain) {
      best_gain = gain;
      best_position = static_cast<int>(position);
    }
  }
  return {best_position, best_gain};
}

bool Solver::build_bundle(int agent) {
  AgentState& state = agents_[agent];
  bool changed = false;
  std::vector<char> in_bundle(num_tasks_, 0);
  for (int task : state.bundle) in_bundle[task] = 1;
  while (static_cast<int>(state.bundle.size()) < options_.bundle_size) {
    const double path_score = score_(agent, state.path);
    int best_task = -1, best_position = -1;
    double best_bid = 0.0;
    for (int task = 0; task < num_tasks_; ++task) {
      if (in_bundle[task]) continue;
      auto [position, gain] = best_insertion(agent, state.path, path_score, task);
      if (!(gain > 0.0)) continue;
      if (options_.warp_bids && !state.bids.empty()) gain = std::min(gain, state.bids.back());
      // h_ij: the agent can outbid the winner it knows of (ties to the lower index).
      if (!outbids(gain, agent, state.y[task], state.z[task])) continue;
      if (best_task < 0 || gain > best_bid) {
        best_task = task;
        best_position = position;
        best_bid = gain;
      }
    }
    if (best_task < 0) break;
    state.bundle.push_back(best_task);
    state.bids.push_back(best_bid);
    state.path.insert(state.path.begin() + best_position, best_task);
    state.y[best_task] = best_bid;
    state.z[best_task] = agent;
    in_bundle[best_task] = 1;
    changed = true;
  }
  return changed;
}

int Solver::receive(int receiver, int sender, const AgentState& message) {
  AgentState& state = agents_[receiver];
  int changed = 0;
  for (int task = 0; task < num_tasks_; ++task) {
    const Action action = decide(receiver, sender, message.y[task], message.z[task], message.s, state.y[task],
                                 state.z[task], state.s);
    if (action == Action::Update) {
      if (state.y[task] != message.y[task] || state.z[task] != message.z[task]) ++changed;
      state.y[task] = message.y[task];
      state.z[task] = message.z[task];
    } else if (action == Action::Reset) {
      if (state.y[task] != 0.0 || state.z[task] != kNoAgent) ++changed;
      state.y[task] = 0.0;
      state.z[task] = kNoAgent;
    }
  }
  return changed;
}

bool Solver::release_bundle(int agent) {
  AgentState& state = agents_[agent];
  std::size_t first_lost = state.bundle.size();
  for (std::size_t n = 0; n < state.bundle.size(); ++n)
    if (state.z[state.bundle[n]] != agent) {
      first_lost = n;
      break;
    }
  if (first_lost == state.bundle.size()) return false;
  // The bids after the first lost task assumed it in the path: they are void. Tasks this agent
  // still believes it wins are reset; what it learnt from others about them stays.
  for (std::size_t n = first_lost + 1; n < state.bundle.size(); ++n) {
    const int task = state.bundle[n];
    if (state.z[task] == agent) {
      state.y[task] = 0.0;
      state.z[task] = kNoAgent;
    }
  }
  std::vector<char> dropped(num_tasks_, 0);
  for (std::size_t n = first_lost; n < state.bundle.size(); ++n) dropped[state.bundle[n]] = 1;
  state.bundle.resize(first_lost);
  state.bids.resize(first_lost);
  std::erase_if(state.path, [&](int task) { return dropped[task] != 0; });
  return true;
}

void Solver::exchange() {
  ++time_;
  const double now = static_cast<double>(time_);
  for (int a = 0; a < num_agents_; ++a) agents_[a].s[a] = now;
  const std::vector<AgentState> messages = agents_;  // everyone sends its state of the round's start
  for (int receiver = 0; receiver < num_agents_; ++receiver) {
    for (int sender : graph_.neighbours(receiver)) {
      const AgentState& message = messages[sender];
      receive(receiver, sender, message);
      // Time stamps: the sender was heard now; about the others, the newer of the two.
      auto& s = agents_[receiver].s;
      for (int m = 0; m < num_agents_; ++m) s[m] = std::max(s[m], message.s[m]);
      s[sender] = now;
      ++messages_;
    }
  }
  for (int a = 0; a < num_agents_; ++a) release_bundle(a);
}

Result Solver::run() {
  const int needed = std::max(1, graph_.diameter());
  int stable = 0;
  auto snapshot = [&] {
    std::vector<std::tuple<std::vector<int>, std::vector<double>, std::vector<int>>> out;
    out.reserve(agents_.size());
    for (const auto& agent : agents_) out.emplace_back(agent.bundle, agent.y, agent.z);
    return out;
  };
  converged_ = false;
  for (int round = 0; round < options_.max_rounds; ++round) {
    const auto before = snapshot();
    for (int agent = 0; agent < num_agents_; ++agent) build_bundle(agent);
    exchange();
    ++rounds_;
    stable = snapshot() == before ? stable + 1 : 0;
    if (stable >= needed) {
      converged_ = true;
      break;
    }
  }
  return result();
}

Result Solver::result() const {
  Result result;
  result.rounds = rounds_;
  result.converged = converged_;
  result.messages = messages_;
  result.winners.assign(num_tasks_, kNoAgent);
  result.winning_bids.assign(num_tasks_, 0.0);
  result.conflict_free = true;
  for (int agent = 0; agent < num_agents_; ++agent) {
    const AgentState& state = agents_[agent];
    result.bundles.push_back(state.bundle);
    result.paths.push_back(state.path);
    for (std::size_t n = 0; n < state.bundle.size(); ++n) {
      const int task = state.bundle[n];
      if (result.winners[task] != kNoAgent) result.conflict_free = false;
      result.winners[task] = agent;
      result.winning_bids[task] = state.bids[n];
    }
    const double score = score_(agent, state.path);
    result.agent_scores.push_back(score);
    result.total_score += score;
  }
  result.consensus = true;
  for (int agent = 1; agent < num_agents_; ++agent)
    if (agents_[agent].z != agents_[0].z) result.consensus = false;
  return result;
}

Result solve(int agents, int tasks, const PathScore& score, const CommGraph& graph, const Options& options) {
  Solver solver(agents, tasks, score, graph, options);
  return solver.run();
}

}  // namespace marl::cbba
