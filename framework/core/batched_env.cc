#include "framework/core/batched_env.h"

#include <algorithm>
#include <string>

#include "framework/core/error.h"
#include "framework/core/rng.h"

namespace marl {

std::uint64_t EpisodeSeedStream::next() { return derive_seed(base_, next_++); }

BatchedEnv::BatchedEnv(const Factory& make, int copies, int threads) : copies_(copies) {
  if (copies < 1) throw Error("a batched environment needs at least 1 copy, got " + std::to_string(copies));
  if (threads < 1) throw Error("a batched environment needs at least 1 thread, got " + std::to_string(threads));
  threads_ = std::max(1, std::min(threads, (copies + kMinCopiesPerThread - 1) / kMinCopiesPerThread));
  envs_.reserve(static_cast<std::size_t>(copies));
  for (int k = 0; k < copies; ++k) {
    envs_.push_back(make());
    const EnvSpec& spec = envs_.back()->spec();
    if (k == 0) {
      spec_ = spec;
    } else if (spec.num_agents != spec_.num_agents || spec.obs_dim != spec_.obs_dim ||
               spec.num_actions != spec_.num_actions || spec.state_dim != spec_.state_dim) {
      throw Error("copy " + std::to_string(k) + " of '" + spec_.name + "' has another shape than copy 0");
    }
  }
  const auto K = static_cast<std::size_t>(copies);
  state_size_ = global_state_size(spec_);
  observations_.assign(K * spec_.observation_size(), 0.0f);
  final_observations_ = observations_;
  masks_.assign(K * spec_.mask_size(), 0);
  final_masks_ = masks_;
  rewards_.assign(K * static_cast<std::size_t>(spec_.num_agents), 0.0f);
  states_.assign(K * static_cast<std::size_t>(state_size_), 0.0f);
  final_states_ = states_;
  terminated_.assign(K, 0);
  truncated_.assign(K, 0);
  episode_steps_.assign(K, 0);
  episode_seeds_.assign(K, 0);
  ended_metrics_.assign(K, {});
  seed_streams_.assign(K, EpisodeSeedStream());
  started_.assign(K, 0);
  errors_.assign(static_cast<std::size_t>(threads_), nullptr);
  for (int worker = 1; worker < threads_; ++worker) workers_.emplace_back([this, worker] { worker_loop(worker); });
}

BatchedEnv::~BatchedEnv() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  for (auto& worker : workers_) worker.join();
}

namespace {

// How long a waiting thread polls before it blocks: about 50 microseconds.
constexpr int kSpinIterations = 20000;

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

}  // namespace

void BatchedEnv::worker_loop(int worker) {
  std::uint64_t seen = 0;
  for (;;) {
    for (int spin = 0; spin < kSpinIterations && generation_.load(std::memory_order_acquire) == seen; ++spin) cpu_relax();
    const std::function<void(int)>* work = nullptr;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [&] { return stopping_ || generation_.load(std::memory_order_acquire) != seen; });
      if (stopping_) return;
      seen = generation_.load(std::memory_order_acquire);
      work = work_;
    }
    (*work)(worker);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
      std::lock_guard lock(mutex_);
      done_.notify_one();
    }
  }
}

void BatchedEnv::for_each_copy(const std::function<void(int)>& work) {
  // Worker w steps the copies [w K / T, (w + 1) K / T): contiguous, so each writes its own
  // stretch of every buffer.
  const std::function<void(int)> chunk = [&](int worker) {
    const int first = static_cast<int>(static_cast<std::int64_t>(worker) * copies_ / threads_);
    const int last = static_cast<int>(static_cast<std::int64_t>(worker + 1) * copies_ / threads_);
    try {
      for (int k = first; k < last; ++k) work(k);
    } catch (...) {
      errors_[static_cast<std::size_t>(worker)] = std::current_exception();
    }
  };
  std::fill(errors_.begin(), errors_.end(), nullptr);
  if (threads_ > 1) {
    {
      std::lock_guard lock(mutex_);
      work_ = &chunk;
      pending_.store(threads_ - 1, std::memory_order_relaxed);
      generation_.fetch_add(1, std::memory_order_release);
    }
    wake_.notify_all();
  }
  chunk(0);
  if (threads_ > 1) {
    for (int spin = 0; spin < kSpinIterations && pending_.load(std::memory_order_acquire) != 0; ++spin) cpu_relax();
    std::unique_lock lock(mutex_);
    done_.wait(lock, [&] { return pending_.load(std::memory_order_acquire) == 0; });
    work_ = nullptr;
  }
  for (const auto& error : errors_)
    if (error) std::rethrow_exception(error);
}

