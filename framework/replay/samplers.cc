#include "framework/replay/samplers.h"

#include <algorithm>
#include <cmath>

#include "framework/core/archive.h"
#include "framework/core/error.h"

namespace marl {
namespace {

constexpr std::string_view kUniformTag = "uniform_sampler/v1";
constexpr std::string_view kPrioritizedTag = "prioritized_sampler/v1";

void prepare(SampledIndices& out, std::size_t groups, std::size_t batch) {
  out.batch = batch;
  out.groups = groups;
  out.slots.resize(groups * batch);
  out.weights.resize(groups * batch);
}

}  // namespace

void UniformSampler::sample(std::size_t size, std::size_t batch, Rng& rng, double /*beta*/,
                            SampledIndices& out) const {
  if (size == 0) throw Error("UniformSampler: cannot sample from an empty replay buffer");
  prepare(out, 1, batch);
  for (std::size_t i = 0; i < batch; ++i) out.slots[i] = static_cast<std::size_t>(rng.uniform_int(size));
  std::fill(out.weights.begin(), out.weights.end(), 1.0f);
}

void UniformSampler::save(BinaryWriter& writer) const { writer.write_tag(kUniformTag); }
void UniformSampler::load(BinaryReader& reader) { reader.expect_tag(kUniformTag); }

PriorityMode parse_priority_mode(std::string_view name) {
  if (name == "per_agent") return PriorityMode::kPerAgent;
  if (name == "max") return PriorityMode::kSharedMax;
  if (name == "mean") return PriorityMode::kSharedMean;
  throw Error("unknown priority mode '" + std::string(name) + "' (allowed: per_agent, max, mean)");
}

std::string_view priority_mode_name(PriorityMode mode) {
  switch (mode) {
    case PriorityMode::kPerAgent: return "per_agent";
    case PriorityMode::kSharedMax: return "max";
    case PriorityMode::kSharedMean: return "mean";
  }
  return "unknown";
}

PrioritizedSampler::PrioritizedSampler(std::size_t capacity, int num_agents, PrioritizedConfig config)
    : capacity_(capacity), num_agents_(num_agents), config_(config) {
  if (capacity == 0) throw Error("PrioritizedSampler: capacity must be > 0");
  if (num_agents <= 0) throw Error("PrioritizedSampler: num_agents must be > 0");
  if (!(config.alpha >= 0.0) || !std::isfinite(config.alpha))
    throw Error("PrioritizedSampler: alpha must be >= 0, got " + std::to_string(config.alpha));
  if (!(config.epsilon >= 0.0) || !std::isfinite(config.epsilon))
    throw Error("PrioritizedSampler: epsilon must be >= 0, got " + std::to_string(config.epsilon));
  if (!(config.initial_max_priority > 0.0) || !std::isfinite(config.initial_max_priority))
    throw Error("PrioritizedSampler: initial_max_priority must be > 0");
  const std::size_t groups = config.mode == PriorityMode::kPerAgent ? static_cast<std::size_t>(num_agents) : 1;
  sum_trees_.assign(groups, SumTree(capacity));
  min_trees_.assign(groups, MinTree(capacity));
  priorities_.assign(groups, std::vector<double>(capacity, 0.0));
  max_priorities_.assign(groups, config.initial_max_priority);
}

void PrioritizedSampler::set_priority(std::size_t group, std::size_t slot, double priority) {
  const double scaled = std::pow(priority, config_.alpha);
  priorities_[group][slot] = priority;
  sum_trees_[group].set(slot, scaled);
  min_trees_[group].set(slot, scaled);
}

void PrioritizedSampler::on_add(std::size_t slot) {
  if (slot >= capacity_)
    throw Error("PrioritizedSampler: slot " + std::to_string(slot) + " is outside capacity " +
                std::to_string(capacity_));
  // The ring writes slots in order, so the filled slots are always a prefix.
  filled_ = std::max(filled_, slot + 1);
  for (std::size_t g = 0; g < groups(); ++g) set_priority(g, slot, max_priorities_[g]);
}

void PrioritizedSampler::sample(std::size_t size, std::size_t batch, Rng& rng, double beta,
                                SampledIndices& out) const {
  if (size == 0) throw Error("PrioritizedSampler: cannot sample from an empty replay buffer");
  if (size != filled_)
    throw Error("PrioritizedSampler: the storage holds " + std::to_string(size) +
                " transitions but the sampler has priorities for " + std::to_string(filled_) +
                " (transitions added without on_add?)");
  if (!(beta >= 0.0)) throw Error("PrioritizedSampler: beta must be >= 0");
  prepare(out, groups(), batch);
  for (std::size_t g = 0; g < groups(); ++g) {
    const SumTree& sums = sum_trees_[g];
    const double total = sums.total();
    const double min_scaled = min_trees_[g].min();
    if (!(total > 0.0))
      throw Error("PrioritizedSampler: all priorities are zero (use epsilon > 0)");
    const double segment = total / static_cast<double>(batch);
    std::size_t* slots = out.slots.data() + g * batch;
    float* weights = out.weights.data() + g * batch;
    for (std::size_t i = 0; i < batch; ++i) {
      // One uniform point inside segment i (stratified sampling).
      const double point = (static_cast<double>(i) + rng.uniform()) * segment;
      const std::size_t slot = sums.find_prefix_sum(point);
      slots[i] = slot;
      // w = (N P(i))^-beta / (N P_min)^-beta = (p_i^alpha / p_min^alpha)^-beta; N and the total
      // cancel. A zero minimum (epsilon 0 and a zero TD error) gives that slot weight 1 and
      // every other slot 0 in the limit; guard it by treating the ratio as 1.
      const double ratio = min_scaled > 0.0 ? sums.get(slot) / min_scaled : 1.0;
      weights[i] = static_cast<float>(std::pow(ratio, -beta));
    }
  }
}

void PrioritizedSampler::update_priorities(std::size_t group, std::span<const std::size_t> slots,
                                           std::span<const float> td_errors) {
  if (group >= groups())
    throw Error("PrioritizedSampler::update_priorities: group " + std::to_string(group) + " but there are " +
                std::to_string(groups()) + " priority groups (mode " +
                std::string(priority_mode_name(config_.mode)) + ")");
  const std::size_t count = slots.size();
  const std::size_t agents = static_cast<std::size_t>(num_agents_);
  const bool per_agent_errors = config_.mode != PriorityMode::kPerAgent && td_errors.size() == count * agents;
  if (td_errors.size() != count && !per_agent_errors)
    throw Error("PrioritizedSampler::update_priorities: " + std::to_string(td_errors.size()) +
                " TD errors for " + std::to_string(count) + " slots (expected " + std::to_string(count) +
                (config_.mode == PriorityMode::kPerAgent ? "" : " or " + std::to_string(count * agents)) + ")");
  double& max_priority = max_priorities_[group];
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t slot = slots[i];
    if (slot >= filled_)
      throw Error("PrioritizedSampler::update_priorities: slot " + std::to_string(slot) +
                  " has not been added (filled " + std::to_string(filled_) + ")");
    double magnitude;
    bool magnitude_is_finite = true;
    if (per_agent_errors) {
      // td_errors is [num_agents, count]: agent a's error for slot i at a*count + i.
      double reduced = 0.0;  // max or sum of |td|
      for (std::size_t a = 0; a < agents; ++a) {
        const double error = std::abs(static_cast<double>(td_errors[a * count + i]));
        if (!std::isfinite(error)) magnitude_is_finite = false;  // std::max would drop a NaN
        reduced = config_.mode == PriorityMode::kSharedMax ? std::max(reduced, error) : reduced + error;
      }
      magnitude = config_.mode == PriorityMode::kSharedMax ? reduced : reduced / static_cast<double>(agents);
    } else {
      magnitude = std::abs(static_cast<double>(td_errors[i]));
    }
    if (!magnitude_is_finite || !std::isfinite(magnitude))
      throw Error("PrioritizedSampler::update_priorities: non-finite TD error for slot " + std::to_string(slot));
    const double priority = magnitude + config_.epsilon;
    set_priority(group, slot, priority);
    max_priority = std::max(max_priority, priority);
  }
}

