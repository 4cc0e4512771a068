#include "framework/train/episode.h"

#include "framework/core/error.h"

namespace marl {
namespace {

constexpr std::uint64_t kEvalStream = 0xE7A1;

void add_stats(Stats& sums, const Stats& stats) {
  for (const auto& [key, value] : stats) sums[key] += value;
}

}  // namespace

EpisodeResult run_episode(MultiAgentEnv& env, Learner& learner, ActMode mode, Rng& rng, std::uint64_t seed,
                          bool learning, std::vector<std::string>* trace) {
  const EnvSpec& spec = env.spec();
  EpisodeResult result;
  result.seed = seed;
  result.agent_returns.assign(spec.num_agents, 0.0);
  std::vector<int> actions(spec.num_agents);
  std::vector<float> observations, state;
  std::vector<std::uint8_t> masks;
  Stats update_sums;

  learner.attach(env);
  StepView view = env.reset(seed);
  auto record_trace = [&] {
    if (!trace) return;
    if (std::string record = env.trace_record_json(); !record.empty()) trace->push_back(std::move(record));
  };
  record_trace();
  while (true) {
    learner.act(view, mode, rng, actions);
    // The step overwrites the environment's buffers: keep what the transition needs.
    if (learning) {
      observations.assign(view.observations.begin(), view.observations.end());
      masks.assign(view.action_masks.begin(), view.action_masks.end());
      state.assign(view.state.begin(), view.state.end());
    }
    const StepView next = env.step(actions);
    ++result.steps;
    record_trace();
    for (int agent = 0; agent < spec.num_agents; ++agent) result.agent_returns[agent] += next.rewards[agent];
    if (learning) {
      TransitionView transition{observations, masks, state, actions, next.rewards, next.observations,
                                next.action_masks, next.state, next.terminated, next.truncated};
      learner.observe(transition);
      for (int due = learner.updates_due(); due > 0; --due) {
        add_stats(update_sums, learner.update());
        ++result.updates;
      }
    }
    if (next.terminated || next.truncated) break;
    if (result.steps > spec.horizon)
      throw Error(spec.name + ": episode ran past its horizon of " + std::to_string(spec.horizon) +
                  " steps without truncation (the scenario breaks the environment contract)");
    view = next;
  }
  double total = 0.0;
  for (double r : result.agent_returns) total += r;
  result.return_mean = total / spec.num_agents;
  result.metrics = env.metrics();
  if (result.updates > 0)
    for (const auto& [key, value] : update_sums) result.update_means[key] = value / result.updates;
  return result;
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

bool is_evaluation_seed(std::uint64_t seed, const TrainerSettings& trainer) {
  // eval_seed and eval_episodes are at most 2^63 - 1 each (validated), so the range never wraps.
  return seed >= trainer.eval_seed && seed - trainer.eval_seed < static_cast<std::uint64_t>(trainer.eval_episodes);
}

std::uint64_t training_episode_seed(std::uint64_t run_seed, std::int64_t episode, const TrainerSettings& trainer) {
  std::uint64_t seed = derive_seed(run_seed, static_cast<std::uint64_t>(episode));
  for (std::uint64_t again = 1; is_evaluation_seed(seed, trainer); ++again) seed = derive_seed(seed, again);
  return seed;
}

}  // namespace marl