void BatchedEnv::write_view(int k, const StepView& view) {
  const auto index = static_cast<std::size_t>(k);
  std::copy(view.observations.begin(), view.observations.end(), observations_.begin() + index * spec_.observation_size());
  std::copy(view.action_masks.begin(), view.action_masks.end(), masks_.begin() + index * spec_.mask_size());
  std::copy(view.rewards.begin(), view.rewards.end(), rewards_.begin() + index * static_cast<std::size_t>(spec_.num_agents));
  const std::span<const float> state = global_state(spec_, view);
  std::copy(state.begin(), state.end(), states_.begin() + index * static_cast<std::size_t>(state_size_));
  episode_steps_[index] = view.step;
}

void BatchedEnv::reset(std::span<const std::uint64_t> seeds) {
  if (seeds.size() != static_cast<std::size_t>(copies_))
    throw Error("reset: " + std::to_string(seeds.size()) + " seeds for " + std::to_string(copies_) + " copies");
  for_each_copy([&](int k) {
    const auto index = static_cast<std::size_t>(k);
    episode_seeds_[index] = seed_streams_[index].restart(seeds[index]);
    write_view(k, envs_[index]->reset(episode_seeds_[index]));
    terminated_[index] = truncated_[index] = 0;
    started_[index] = 1;
  });
}

template <typename Action>
void BatchedEnv::check_actions(std::span<const Action> actions) const {
  const auto agents = static_cast<std::size_t>(spec_.num_agents);
  if (actions.size() != static_cast<std::size_t>(copies_) * agents)
    throw Error("step: " + std::to_string(actions.size()) + " actions for " + std::to_string(copies_) + " copies of " +
                std::to_string(agents) + " agents (one per agent of each copy)");
  for (int k = 0; k < copies_; ++k) {
    const auto index = static_cast<std::size_t>(k);
    if (!started_[index]) throw Error("step: call reset() first (copy " + std::to_string(k) + " has no episode)");
    try {
      check_joint_action(spec_, std::span(masks_).subspan(index * spec_.mask_size(), spec_.mask_size()),
                         actions.subspan(index * agents, agents), episode_steps_[index]);
    } catch (const IllegalActionError& error) {
      throw IllegalActionError("copy " + std::to_string(k) + ": " + error.what());
    }
  }
}

void BatchedEnv::step(std::span<const int> actions) {
  check_actions(actions);
  advance(actions);
}

void BatchedEnv::step(std::span<const std::int64_t> actions) {
  check_actions(actions);
  narrowed_.assign(actions.begin(), actions.end());  // each is in [0, num_actions) now
  advance(narrowed_);
}

void BatchedEnv::advance(std::span<const int> actions) {
  const auto agents = static_cast<std::size_t>(spec_.num_agents);
  for_each_copy([&](int k) {
    const auto index = static_cast<std::size_t>(k);
    MultiAgentEnv& env = *envs_[index];
    const StepView view = env.step(actions.subspan(index * agents, agents));
    write_view(k, view);
    terminated_[index] = view.terminated ? 1 : 0;
    truncated_[index] = view.truncated ? 1 : 0;
    if (!view.terminated && !view.truncated) return;
    // Keep the episode's end, then start the copy's next episode (its rewards stay those of the
    // step just taken).
    const std::size_t obs = spec_.observation_size(), mask = spec_.mask_size();
    const auto state = static_cast<std::size_t>(state_size_);
    std::copy_n(observations_.begin() + index * obs, obs, final_observations_.begin() + index * obs);
    std::copy_n(masks_.begin() + index * mask, mask, final_masks_.begin() + index * mask);
    std::copy_n(states_.begin() + index * state, state, final_states_.begin() + index * state);
    ended_metrics_[index] = env.metrics();
    const std::vector<float> rewards(view.rewards.begin(), view.rewards.end());
    episode_seeds_[index] = seed_streams_[index].next();
    write_view(k, env.reset(episode_seeds_[index]));
    std::copy(rewards.begin(), rewards.end(), rewards_.begin() + index * agents);
  });
}

}  // namespace marl