double PrioritizedSampler::priority(std::size_t group, std::size_t slot) const {
  if (slot >= filled_) throw Error("PrioritizedSampler: slot " + std::to_string(slot) + " has not been added");
  return priorities_.at(group)[slot];
}

double PrioritizedSampler::probability(std::size_t group, std::size_t slot) const {
  if (slot >= filled_) throw Error("PrioritizedSampler: slot " + std::to_string(slot) + " has not been added");
  const SumTree& sums = sum_trees_.at(group);
  return sums.get(slot) / sums.total();
}

void PrioritizedSampler::save(BinaryWriter& writer) const {
  writer.write_tag(kPrioritizedTag);
  writer.write<std::uint64_t>(capacity_);
  writer.write<std::int32_t>(num_agents_);
  writer.write_string(priority_mode_name(config_.mode));
  writer.write<std::uint64_t>(filled_);
  writer.write_vector(max_priorities_);
  for (const auto& group_priorities : priorities_)
    writer.write_span(std::span<const double>(group_priorities.data(), filled_));
}

void PrioritizedSampler::load(BinaryReader& reader) {
  reader.expect_tag(kPrioritizedTag);
  const auto capacity = reader.read<std::uint64_t>();
  if (capacity != capacity_)
    reader.fail("prioritized replay capacity is " + std::to_string(capacity) + " in the checkpoint but " +
                std::to_string(capacity_) + " here");
  const auto agents = reader.read<std::int32_t>();
  if (agents != num_agents_)
    reader.fail("prioritized replay has " + std::to_string(agents) + " agents in the checkpoint but " +
                std::to_string(num_agents_) + " here");
  const std::string mode = reader.read_string();
  if (mode != priority_mode_name(config_.mode))
    reader.fail("prioritized replay mode is '" + mode + "' in the checkpoint but '" +
                std::string(priority_mode_name(config_.mode)) + "' here");
  const auto filled = reader.read<std::uint64_t>();
  if (filled > capacity_) reader.fail("prioritized replay fill count exceeds its capacity");
  std::vector<double> max_priorities = reader.read_vector<double>(groups(), "prioritized replay max priorities");
  std::vector<std::vector<double>> priorities;
  for (std::size_t g = 0; g < groups(); ++g) {
    priorities.push_back(reader.read_vector<double>(filled, "prioritized replay priorities"));
    for (const double p : priorities.back())
      if (!(p >= 0.0) || !std::isfinite(p)) reader.fail("prioritized replay holds an invalid priority");
  }
  // Everything read and checked: rebuild the trees.
  for (std::size_t g = 0; g < groups(); ++g) {
    sum_trees_[g].clear();
    min_trees_[g].clear();
    std::fill(priorities_[g].begin(), priorities_[g].end(), 0.0);
    for (std::size_t slot = 0; slot < filled; ++slot) set_priority(g, slot, priorities[g][slot]);
  }
  filled_ = filled;
  max_priorities_ = std::move(max_priorities);
}

}  // namespace marl
