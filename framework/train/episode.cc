#include "framework/train/episode.h"

#include "framework/core/error.h"

#include <algorithm>
#include <limits>

namespace marl {
namespace {

constexpr std::uint64_t kEvalStream = 0xE7A1;

void add_stats(Stats& sums, const Stats& stats) {
  for (const auto& [key, value] : stats) sums[key] += value;
}

// One episode in progress: its environment, the view the next act sees, what the transition
// needs kept across the step, and the running result. run_episode drives one; the lockstep
// collector drives several side by side.
class EpisodeInProgress {
 public:
  EpisodeInProgress(MultiAgentEnv& env, Learner& learner, std::uint64_t seed, std::vector<std::string>* trace)
      : env_(env), learner_(learner), trace_(trace) {
    const EnvSpec& spec = env.spec();
    result_.seed = seed;
    result_.agent_returns.assign(spec.num_agents, 0.0);
    actions_.resize(spec.num_agents);
    learner.attach(env);
    view_ = env.reset(seed);
    record_trace();
  }

  bool done() const { return done_; }

  // Acts and steps once; with `learning` the transition (from copy `stream`) reaches the learner
  // and the updates due run. With `mark_stream`, a NumericalError leaves with the copy and the
  // step of its episode (for the trainer, which sees a round of episodes, not this one).
  void step(ActMode mode, Rng& rng, bool learning, int stream, bool mark_stream = false) {
    if (!mark_stream) return step_once(mode, rng, learning, stream);
    const int steps_before = result_.steps;
    try {
      step_once(mode, rng, learning, stream);
    } catch (const NumericalError& error) {
      NumericalFault fault = error.fault();
      fault.stream = stream;
      if (fault.episode_step < 0) fault.episode_step = steps_before + 1;
      throw NumericalError(fault);
    }
  }

 private:
  void step_once(ActMode mode, Rng& rng, bool learning, int stream) {
    const EnvSpec& spec = env_.spec();
    learner_.act(view_, mode, rng, actions_);
    // The step overwrites the environment's buffers: keep what the transition needs.
    if (learning) {
      observations_.assign(view_.observations.begin(), view_.observations.end());
      masks_.assign(view_.action_masks.begin(), view_.action_masks.end());
      state_.assign(view_.state.begin(), view_.state.end());
    }
    const StepView next = env_.step(actions_);
    ++result_.steps;
    record_trace();
    for (int agent = 0; agent < spec.num_agents; ++agent) result_.agent_returns[agent] += next.rewards[agent];
    if (learning) {
      TransitionView transition{observations_, masks_, state_, actions_, next.rewards, next.observations,
                                next.action_masks, next.state, next.terminated, next.truncated, stream};
      learner_.observe(transition);
      for (int due = learner_.updates_due(); due > 0; --due) {
        add_stats(update_sums_, learner_.update());
        ++result_.updates;
      }
    }
    if (next.terminated || next.truncated) {
      done_ = true;
      return;
    }
    if (result_.steps > spec.horizon)
      throw Error(spec.name + ": episode ran past its horizon of " + std::to_string(spec.horizon) +
                  " steps without truncation (the scenario breaks the environment contract)");
    view_ = next;
  }


 public:
  EpisodeResult finish() {
    double total = 0.0;
    for (double r : result_.agent_returns) total += r;
    result_.return_mean = total / env_.spec().num_agents;
    result_.metrics = env_.metrics();
    if (result_.updates > 0)
      for (const auto& [key, value] : update_sums_) result_.update_means[key] = value / result_.updates;
    return std::move(result_);
  }

 private:
  void record_trace() {
    if (!trace_) return;
    if (std::string record = env_.trace_record_json(); !record.empty()) trace_->push_back(std::move(record));
  }

  MultiAgentEnv& env_;
  Learner& learner_;
  std::vector<std::string>* trace_;
  EpisodeResult result_;
  StepView view_;
  std::vector<int> actions_;
  std::vector<float> observations_, state_;
  std::vector<std::uint8_t> masks_;
  Stats update_sums_;
  bool done_ = false;
};

}  // namespace

EpisodeResult run_episode(MultiAgentEnv& env, Learner& learner, ActMode mode, Rng& rng, std::uint64_t seed,
                          bool learning, std::vector<std::string>* trace) {
  EpisodeInProgress episode(env, learner, seed, trace);
  while (!episode.done()) episode.step(mode, rng, learning, 0);
  return episode.finish();
}

std::vector<EpisodeResult> run_episodes_in_lockstep(std::span<MultiAgentEnv* const> envs, Learner& learner, Rng& rng,
                                                    std::span<const std::uint64_t> seeds) {
  if (envs.size() != seeds.size())
    throw Error("run_episodes_in_lockstep: " + std::to_string(envs.size()) + " environments for " +
                std::to_string(seeds.size()) + " seeds");
  std::vector<EpisodeInProgress> episodes;
  episodes.reserve(envs.size());
  for (std::size_t k = 0; k < envs.size(); ++k) episodes.emplace_back(*envs[k], learner, seeds[k], nullptr);
  for (bool running = true; running;) {
    running = false;
    for (std::size_t k = 0; k < episodes.size(); ++k) {
      if (episodes[k].done()) continue;
      episodes[k].step(ActMode::Explore, rng, /*learning=*/true, static_cast<int>(k), /*mark_stream=*/true);
      running |= !episodes[k].done();
    }
  }
  std::vector<EpisodeResult> results;
  for (auto& episode : episodes) results.push_back(episode.finish());
  return results;
}

std::vector<EpisodeResult> evaluate(MultiAgentEnv& env, Learner& learner, std::uint64_t first_seed, int episodes,
                                    std::vector<std::string>* first_episode_trace) {
  std::vector<EpisodeResult> results;
  for (int i = 0; i < episodes; ++i) {
    const std::uint64_t seed = first_seed + static_cast<std::uint64_t>(i);
    Rng rng(derive_seed(seed, kEvalStream));
    results.push_back(run_episode(env, learner, ActMode::Greedy, rng, seed, false, i == 0 ? first_episode_trace : nullptr));
  }
  return results;
}

std::uint64_t evaluation_seed_count(const TrainerSettings& trainer) {
  // The absolute metric's episodes extend the evaluation's; saturating where the product would
  // pass 2^63 - 1 (eval_episodes is at most that, the factor at most 1000, both validated).
  const auto episodes = static_cast<std::uint64_t>(trainer.eval_episodes);
  const auto factor = static_cast<std::uint64_t>(std::max<std::int64_t>(1, trainer.absolute_metric_factor));
  const std::uint64_t limit = static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
  return episodes > limit / factor ? limit : episodes * factor;
}

bool is_evaluation_seed(std::uint64_t seed, const TrainerSettings& trainer) {
  // eval_seed and the count are at most 2^63 - 1 each, so the range never wraps.
  return seed >= trainer.eval_seed && seed - trainer.eval_seed < evaluation_seed_count(trainer);
}

std::uint64_t training_episode_seed(std::uint64_t run_seed, std::int64_t episode, const TrainerSettings& trainer) {
  std::uint64_t seed = derive_seed(run_seed, static_cast<std::uint64_t>(episode));
  for (std::uint64_t again = 1; is_evaluation_seed(seed, trainer); ++again) seed = derive_seed(seed, again);
  return seed;
}

}  // namespace marl
