#include "framework/replay/replay_storage.h"

#include <algorithm>
#include <cstring>
#include <string>
#include <type_traits>

#include "framework/core/archive.h"
#include "framework/core/error.h"

namespace marl {

static_assert(std::is_same_v<int, std::int32_t>, "actions are stored as int32 and viewed as int");

namespace {

constexpr std::string_view kStorageTag = "replay_storage/v1";

std::size_t checked_dim(int value, const char* name, bool allow_zero) {
  if (value < 0 || (!allow_zero && value == 0))
    throw Error(std::string("ReplayStorage: ") + name + " must be " + (allow_zero ? ">= 0" : "> 0") +
                ", got " + std::to_string(value));
  return static_cast<std::size_t>(value);
}

template <typename T>
void check_span_size(std::span<const T> values, std::size_t expected, const char* name) {
  if (values.size() != expected)
    throw Error(std::string("ReplayStorage::add: ") + name + " has " + std::to_string(values.size()) +
                " elements, expected " + std::to_string(expected));
}

template <typename T>
void check_out_size(std::span<T> out, std::size_t expected, const char* name) {
  if (out.size() != expected)
    throw Error(std::string("ReplayStorage: output buffer for ") + name + " has " +
                std::to_string(out.size()) + " elements, expected " + std::to_string(expected));
}

template <typename T>
void copy_into(std::vector<T>& field, std::size_t slot, std::span<const T> values) {
  if (values.empty()) return;
  std::memcpy(field.data() + slot * values.size(), values.data(), values.size_bytes());
}

template <typename T>
std::span<const T> slot_span(const std::vector<T>& field, std::size_t slot, std::size_t width) {
  return {field.data() + slot * width, width};
}

}  // namespace

ReplayStorage::ReplayStorage(std::size_t capacity, int num_agents, int obs_dim, int num_actions,
                             int state_dim)
    : capacity_(capacity),
      num_agents_(num_agents),
      obs_dim_(obs_dim),
      num_actions_(num_actions),
      state_dim_(state_dim) {
  if (capacity == 0) throw Error("ReplayStorage: capacity must be > 0");
  const std::size_t agents = checked_dim(num_agents, "num_agents", false);
  const std::size_t obs = checked_dim(obs_dim, "obs_dim", false);
  const std::size_t actions = checked_dim(num_actions, "num_actions", false);
  const std::size_t state = checked_dim(state_dim, "state_dim", true);
  observations_.resize(capacity * agents * obs);
  next_observations_.resize(capacity * agents * obs);
  masks_.resize(capacity * agents * actions);
  next_masks_.resize(capacity * agents * actions);
  state_.resize(capacity * state);
  next_state_.resize(capacity * state);
  actions_.resize(capacity * agents);
  rewards_.resize(capacity * agents);
  terminated_.resize(capacity);
  truncated_.resize(capacity);
}

ReplayStorage::ReplayStorage(std::size_t capacity, const EnvSpec& spec, GlobalState state)
    : ReplayStorage(capacity, spec.num_agents, spec.obs_dim, spec.num_actions,
                    state == GlobalState::kKept ? spec.state_dim : 0) {
  drops_state_ = state == GlobalState::kDropped;
}

std::size_t ReplayStorage::add(const TransitionView& t) {
  const std::size_t agents = static_cast<std::size_t>(num_agents_);
  const std::size_t obs_width = agents * static_cast<std::size_t>(obs_dim_);
  const std::size_t mask_width = agents * static_cast<std::size_t>(num_actions_);
  const std::size_t state_width = static_cast<std::size_t>(state_dim_);
  check_span_size(t.observations, obs_width, "observations");
  check_span_size(t.next_observations, obs_width, "next_observations");
  check_span_size(t.masks, mask_width, "masks");
  check_span_size(t.next_masks, mask_width, "next_masks");
  if (!drops_state_) {
    check_span_size(t.state, state_width, "state");
    check_span_size(t.next_state, state_width, "next_state");
  }
  check_span_size(t.actions, agents, "actions");
  check_span_size(t.rewards, agents, "rewards");
  for (std::size_t a = 0; a < agents; ++a)
    if (t.actions[a] < 0 || t.actions[a] >= num_actions_)
      throw Error("ReplayStorage::add: agent " + std::to_string(a) + " has action " +
                  std::to_string(t.actions[a]) + ", outside [0, " + std::to_string(num_actions_) + ")");

  const std::size_t slot = next_slot_;
  copy_into(observations_, slot, t.observations);
  copy_into(next_observations_, slot, t.next_observations);
  copy_into(masks_, slot, t.masks);
  copy_into(next_masks_, slot, t.next_masks);
  if (!drops_state_) {
    copy_into(state_, slot, t.state);
    copy_into(next_state_, slot, t.next_state);
  }
  copy_into(actions_, slot, std::span<const std::int32_t>(t.actions.data(), t.actions.size()));
  copy_into(rewards_, slot, t.rewards);
  terminated_[slot] = t.terminated ? 1 : 0;
  truncated_[slot] = t.truncated ? 1 : 0;

  next_slot_ = (slot + 1) % capacity_;
  size_ = std::min(size_ + 1, capacity_);
  ++total_added_;
  return slot;
}

void ReplayStorage::clear() {
  size_ = 0;
  next_slot_ = 0;
  total_added_ = 0;
}

TransitionView ReplayStorage::at(std::size_t slot) const {
  if (slot >= size_)
    throw Error("ReplayStorage::at: slot " + std::to_string(slot) + " is not filled (size " +
                std::to_string(size_) + ")");
  const std::size_t agents = static_cast<std::size_t>(num_agents_);
  const std::size_t obs_width = agents * static_cast<std::size_t>(obs_dim_);
  const std::size_t mask_width = agents * static_cast<std::size_t>(num_actions_);
  const std::size_t state_width = static_cast<std::size_t>(state_dim_);
  TransitionView view;
  view.observations = slot_span(observations_, slot, obs_width);
  view.next_observations = slot_span(next_observations_, slot, obs_width);
  view.masks = slot_span(masks_, slot, mask_width);
  view.next_masks = slot_span(next_masks_, slot, mask_width);
  view.state = slot_span(state_, slot, state_width);
  view.next_state = slot_span(next_state_, slot, state_width);
  view.actions = slot_span(actions_, slot, agents);
  view.rewards = slot_span(rewards_, slot, agents);
  view.terminated = terminated_[slot] != 0;
  view.truncated = truncated_[slot] != 0;
  return view;
}

void ReplayStorage::check_indices(const GatherIndices& indices) const {
  if (indices.groups != 1 && indices.groups != static_cast<std::size_t>(num_agents_))
    throw Error("ReplayStorage: gather has " + std::to_string(indices.groups) +
                " index groups; expected 1 (shared) or num_agents = " + std::to_string(num_agents_));
  if (indices.slots.size() != indices.groups * indices.batch)
    throw Error("ReplayStorage: gather has " + std::to_string(indices.slots.size()) +
                " slots for " + std::to_string(indices.groups) + " groups of batch " +
                std::to_string(indices.batch));
  for (const std::size_t slot : indices.slots)
    if (slot >= size_)
      throw Error("ReplayStorage: gather of slot " + std::to_string(slot) + " but only " +
                  std::to_string(size_) + " slots are filled");
}

// Agent field with `width` elements per agent per slot (width 1 for actions and rewards).
template <typename T>
void ReplayStorage::gather_agent_field(const std::vector<T>& field, std::size_t width,
                                       const GatherIndices& indices, BatchLayout layout,
                                       std::span<T> out, const char* name) const {
  check_indices(indices);
  const std::size_t agents = static_cast<std::size_t>(num_agents_);
  const std::size_t batch = indices.batch;
  check_out_size(out, batch * agents * width, name);
  const std::size_t slot_width = agents * width;
  const bool shared = indices.groups == 1;
  const T* source = field.data();
  T* target = out.data();
  if (layout == BatchLayout::kTransitionMajor) {
    for (std::size_t b = 0; b < batch; ++b) {
      if (shared) {
        // The whole slot is one contiguous row of the output.
        std::memcpy(target + b * slot_width, source + indices.slots[b] * slot_width, slot_width * sizeof(T));
      } else {
        for (std::size_t a = 0; a < agents; ++a)
          std::memcpy(target + (b * agents + a) * width,
                      source + indices.slots[a * batch + b] * slot_width + a * width, width * sizeof(T));
      }
    }
  } else {
    for (std::size_t a = 0; a < agents; ++a) {
      const std::size_t* slots = indices.slots.data() + (shared ? 0 : a * batch);
      T* agent_block = target + a * batch * width;
      for (std::size_t b = 0; b < batch; ++b)
        std::memcpy(agent_block + b * width, source + slots[b] * slot_width + a * width, width * sizeof(T));
    }
  }
}

// Per-transition field, converted element-wise to Out (flags become floats).
template <typename T, typename Out>
void ReplayStorage::gather_transition_field(const std::vector<T>& field, std::size_t width,
                                            const GatherIndices& indices, std::span<Out> out,
                                            const char* name) const {
  check_indices(indices);
  check_out_size(out, indices.slots.size() * width, name);
  for (std::size_t i = 0; i < indices.slots.size(); ++i) {
    const T* source = field.data() + indices.slots[i] * width;
    Out* target = out.data() + i * width;
    if constexpr (std::is_same_v<T, Out>) {
      if (width > 0) std::memcpy(target, source, width * sizeof(T));
    } else {
      for (std::size_t k = 0; k < width; ++k) target[k] = static_cast<Out>(source[k]);
    }
  }
}

void ReplayStorage::gather_observations(const GatherIndices& indices, BatchLayout layout,
                                        std::span<float> out) const {
  gather_agent_field(observations_, static_cast<std::size_t>(obs_dim_), indices, layout, out, "observations");
}
void ReplayStorage::gather_next_observations(const GatherIndices& indices, BatchLayout layout,
                                             std::span<float> out) const {
  gather_agent_field(next_observations_, static_cast<std::size_t>(obs_dim_), indices, layout, out,
                     "next_observations");
}
void ReplayStorage::gather_masks(const GatherIndices& indices, BatchLayout layout,
                                 std::span<std::uint8_t> out) const {
  gather_agent_field(masks_, static_cast<std::size_t>(num_actions_), indices, layout, out, "masks");
}
void ReplayStorage::gather_next_masks(const GatherIndices& indices, BatchLayout layout,
                                      std::span<std::uint8_t> out) const {
  gather_agent_field(next_masks_, static_cast<std::size_t>(num_actions_), indices, layout, out, "next_masks");
}
void ReplayStorage::gather_actions(const GatherIndices& indices, BatchLayout layout,
                                   std::span<std::int32_t> out) const {
  gather_agent_field(actions_, 1, indices, layout, out, "actions");
}
void ReplayStorage::gather_rewards(const GatherIndices& indices, BatchLayout layout,
                                   std::span<float> out) const {
  gather_agent_field(rewards_, 1, indices, layout, out, "rewards");
}
void ReplayStorage::gather_state(const GatherIndices& indices, std::span<float> out) const {
  gather_transition_field(state_, static_cast<std::size_t>(state_dim_), indices, out, "state");
}
void ReplayStorage::gather_next_state(const GatherIndices& indices, std::span<float> out) const {
  gather_transition_field(next_state_, static_cast<std::size_t>(state_dim_), indices, out, "next_state");
}
void ReplayStorage::gather_terminated(const GatherIndices& indices, std::span<float> out) const {
  gather_transition_field(terminated_, 1, indices, out, "terminated");
}
void ReplayStorage::gather_truncated(const GatherIndices& indices, std::span<float> out) const {
  gather_transition_field(truncated_, 1, indices, out, "truncated");
}

void ReplayStorage::gather(const GatherIndices& indices, BatchLayout layout, ReplayBatch& out) const {
  check_indices(indices);
  const std::size_t rows = indices.batch * static_cast<std::size_t>(num_agents_);
  const std::size_t transitions = indices.slots.size();
  out.observations.resize(rows * static_cast<std::size_t>(obs_dim_));
  out.next_observations.resize(rows * static_cast<std::size_t>(obs_dim_));
  out.masks.resize(rows * static_cast<std::size_t>(num_actions_));
  out.next_masks.resize(rows * static_cast<std::size_t>(num_actions_));
  out.actions.resize(rows);
  out.rewards.resize(rows);
  out.state.resize(transitions * static_cast<std::size_t>(state_dim_));
  out.next_state.resize(transitions * static_cast<std::size_t>(state_dim_));
  out.terminated.resize(transitions);
  out.truncated.resize(transitions);
  out.batch = indices.batch;
  out.groups = indices.groups;
  out.layout = layout;
  gather_observations(indices, layout, out.observations);
  gather_next_observations(indices, layout, out.next_observations);
  gather_masks(indices, layout, out.masks);
  gather_next_masks(indices, layout, out.next_masks);
  gather_actions(indices, layout, out.actions);
  gather_rewards(indices, layout, out.rewards);
  gather_state(indices, out.state);
  gather_next_state(indices, out.next_state);
  gather_terminated(indices, out.terminated);
  gather_truncated(indices, out.truncated);
}

void ReplayStorage::gather(std::span<const std::size_t> slots, BatchLayout layout, ReplayBatch& out) const {
  gather(GatherIndices{slots, slots.size(), 1}, layout, out);
}

namespace {

template <typename T>
void write_prefix(BinaryWriter& writer, const std::vector<T>& field, std::size_t count) {
  writer.write_span(std::span<const T>(field.data(), count));
}

template <typename T>
void read_prefix(BinaryReader& reader, std::vector<T>& field, std::size_t count, std::string_view name) {
  const std::vector<T> values = reader.read_vector<T>(count, name);
  if (count > 0) std::memcpy(field.data(), values.data(), count * sizeof(T));
}

}  // namespace

void ReplayStorage::save(BinaryWriter& writer) const {
  writer.write_tag(kStorageTag);
  writer.write<std::uint64_t>(capacity_);
  writer.write<std::int32_t>(num_agents_);
  writer.write<std::int32_t>(obs_dim_);
  writer.write<std::int32_t>(num_actions_);
  writer.write<std::int32_t>(state_dim_);
  writer.write<std::uint64_t>(size_);
  writer.write<std::uint64_t>(next_slot_);
  writer.write<std::uint64_t>(total_added_);
  const std::size_t agents = static_cast<std::size_t>(num_agents_);
  const std::size_t obs = size_ * agents * static_cast<std::size_t>(obs_dim_);
  const std::size_t masks = size_ * agents * static_cast<std::size_t>(num_actions_);
  const std::size_t state = size_ * static_cast<std::size_t>(state_dim_);
  constexpr std::size_t kArrays = 10, kLengthBytes = sizeof(std::uint64_t);
  writer.reserve_more(kArrays * kLengthBytes +
                      sizeof(float) * (2 * obs + 2 * state + size_ * agents) + 2 * masks +
                      sizeof(std::int32_t) * size_ * agents + 2 * size_ * sizeof(std::uint8_t));
  write_prefix(writer, observations_, obs);
  write_prefix(writer, masks_, masks);
  write_prefix(writer, state_, state);
  write_prefix(writer, actions_, size_ * agents);
  write_prefix(writer, rewards_, size_ * agents);
  write_prefix(writer, next_observations_, obs);
  write_prefix(writer, next_masks_, masks);
  write_prefix(writer, next_state_, state);
  write_prefix(writer, terminated_, size_);
  write_prefix(writer, truncated_, size_);
}

void ReplayStorage::load(BinaryReader& reader) {
  reader.expect_tag(kStorageTag);
  const auto expect_equal = [&](std::uint64_t found, std::uint64_t expected, const char* name) {
    if (found != expected)
      reader.fail(std::string("replay storage ") + name + " is " + std::to_string(found) +
                  " in the checkpoint but " + std::to_string(expected) + " here");
  };
  expect_equal(reader.read<std::uint64_t>(), capacity_, "capacity");
  expect_equal(static_cast<std::uint64_t>(reader.read<std::int32_t>()), static_cast<std::uint64_t>(num_agents_), "num_agents");
  expect_equal(static_cast<std::uint64_t>(reader.read<std::int32_t>()), static_cast<std::uint64_t>(obs_dim_), "obs_dim");
  expect_equal(static_cast<std::uint64_t>(reader.read<std::int32_t>()), static_cast<std::uint64_t>(num_actions_), "num_actions");
  // A storage that drops the state also reads a checkpoint that kept it (written before its
  // learner dropped it), skipping the state.
  const auto saved_state_dim = static_cast<std::uint64_t>(reader.read<std::int32_t>());
  if (!(drops_state_ && saved_state_dim > 0))
    expect_equal(saved_state_dim, static_cast<std::uint64_t>(state_dim_), "state_dim");
  const auto size = reader.read<std::uint64_t>();
  const auto next_slot = reader.read<std::uint64_t>();
  const auto total_added = reader.read<std::uint64_t>();
  if (size > capacity_ || next_slot >= capacity_ || total_added < size ||
      (size < capacity_ && next_slot != size))
    reader.fail("inconsistent replay ring position (size " + std::to_string(size) + ", next slot " +
                std::to_string(next_slot) + ", total added " + std::to_string(total_added) + ")");
  const std::size_t agents = static_cast<std::size_t>(num_agents_);
  const std::size_t obs = size * agents * static_cast<std::size_t>(obs_dim_);
  const std::size_t masks = size * agents * static_cast<std::size_t>(num_actions_);
  const std::size_t state = size * static_cast<std::size_t>(state_dim_);
  const std::size_t saved_state = size * saved_state_dim;
  const auto read_state = [&](std::vector<float>& field, std::string_view name) {
    if (saved_state == state) read_prefix(reader, field, state, name);
    else (void)reader.read_vector<float>(saved_state, name);  // kept there, dropped here
  };
  // The arrays are read in place (no second full copy); a load that fails part-way leaves the
  // storage empty rather than half-valid.
  clear();
  read_prefix(reader, observations_, obs, "replay observations");
  read_prefix(reader, masks_, masks, "replay masks");
  read_state(state_, "replay state");
  read_prefix(reader, actions_, size * agents, "replay actions");
  read_prefix(reader, rewards_, size * agents, "replay rewards");
  read_prefix(reader, next_observations_, obs, "replay next_observations");
  read_prefix(reader, next_masks_, masks, "replay next_masks");
  read_state(next_state_, "replay next_state");
  read_prefix(reader, terminated_, size, "replay terminated");
  read_prefix(reader, truncated_, size, "replay truncated");
  size_ = size;
  next_slot_ = next_slot;
  total_added_ = total_added;
}

}  // namespace marl
