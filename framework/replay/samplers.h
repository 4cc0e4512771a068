#pragma once
// Index samplers for replay. A sampler decides which stored slots a learner trains on and with
// what importance weight; the storage only holds the data. Every sampler offers the same
// calls, so learners are templated on the sampler (see replay_buffer.h):
//   on_add(slot)                                   a transition was written to `slot`
//   sample(size, batch, rng, beta, out)            draw into `out` from slots [0, size)
//   save(writer) / load(reader)                    checkpoint the sampler's own state
//   kPrioritized                                   true when update_priorities exists

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "framework/core/rng.h"
#include "framework/replay/replay_storage.h"
#include "framework/replay/segment_tree.h"

namespace marl {

class BinaryReader;
class BinaryWriter;

// The result of one draw: `groups` batches of `batch` slots (groups == 1 when all agents share
// one batch, num_agents when each agent draws its own), with one importance weight per slot.
struct SampledIndices {
  std::size_t batch = 0;
  std::size_t groups = 1;
  std::vector<std::size_t> slots;  // [groups, batch]
  std::vector<float> weights;      // [groups, batch], max-normalised; all 1 for uniform sampling

  GatherIndices gather_indices() const { return GatherIndices{slots, batch, groups}; }
  // Group g's slots and weights (g < groups).
  std::span<const std::size_t> group_slots(std::size_t g) const {
    return std::span<const std::size_t>(slots).subspan(g * batch, batch);
  }
  std::span<const float> group_weights(std::size_t g) const {
    return std::span<const float>(weights).subspan(g * batch, batch);
  }
};

// Uniform sampling with replacement; stateless.
class UniformSampler {
 public:
  static constexpr bool kPrioritized = false;

  void on_add(std::size_t /*slot*/) {}
  // `batch` slots uniformly from [0, size), size > 0. `beta` is unused (importance weights are
  // all 1); it is in the signature so that learners call every sampler the same way.
  void sample(std::size_t size, std::size_t batch, Rng& rng, double beta, SampledIndices& out) const;
  void save(BinaryWriter& writer) const;
  void load(BinaryReader& reader);
};

// How prioritised replay keeps priorities for a multi-agent transition.
enum class PriorityMode {
  kPerAgent,    // one sum/min tree pair per agent over the shared storage; each agent draws its own batch
  kSharedMax,   // one priority per transition: the largest of the agents' |TD errors|
  kSharedMean,  // one priority per transition: the mean of the agents' |TD errors|
};

// "per_agent", "max", "mean".
PriorityMode parse_priority_mode(std::string_view name);
std::string_view priority_mode_name(PriorityMode mode);

struct PrioritizedConfig {
  double alpha = 0.6;     // priority exponent: P(i) = p_i^alpha / sum_k p_k^alpha (0: uniform)
  double epsilon = 1e-6;  // added to |TD error| so that no transition's priority is 0
  PriorityMode mode = PriorityMode::kSharedMax;
  double initial_max_priority = 1.0;  // priority given to the first transitions
};

// Proportional prioritised experience replay (Schaul et al., 2016):
//   P(i) = p_i^alpha / sum_k p_k^alpha,     w_i = (N * P(i))^-beta / max_j w_j,
// where max_j w_j = (N * P_min)^-beta comes from the min tree, so w_i = (p_i^alpha / min_k p_k^alpha)^-beta.
// Sampling is stratified: the total mass is cut into `batch` equal segments and one point is
// drawn uniformly inside each. New transitions get the group's largest priority seen so far,
// so each is replayed at least about once before its TD error is known.
class PrioritizedSampler {
 public:
  static constexpr bool kPrioritized = true;

  PrioritizedSampler(std::size_t capacity, int num_agents, PrioritizedConfig config = {});

  void on_add(std::size_t slot);
  // Fills `out` with `groups()` batches (one per agent in kPerAgent mode, else one shared)
  // and their importance weights for exponent `beta` (annealed by the caller from ~0.4 to 1).
  // `size` is the number of filled slots; it must equal the number of slots added so far
  // (capped at capacity).
  void sample(std::size_t size, std::size_t batch, Rng& rng, double beta, SampledIndices& out) const;

  // New priorities after a learning step. `group` is the agent in kPerAgent mode and 0 in the
  // shared modes; `slots` are that group's sampled slots.
  //   kPerAgent: td_errors has one entry per slot (the agent's TD error).
  //   shared modes: td_errors has either one entry per slot (an already joint TD error, e.g.
  //     from a mixing network) or num_agents entries per slot in agent-major order
  //     [num_agents, slots.size()] (as a batched per-agent network outputs them), reduced per
  //     slot by max or mean of |td|.
  // The priority is (reduced |td|) + epsilon. A slot listed twice keeps the last value.
  void update_priorities(std::size_t group, std::span<const std::size_t> slots,
                         std::span<const float> td_errors);

  std::size_t groups() const { return sum_trees_.size(); }
  std::size_t capacity() const { return capacity_; }
  int num_agents() const { return num_agents_; }
  // Slots [0, filled()) have priorities.
  std::size_t filled() const { return filled_; }
  const PrioritizedConfig& config() const { return config_; }
  // Raw priority p (before the alpha exponent) of a filled slot.
  double priority(std::size_t group, std::size_t slot) const;
  double max_priority(std::size_t group) const { return max_priorities_.at(group); }
  // P(slot) within the group, p^alpha / sum p^alpha.
  double probability(std::size_t group, std::size_t slot) const;
  const SumTree& sum_tree(std::size_t group) const { return sum_trees_.at(group); }
  const MinTree& min_tree(std::size_t group) const { return min_trees_.at(group); }

  // Writes the raw priorities of the filled slots and the max priorities; load() rebuilds the
  // trees with this sampler's alpha, so a run may resume with a different alpha. Capacity,
  // agent count and mode must match.
  void save(BinaryWriter& writer) const;
  void load(BinaryReader& reader);

 private:
  void set_priority(std::size_t group, std::size_t slot, double priority);

  std::size_t capacity_;
  int num_agents_;
  PrioritizedConfig config_;
  std::size_t filled_ = 0;                   // slots [0, filled_) have priorities
  std::vector<SumTree> sum_trees_;           // per group, leaves p^alpha
  std::vector<MinTree> min_trees_;           // per group, leaves p^alpha
  std::vector<std::vector<double>> priorities_;  // per group, raw p per slot
  std::vector<double> max_priorities_;       // per group, largest raw p so far
};

}  // namespace marl
