#pragma once
// Fixed-capacity ring of joint multi-agent transitions, stored as struct-of-arrays: every field
// is one contiguous array over all slots, so gathering a batch is a handful of memcpy calls per
// sampled slot and the result can be wrapped as a tensor without further copies.
//
// Slot layout (per slot, agents contiguous inside a slot):
//   observations       [num_agents, obs_dim]        float
//   masks              [num_agents, num_actions]    uint8 (1 = legal)
//   state              [state_dim]                  float
//   actions            [num_agents]                 int32
//   rewards            [num_agents]                 float
//   next_observations  [num_agents, obs_dim]        float
//   next_masks         [num_agents, num_actions]    uint8
//   next_state         [state_dim]                  float
//   terminated, truncated                           uint8 (0/1)
//
// The ring fills slots 0, 1, ..., capacity-1 and then overwrites the oldest, so slots
// [0, size()) are always the valid ones.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "framework/core/env.h"

namespace marl {

class BinaryReader;
class BinaryWriter;

// How agent fields are ordered in a gathered batch.
//   kTransitionMajor: [batch, num_agents, width]  (one joint transition per row)
//   kAgentMajor:      [num_agents, batch, width]  (one block per agent; what a batched
//                                                  per-agent network takes as [M, B, in])
enum class BatchLayout { kTransitionMajor, kAgentMajor };

// Which slots a gather reads. `slots` holds either `batch` slots shared by every agent, or
// num_agents * batch slots, agent a's own batch at [a*batch, (a+1)*batch) (per-agent
// prioritised sampling). The number of index groups (1 or num_agents) is `groups`.
struct GatherIndices {
  std::span<const std::size_t> slots;
  std::size_t batch = 0;
  std::size_t groups = 1;
};

// Caller-owned contiguous buffers for a whole batch. Agent fields follow the gather's layout;
// per-transition fields (state, flags) are [groups, batch, ...], which is just [batch, ...]
// when all agents share one index group.
struct ReplayBatch {
  std::vector<float> observations;        // [B, N, obs] or [N, B, obs]
  std::vector<std::uint8_t> masks;        // [B, N, A] or [N, B, A]
  std::vector<float> state;               // [G, B, state_dim]
  std::vector<std::int32_t> actions;      // [B, N] or [N, B]
  std::vector<float> rewards;             // [B, N] or [N, B]
  std::vector<float> next_observations;   // like observations
  std::vector<std::uint8_t> next_masks;   // like masks
  std::vector<float> next_state;          // [G, B, state_dim]
  std::vector<float> terminated;          // [G, B], 1.0 where the episode ended in a terminal state
  std::vector<float> truncated;           // [G, B], 1.0 where the horizon cut the episode
  std::size_t batch = 0;
  std::size_t groups = 1;
  BatchLayout layout = BatchLayout::kTransitionMajor;
};

// Whether a storage keeps the transitions' global state. A learner that never reads it (DQN,
// VDN) drops it: uavbs's state is as wide as all observations together, so keeping it would
// double the replay's memory, the copies of every add and the size of every checkpoint.
enum class GlobalState { kKept, kDropped };

class ReplayStorage {
 public:
  ReplayStorage(std::size_t capacity, int num_agents, int obs_dim, int num_actions, int state_dim);
  // Dimensions taken from an environment's spec. With GlobalState::kDropped, state_dim() is 0,
  // add() ignores the transitions' state, and load() also reads checkpoints that kept it.
  ReplayStorage(std::size_t capacity, const EnvSpec& spec, GlobalState state = GlobalState::kKept);

  // Copies one joint transition into the next slot (overwriting the oldest once full) and
  // returns that slot. Throws marl::Error when a span's length does not match the dimensions
  // or an action is outside [0, num_actions).
  std::size_t add(const TransitionView& transition);

  std::size_t size() const { return size_; }
  std::size_t capacity() const { return capacity_; }
  bool empty() const { return size_ == 0; }
  // The slot the next add() writes.
  std::size_t next_slot() const { return next_slot_; }
  // Transitions ever added (keeps counting after the ring wraps).
  std::uint64_t total_added() const { return total_added_; }
  void clear();

  int num_agents() const { return num_agents_; }
  int obs_dim() const { return obs_dim_; }
  int num_actions() const { return num_actions_; }
  int state_dim() const { return state_dim_; }

  // One slot's fields, for inspection and tests.
  TransitionView at(std::size_t slot) const;

  // Field gathers into caller-provided buffers whose sizes must match exactly (marl::Error
  // otherwise). Every slot must be < size().
  void gather_observations(const GatherIndices& indices, BatchLayout layout, std::span<float> out) const;
  void gather_next_observations(const GatherIndices& indices, BatchLayout layout, std::span<float> out) const;
  void gather_masks(const GatherIndices& indices, BatchLayout layout, std::span<std::uint8_t> out) const;
  void gather_next_masks(const GatherIndices& indices, BatchLayout layout, std::span<std::uint8_t> out) const;
  void gather_actions(const GatherIndices& indices, BatchLayout layout, std::span<std::int32_t> out) const;
  void gather_rewards(const GatherIndices& indices, BatchLayout layout, std::span<float> out) const;
  // Per-transition fields: [groups, batch, ...].
  void gather_state(const GatherIndices& indices, std::span<float> out) const;
  void gather_next_state(const GatherIndices& indices, std::span<float> out) const;
  void gather_terminated(const GatherIndices& indices, std::span<float> out) const;
  void gather_truncated(const GatherIndices& indices, std::span<float> out) const;

  // Resizes `out` and fills every field.
  void gather(const GatherIndices& indices, BatchLayout layout, ReplayBatch& out) const;
  // Shorthand for slots shared by all agents.
  void gather(std::span<const std::size_t> slots, BatchLayout layout, ReplayBatch& out) const;

  // Writes dimensions, ring position and the valid slots [0, size()).
  void save(BinaryWriter& writer) const;
  // Restores a storage written by save(); the dimensions and capacity must equal this
  // storage's (marl::Error naming the mismatch otherwise).
  void load(BinaryReader& reader);

 private:
  void check_indices(const GatherIndices& indices) const;
  template <typename T>
  void gather_agent_field(const std::vector<T>& field, std::size_t width, const GatherIndices& indices,
                          BatchLayout layout, std::span<T> out, const char* name) const;
  template <typename T, typename Out>
  void gather_transition_field(const std::vector<T>& field, std::size_t width,
                               const GatherIndices& indices, std::span<Out> out, const char* name) const;

  std::size_t capacity_;
  bool drops_state_ = false;
  int num_agents_;
  int obs_dim_;
  int num_actions_;
  int state_dim_;

  std::size_t size_ = 0;
  std::size_t next_slot_ = 0;
  std::uint64_t total_added_ = 0;

  std::vector<float> observations_;
  std::vector<std::uint8_t> masks_;
  std::vector<float> state_;
  std::vector<std::int32_t> actions_;
  std::vector<float> rewards_;
  std::vector<float> next_observations_;
  std::vector<std::uint8_t> next_masks_;
  std::vector<float> next_state_;
  std::vector<std::uint8_t> terminated_;
  std::vector<std::uint8_t> truncated_;
};

}  // namespace marl
