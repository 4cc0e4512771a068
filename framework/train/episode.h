#pragma once
// One episode through the learner, greedy evaluation episodes, and the seeds of both: the loop
// reset -> act -> step -> observe -> updates_due/update that the trainer runs.
//
// Determinism: training episode e of a run uses the environment seed
// training_episode_seed(run.seed, e), never one of the evaluation seeds; evaluation episode i
// uses seed eval_seed + i and an exploration stream of its own, so evaluating never perturbs
// training.

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/learner.h"
#include "framework/train/experiment.h"

namespace marl {

struct EpisodeResult {
  std::uint64_t seed = 0;
  int steps = 0;
  std::vector<double> agent_returns;
  double return_mean = 0.0;
  EpisodeMetrics metrics;
  Stats update_means;  // mean of each update statistic over the episode's updates
  int updates = 0;
};

// Plays one episode. With `learning`, transitions go to the learner and due updates run. With
// `trace`, the environment's trace_record_json() after the reset and after every step is
// appended to it (nothing when the scenario writes no trace).
EpisodeResult run_episode(MultiAgentEnv& env, Learner& learner, ActMode mode, Rng& rng, std::uint64_t seed,
                          bool learning, std::vector<std::string>* trace = nullptr);

// Plays one training episode in each of `envs` at once, in lockstep: at every step each copy
// still running acts (in copy order, drawing from `rng`) and steps, its transition reaches the
// learner with stream = its copy's index, and then the updates due run. Copy k starts from
// seeds[k]; a copy whose episode has ended waits for the others. Returns one result per copy.
// For learners with parallel_envs() > 1; end_episode() is the caller's, after the round.
std::vector<EpisodeResult> run_episodes_in_lockstep(std::span<MultiAgentEnv* const> envs, Learner& learner, Rng& rng,
                                                    std::span<const std::uint64_t> seeds);

// Greedy evaluation: episode i uses environment seed first_seed + i. With `first_episode_trace`,
// episode 0's trace records are collected into it (see run_episode).
std::vector<EpisodeResult> evaluate(MultiAgentEnv& env, Learner& learner, std::uint64_t first_seed, int episodes,
                                    std::vector<std::string>* first_episode_trace = nullptr);

// Whether `seed` is one of the evaluation seeds [eval_seed, eval_seed + evaluation_seed_count).
bool is_evaluation_seed(std::uint64_t seed, const TrainerSettings& trainer);
// How many seeds from eval_seed on the evaluations use: eval_episodes, times
// absolute_metric_factor where the absolute metric is on.
std::uint64_t evaluation_seed_count(const TrainerSettings& trainer);

// The environment seed of training episode `episode`: derive_seed(run_seed, episode), derived
// again (derive_seed(seed, k), k = 1, 2, ...) while it is an evaluation seed, so that per-episode
// layouts seen in training are never the held-out evaluation layouts. (The re-derivation
// almost never happens: the range holds eval_episodes of 2^64 seeds.)
std::uint64_t training_episode_seed(std::uint64_t run_seed, std::int64_t episode, const TrainerSettings& trainer);

}  // namespace marl
