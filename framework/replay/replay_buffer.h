#pragma once
// A replay buffer: one transition storage plus the sampler that picks slots from it. Learners
// are templated on the sampler, e.g. ReplayBuffer<UniformSampler> or
// ReplayBuffer<PrioritizedSampler>, and use `if constexpr (Buffer::kPrioritized)` around the
// priority update.

#include <concepts>
#include <cstddef>
#include <span>
#include <string>
#include <utility>

#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/rng.h"
#include "framework/replay/replay_storage.h"
#include "framework/replay/samplers.h"

namespace marl {

template <typename S>
concept ReplaySampler = requires(S sampler, const S const_sampler, std::size_t n, Rng& rng,
                                 SampledIndices& out, BinaryWriter& writer, BinaryReader& reader) {
  { S::kPrioritized } -> std::convertible_to<bool>;
  sampler.on_add(n);
  const_sampler.sample(n, n, rng, 1.0, out);
  const_sampler.save(writer);
  sampler.load(reader);
};

template <ReplaySampler Sampler>
class ReplayBuffer {
 public:
  static constexpr bool kPrioritized = Sampler::kPrioritized;
  using SamplerType = Sampler;

  explicit ReplayBuffer(ReplayStorage storage, Sampler sampler = Sampler())
      : storage_(std::move(storage)), sampler_(std::move(sampler)) {
    if constexpr (requires { sampler_.capacity(); }) {
      if (sampler_.capacity() != storage_.capacity())
        throw Error("ReplayBuffer: sampler capacity " + std::to_string(sampler_.capacity()) +
                    " differs from storage capacity " + std::to_string(storage_.capacity()));
    }
    if constexpr (requires { sampler_.num_agents(); }) {
      if (sampler_.num_agents() != storage_.num_agents())
        throw Error("ReplayBuffer: sampler has " + std::to_string(sampler_.num_agents()) +
                    " agents, storage " + std::to_string(storage_.num_agents()));
    }
  }

  // Stores a transition and registers its slot with the sampler; returns the slot.
  std::size_t add(const TransitionView& transition) {
    const std::size_t slot = storage_.add(transition);
    sampler_.on_add(slot);
    return slot;
  }

  // Draws `batch` slots (per priority group) with importance-sampling exponent `beta`
  // (ignored by uniform sampling).
  void sample(std::size_t batch, Rng& rng, SampledIndices& out, double beta = 1.0) const {
    sampler_.sample(storage_.size(), batch, rng, beta, out);
  }

  // Draws and gathers in one call.
  void sample(std::size_t batch, Rng& rng, BatchLayout layout, SampledIndices& indices, ReplayBatch& data,
              double beta = 1.0) const {
    sample(batch, rng, indices, beta);
    storage_.gather(indices.gather_indices(), layout, data);
  }

  // See PrioritizedSampler::update_priorities.
  void update_priorities(std::size_t group, std::span<const std::size_t> slots, std::span<const float> td_errors)
    requires kPrioritized
  {
    sampler_.update_priorities(group, slots, td_errors);
  }

  std::size_t size() const { return storage_.size(); }
  std::size_t capacity() const { return storage_.capacity(); }
  const ReplayStorage& storage() const { return storage_; }
  const Sampler& sampler() const { return sampler_; }
  Sampler& sampler() { return sampler_; }

  // Storage section then sampler section; each carries its own tag.
  void save(BinaryWriter& writer) const {
    storage_.save(writer);
    sampler_.save(writer);
  }
  void load(BinaryReader& reader) {
    storage_.load(reader);
    sampler_.load(reader);
    if constexpr (requires { sampler_.filled(); }) {
      if (sampler_.filled() != storage_.size())
        reader.fail("replay sampler covers " + std::to_string(sampler_.filled()) + " slots but the storage holds " +
                    std::to_string(storage_.size()));
    }
  }

 private:
  ReplayStorage storage_;
  Sampler sampler_;
};

using UniformReplayBuffer = ReplayBuffer<UniformSampler>;
using PrioritizedReplayBuffer = ReplayBuffer<PrioritizedSampler>;

}  // namespace marl
