#pragma once
// The exhaustive joint-association search of the centralised full-information planner, as a
// generic component (no scenario, no torch). Every agent has a list of candidates (its top-K,
// e.g. the users it could serve, best first); a joint assignment gives each agent one of its
// candidates or none, and no candidate to two agents. A scenario-supplied evaluator says whether
// a joint assignment is feasible (e.g. every assigned user meets the SINR threshold under the
// interference of all the others) and gives its score. The search returns the feasible joint
// assignment that assigns the most agents, ties broken by the higher score, by depth-first
// search over the agents with pruning:
//
//   - count bound: the agents assigned so far plus the agents still to decide that have a
//     candidate cannot beat the best count found;
//   - monotone feasibility (option `monotone`, on by default): if a partial assignment (the
//     undecided agents set to none) is infeasible, so is every extension of it (true of SINR
//     rules, where a further transmission only adds interference), so the subtree is cut;
//   - score bound (option `scores_are_bounds`, with `monotone`): when an extension's score never
//     exceeds the partial assignment's score plus the added candidates' own `score`, a subtree
//     that can at best tie the count and cannot beat the score is cut.

#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <vector>

namespace marl::planner {

inline constexpr int kNone = -1;

struct Candidate {
  int id = 0;          // what the agent would be associated with (a user, a task), >= 0
  double score = 0.0;  // its score for this agent alone (an upper bound when scores_are_bounds)
};

// A joint assignment: per agent, a candidate id or kNone. The evaluator returns std::nullopt when
// the assignment is infeasible, else its total score.
using JointEvaluator = std::function<std::optional<double>(std::span<const int> assignment)>;

struct SearchOptions {
  bool monotone = true;
  bool scores_are_bounds = false;
  std::int64_t max_nodes = 0;  // search nodes before giving up with the best so far (0: no limit)
};

struct SearchResult {
  std::vector<int> assignment;  // per agent: candidate id or kNone
  int assigned = 0;             // agents with a candidate (-1: not even the empty assignment is feasible)
  double score = 0.0;
  std::int64_t nodes = 0;        // search nodes visited
  std::int64_t evaluations = 0;  // evaluator calls
  bool complete = true;          // false when max_nodes cut the search short
};

// The best joint assignment (most agents assigned, then highest score). An agent's candidate
// list may be empty (it can only be none); ids repeated within one list are an error.
SearchResult search_joint_association(const std::vector<std::vector<Candidate>>& candidates,
                                      const JointEvaluator& evaluate, const SearchOptions& options = {});

// The k best entries of `scores` (ids = indices) with score > min_score, best first (ties: the
// lower index).
std::vector<Candidate> top_k(std::span<const double> scores, int k,
                             double min_score = -std::numeric_limits<double>::infinity());

}  // namespace marl::planner
