#pragma once
// K copies of one scenario stepped together: the C++ core of the Python package's VectorEnv
// (python/marlcpp/vector.py), in the manner of EnvPool. Each step takes one joint action per
// copy, steps the copies on a pool of threads, resets the copies whose episode ended (auto-reset)
// and leaves every copy's observations, masks, rewards and state side by side in buffers shaped
// [copies, agents, ...], which the bindings hand to NumPy without copying.
//
// Copies never share state, so the buffers after a step are the same for any thread count.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <thread>
#include <vector>

#include "framework/core/env.h"

namespace marl {

// check_joint_action (env.h) for actions that arrive wider than int, as the Python bindings'
// int64 arrays do: the same rule, under which a value beyond int's range is outside
// [0, num_actions) like any other (never narrowed into a legal index first).
void check_joint_action(const EnvSpec& spec, std::span<const std::uint8_t> masks,
                        std::span<const std::int64_t> actions, int step);

// The seeds of one environment's successive episodes: reset(seed) starts the episode with that
// seed and makes it the stream's base; every later episode without a seed of its own gets
// derive_seed(base, 1), derive_seed(base, 2), ... (framework/core/rng.h). The Python ParallelEnv
// and each copy of a BatchedEnv follow this rule, so K ParallelEnvs reset with seeds s_k play
// the same episodes as a BatchedEnv's copies seeded with s_k.
class EpisodeSeedStream {
 public:
  explicit EpisodeSeedStream(std::uint64_t base = 0) : base_(base) {}
  // The seed of an episode started with an explicit seed: `seed` itself.
  std::uint64_t restart(std::uint64_t seed) {
    base_ = seed;
    next_ = 1;
    return seed;
  }
  // The seed of the next episode started without one.
  std::uint64_t next();
  std::uint64_t base() const { return base_; }

 private:
  std::uint64_t base_ = 0;
  std::uint64_t next_ = 1;
};

class BatchedEnv {
 public:
  using Factory = std::function<std::unique_ptr<MultiAgentEnv>()>;
  static constexpr int kMinCopiesPerThread = 16;

  // `make` builds one copy (called `copies` times); up to `threads` >= 1 workers step them, at
  // most one per kMinCopiesPerThread copies: waking a thread costs more than stepping a few
  // copies (tens of microseconds against about one per uavbs step). marl::Error for copies or
  // threads < 1, or copies whose specs differ.
  BatchedEnv(const Factory& make, int copies, int threads);
  ~BatchedEnv();
  BatchedEnv(const BatchedEnv&) = delete;
  BatchedEnv& operator=(const BatchedEnv&) = delete;

  const EnvSpec& spec() const { return spec_; }
  int copies() const { return copies_; }
  int threads() const { return threads_; }
  // Entries of the global state per copy (global_state_size).
  int state_size() const { return state_size_; }

  // Resets every copy: copy k starts an episode with seeds[k] (copies() entries).
  void reset(std::span<const std::uint64_t> seeds);
  // One joint action per copy, [copies, agents] row-major. Every action is checked against its
  // copy's mask first (IllegalActionError naming the copy, the agent and the action, and no copy
  // is stepped). A copy whose episode ends is reset to its next episode (EpisodeSeedStream) after
  // its final observation, mask, state and metrics are kept (final_*, ended_metrics()).
  // Call reset() before the first step and after any exception.
  void step(std::span<const int> actions);
  // The same for actions wider than int (the Python bindings' int64 arrays): checked under the
  // same rule before they are narrowed, so that a value beyond int's range is refused.
  void step(std::span<const std::int64_t> actions);

  // The buffers after the latest reset() or step(), valid until the next call.
  std::span<const float> observations() const { return observations_; }     // [copies, agents, obs_dim]
  std::span<const std::uint8_t> masks() const { return masks_; }             // [copies, agents, num_actions]
  std::span<const float> rewards() const { return rewards_; }                // [copies, agents]; 0 after reset
  std::span<const float> states() const { return states_; }                  // [copies, state_size]
  std::span<const std::uint8_t> terminated() const { return terminated_; }   // [copies], of the step just taken
  std::span<const std::uint8_t> truncated() const { return truncated_; }     // [copies]
  std::span<const std::int32_t> episode_steps() const { return episode_steps_; }  // [copies]: steps of the current episode
  std::span<const std::uint64_t> episode_seeds() const { return episode_seeds_; }  // [copies]: seed of the current episode
  // For copies whose episode ended in the latest step (terminated or truncated): the last
  // observation, mask and state of that episode, and its metrics (stale elsewhere).
  std::span<const float> final_observations() const { return final_observations_; }
  std::span<const std::uint8_t> final_masks() const { return final_masks_; }
  std::span<const float> final_states() const { return final_states_; }
  const std::vector<EpisodeMetrics>& ended_metrics() const { return ended_metrics_; }

  // Copy k's environment (for its trace record or its scenario's own interface).
  const MultiAgentEnv& copy(int k) const { return *envs_.at(static_cast<std::size_t>(k)); }

 private:
  // Runs work(k) for every copy on the pool; rethrows the first exception a copy raised.
  void for_each_copy(const std::function<void(int)>& work);
  void worker_loop(int worker);
  void write_view(int k, const StepView& view);
  // step()'s checks: the count, every copy started, each copy's actions under its mask.
  template <typename Action>
  void check_actions(std::span<const Action> actions) const;
  // Steps every copy with checked actions (auto-resetting those whose episode ends).
  void advance(std::span<const int> actions);

  EnvSpec spec_;
  int copies_ = 0, threads_ = 1, state_size_ = 0;
  std::vector<std::unique_ptr<MultiAgentEnv>> envs_;
  std::vector<EpisodeSeedStream> seed_streams_;
  std::vector<float> observations_, rewards_, states_, final_observations_, final_states_;
  std::vector<std::uint8_t> masks_, final_masks_, terminated_, truncated_;
  std::vector<std::int32_t> episode_steps_;
  std::vector<std::uint64_t> episode_seeds_;
  std::vector<EpisodeMetrics> ended_metrics_;
  std::vector<char> started_;
  std::vector<int> narrowed_;  // step(int64)'s actions as int, once checked

  // The pool: workers 1..threads-1 wait for a new generation, spinning briefly before they sleep
  // (a step follows the last within microseconds while a learner collects); the caller's thread
  // is worker 0 and waits for the others the same way.
  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  const std::function<void(int)>* work_ = nullptr;
  std::atomic<std::uint64_t> generation_{0};
  std::atomic<int> pending_{0};
  bool stopping_ = false;
  std::vector<std::exception_ptr> errors_;
};

}  // namespace marl
