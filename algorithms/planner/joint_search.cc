#include "algorithms/planner/joint_search.h"

#include <algorithm>
#include <numeric>
#include <string>

#include "framework/core/error.h"

namespace marl::planner {
namespace {

class Search {
 public:
  Search(const std::vector<std::vector<Candidate>>& candidates, const JointEvaluator& evaluate,
         const SearchOptions& options)
      : candidates_(candidates), evaluate_(evaluate), options_(options), agents_(static_cast<int>(candidates.size())) {
    // Suffix sums over the agents still to decide: how many have a candidate, and their best scores.
    remaining_count_.assign(agents_ + 1, 0);
    remaining_best_.assign(agents_ + 1, 0.0);
    for (int agent = agents_ - 1; agent >= 0; --agent) {
      const auto& list = candidates_[agent];
      double best = 0.0;
      for (const auto& candidate : list) best = std::max(best, candidate.score);
      remaining_count_[agent] = remaining_count_[agent + 1] + (list.empty() ? 0 : 1);
      remaining_best_[agent] = remaining_best_[agent + 1] + best;
    }
    current_.assign(agents_, kNone);
  }

  SearchResult run() {
    result_.assignment = current_;
    result_.assigned = -1;
    // The empty assignment is the fallback (and, with monotone feasibility, the root's check).
    const auto root = evaluate();
    if (root) consider(0, *root);
    if (options_.monotone && !root) return finish();
    descend(0, 0, root.value_or(0.0));
    return finish();
  }

 private:
  std::optional<double> evaluate() {
    ++result_.evaluations;
    return evaluate_(current_);
  }

  void consider(int assigned, double score) {
    if (assigned > result_.assigned || (assigned == result_.assigned && score > result_.score)) {
      result_.assigned = assigned;
      result_.score = score;
      result_.assignment = current_;
    }
  }

  bool out_of_nodes() {
    if (options_.max_nodes > 0 && result_.nodes >= options_.max_nodes) {
      result_.complete = false;
      return true;
    }
    return false;
  }

  // Decides agents [agent, agents_); `assigned` of the earlier ones have a candidate and, with
  // monotone feasibility, the assignment so far is feasible with score `score`.
  void descend(int agent, int assigned, double score) {
    ++result_.nodes;
    if (agent == agents_) {
      if (!options_.monotone) {
        const auto value = evaluate();
        if (value) consider(assigned, *value);
      }
      return;
    }
    for (const auto& candidate : candidates_[agent]) {
      if (out_of_nodes()) return;
      if (!can_improve(agent + 1, assigned + 1, score + candidate.score)) continue;
      if (std::find(current_.begin(), current_.begin() + agent, candidate.id) != current_.begin() + agent) continue;
      current_[agent] = candidate.id;
      if (options_.monotone) {
        const auto value = evaluate();
        if (value) {
          consider(assigned + 1, *value);
          descend(agent + 1, assigned + 1, *value);
        }
      } else {
        descend(agent + 1, assigned + 1, 0.0);
      }
      current_[agent] = kNone;
    }
    // None for this agent.
    if (out_of_nodes()) return;
    if (can_improve(agent + 1, assigned, score)) descend(agent + 1, assigned, score);
  }

  // Whether deciding agents [next, agents_) on top of `assigned` agents (score at most
  // `score_bound` so far) can still beat the best found.
  bool can_improve(int next, int assigned, double score_bound) const {
    const int best = result_.assigned;
    const int most = assigned + remaining_count_[next];
    if (most < best) return false;
    if (most > best) return true;
    if (options_.monotone && options_.scores_are_bounds) return score_bound + remaining_best_[next] > result_.score;
    return true;
  }

  SearchResult finish() {
    if (result_.assigned < 0) {
      result_.assignment.assign(agents_, kNone);
      result_.score = 0.0;
    }
    return result_;
  }

  const std::vector<std::vector<Candidate>>& candidates_;
  const JointEvaluator& evaluate_;
  SearchOptions options_;
  int agents_;
  std::vector<int> remaining_count_;
  std::vector<double> remaining_best_;
  std::vector<int> current_;
  SearchResult result_;
};

}  // namespace

SearchResult search_joint_association(const std::vector<std::vector<Candidate>>& candidates,
                                      const JointEvaluator& evaluate, const SearchOptions& options) {
  if (!evaluate) throw Error("planner: no joint evaluator");
  for (std::size_t agent = 0; agent < candidates.size(); ++agent) {
    const auto& list = candidates[agent];
    for (std::size_t i = 0; i < list.size(); ++i) {
      if (list[i].id < 0)
        throw Error("planner: agent " + std::to_string(agent) + " has a negative candidate id " + std::to_string(list[i].id));
      for (std::size_t j = 0; j < i; ++j)
        if (list[j].id == list[i].id)
          throw Error("planner: agent " + std::to_string(agent) + " lists candidate " + std::to_string(list[i].id) + " twice");
    }
  }
  return Search(candidates, evaluate, options).run();
}

std::vector<Candidate> top_k(std::span<const double> scores, int k, double min_score) {
  std::vector<int> order(scores.size());
  std::iota(order.begin(), order.end(), 0);
  std::erase_if(order, [&](int i) { return !(scores[i] > min_score); });
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return scores[a] > scores[b]; });
  if (k >= 0 && static_cast<int>(order.size()) > k) order.resize(k);
  std::vector<Candidate> out;
  out.reserve(order.size());
  for (int i : order) out.push_back({i, scores[i]});
  return out;
}

}  // namespace marl::planner
