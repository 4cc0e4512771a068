// BatchedEnv (framework/core/batched_env.h), the core of the Python VectorEnv: K copies stepped
// on a thread pool give, for any thread count, exactly what K environments stepped one after the
// other give under the EpisodeSeedStream rule, auto-reset included.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <set>
#include <string>
#include <vector>

#include "framework/config/loader.h"
#include "framework/config/value.h"
#include "framework/core/batched_env.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"
#include "framework/train/experiment.h"

namespace marl {
namespace {

struct Recorded {
  std::vector<float> observations, rewards, states;
  std::vector<std::uint8_t> masks, done;
  std::vector<double> ended_scalars;  // every scalar metric of every ended episode, in order (NaN as -1e300)
};

// Metrics may be NaN (uavbs: slots to full association of an episode that never got there).
double comparable(double value) { return std::isnan(value) ? -1e300 : value; }

// Legal actions drawn from `rng` under each copy's current masks.
std::vector<int> random_legal_actions(const EnvSpec& spec, std::span<const std::uint8_t> masks, int copies, Rng& rng) {
  std::vector<int> actions;
  for (int k = 0; k < copies; ++k)
    for (int agent = 0; agent < spec.num_agents; ++agent) {
      std::vector<int> legal;
      for (int a = 0; a < spec.num_actions; ++a)
        if (masks[(static_cast<std::size_t>(k) * spec.num_agents + agent) * spec.num_actions + a]) legal.push_back(a);
      actions.push_back(legal[rng.uniform_int(static_cast<std::uint64_t>(legal.size()))]);
    }
  return actions;
}

Recorded run_batched(const ScenarioInfo& info, const config::Params& params, int copies, int threads, int steps) {
  BatchedEnv batch([&] { return info.make(params, 7); }, copies, threads);
  EXPECT_EQ(batch.threads(), std::min(threads, (copies + BatchedEnv::kMinCopiesPerThread - 1) / BatchedEnv::kMinCopiesPerThread));
  std::vector<std::uint64_t> seeds;
  for (int k = 0; k < copies; ++k) seeds.push_back(100 + static_cast<std::uint64_t>(k));
  batch.reset(seeds);
  Rng rng(3);
  Recorded out;
  for (int t = 0; t < steps; ++t) {
    batch.step(random_legal_actions(batch.spec(), batch.masks(), copies, rng));
    out.observations.insert(out.observations.end(), batch.observations().begin(), batch.observations().end());
    out.masks.insert(out.masks.end(), batch.masks().begin(), batch.masks().end());
    out.rewards.insert(out.rewards.end(), batch.rewards().begin(), batch.rewards().end());
    out.states.insert(out.states.end(), batch.states().begin(), batch.states().end());
    for (int k = 0; k < copies; ++k) {
      const bool ended = batch.terminated()[k] || batch.truncated()[k];
      out.done.push_back(ended);
      if (ended)
        for (const auto& [name, value] : batch.ended_metrics()[static_cast<std::size_t>(k)].scalars) out.ended_scalars.push_back(comparable(value));
    }
  }
  return out;
}

// The same copies as separate environments, stepped one after the other.
Recorded run_sequential(const ScenarioInfo& info, const config::Params& params, int copies, int steps) {
  std::vector<std::unique_ptr<MultiAgentEnv>> envs;
  std::vector<EpisodeSeedStream> streams(static_cast<std::size_t>(copies));
  std::vector<StepView> views;
  for (int k = 0; k < copies; ++k) {
    envs.push_back(info.make(params, 7));
    views.push_back(envs.back()->reset(streams[static_cast<std::size_t>(k)].restart(100 + static_cast<std::uint64_t>(k))));
  }
  const EnvSpec& spec = envs[0]->spec();
  Rng rng(3);
  Recorded out;
  for (int t = 0; t < steps; ++t) {
    std::vector<std::uint8_t> masks;
    for (const auto& view : views) masks.insert(masks.end(), view.action_masks.begin(), view.action_masks.end());
    const std::vector<int> actions = random_legal_actions(spec, masks, copies, rng);
    std::vector<float> observations, rewards, states;
    std::vector<std::uint8_t> next_masks;
    for (int k = 0; k < copies; ++k) {
      const auto index = static_cast<std::size_t>(k);
      StepView view = envs[index]->step(std::span(actions).subspan(index * spec.num_agents, spec.num_agents));
      const std::vector<float> step_rewards(view.rewards.begin(), view.rewards.end());
      const bool ended = view.terminated || view.truncated;
      out.done.push_back(ended);
      if (ended) {
        for (const auto& [name, value] : envs[index]->metrics().scalars) out.ended_scalars.push_back(comparable(value));
        view = envs[index]->reset(streams[index].next());
      }
      views[index] = view;
      observations.insert(observations.end(), view.observations.begin(), view.observations.end());
      next_masks.insert(next_masks.end(), view.action_masks.begin(), view.action_masks.end());
      rewards.insert(rewards.end(), step_rewards.begin(), step_rewards.end());
      const std::span<const float> state = global_state(spec, view);
      states.insert(states.end(), state.begin(), state.end());
    }
    out.observations.insert(out.observations.end(), observations.begin(), observations.end());
    out.masks.insert(out.masks.end(), next_masks.begin(), next_masks.end());
    out.rewards.insert(out.rewards.end(), rewards.begin(), rewards.end());
    out.states.insert(out.states.end(), states.begin(), states.end());
  }
  return out;
}

TEST(BatchedEnv, EveryScenarioStepsAsSeparateEnvironmentsForAnyThreadCount) {
  for (const auto& [name, info] : registries().scenarios.entries()) {
    SCOPED_TRACE(name);
    const config::Params params = validate_scenario_table(info, {});
    const int horizon = info.make(params, 7)->spec().horizon;
    const int steps = std::min(2 * horizon + 2, 150);  // auto-resets in every copy
    // 40 copies: up to 3 threads of at least kMinCopiesPerThread copies each.
    const Recorded sequential = run_sequential(info, params, 40, steps);
    ASSERT_GT(std::count(sequential.done.begin(), sequential.done.end(), 1), 40) << "the episodes must end and restart";
    for (int threads : {1, 2, 3, 8}) {
      SCOPED_TRACE(threads);
      const Recorded batched = run_batched(info, params, 40, threads, steps);
      EXPECT_EQ(batched.observations, sequential.observations);
      EXPECT_EQ(batched.masks, sequential.masks);
      EXPECT_EQ(batched.rewards, sequential.rewards);
      EXPECT_EQ(batched.states, sequential.states);
      EXPECT_EQ(batched.done, sequential.done);
      EXPECT_EQ(batched.ended_scalars, sequential.ended_scalars);
    }
  }
}

TEST(BatchedEnv, AnIllegalActionNamesItsCopyAndStepsNoCopy) {
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  const config::Params params = validate_scenario_table(info, {});
  BatchedEnv batch([&] { return info.make(params, 1); }, 3, 2);
  EXPECT_THROW(batch.step(std::vector<int>(3 * static_cast<std::size_t>(batch.spec().num_agents), 0)), Error);  // before reset
  batch.reset(std::vector<std::uint64_t>{1, 2, 3});
  const EnvSpec& spec = batch.spec();
  std::vector<int> actions(3 * static_cast<std::size_t>(spec.num_agents), -1);
  Rng rng(1);
  const std::vector<int> legal = random_legal_actions(spec, batch.masks(), 3, rng);
  std::copy(legal.begin(), legal.end(), actions.begin());
  // Copy 2, agent 1: the first action its mask forbids.
  const auto mask = batch.masks().subspan((2 * static_cast<std::size_t>(spec.num_agents) + 1) * spec.num_actions, spec.num_actions);
  const auto forbidden = std::find(mask.begin(), mask.end(), 0);
  ASSERT_NE(forbidden, mask.end()) << "uavbs forbids some action at reset";
  actions[2 * static_cast<std::size_t>(spec.num_agents) + 1] = static_cast<int>(forbidden - mask.begin());
  const std::vector<float> before(batch.observations().begin(), batch.observations().end());
  try {
    batch.step(actions);
    FAIL() << "an illegal action was accepted";
  } catch (const IllegalActionError& error) {
    EXPECT_NE(std::string(error.what()).find("copy 2: uavbs: step 0, agent 1: action"), std::string::npos) << error.what();
  }
  EXPECT_EQ(std::vector<float>(batch.observations().begin(), batch.observations().end()), before);
  EXPECT_EQ(batch.episode_steps()[0], 0) << "no copy was stepped";
  EXPECT_THROW(batch.reset(std::vector<std::uint64_t>{1, 2}), Error);
  EXPECT_THROW(BatchedEnv([&] { return info.make(params, 1); }, 0, 1), Error);
  EXPECT_THROW(BatchedEnv([&] { return info.make(params, 1); }, 2, 0), Error);
}

// The Python bindings hand over int64 arrays: they are checked under the same rule before they
// are narrowed, so 2^32 (0 as an int32, a legal index) is refused as itself, and legal wide
// actions step the copies as their int twins do.
TEST(BatchedEnv, WideActionsAreCheckedBeforeTheyAreNarrowed) {
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  const config::Params params = validate_scenario_table(info, {});
  BatchedEnv wide([&] { return info.make(params, 1); }, 2, 1), narrow([&] { return info.make(params, 1); }, 2, 1);
  wide.reset(std::vector<std::uint64_t>{4, 5});
  narrow.reset(std::vector<std::uint64_t>{4, 5});
  const EnvSpec& spec = wide.spec();
  Rng rng(2);
  for (int t = 0; t < 3; ++t) {
    const std::vector<int> actions = random_legal_actions(spec, narrow.masks(), 2, rng);
    std::vector<std::int64_t> wide_actions(actions.begin(), actions.end());
    if (t == 0) {
      std::vector<std::int64_t> beyond = wide_actions;
      beyond[static_cast<std::size_t>(spec.num_agents)] = std::int64_t{1} << 32;  // copy 1, agent 0
      try {
        wide.step(std::span<const std::int64_t>(beyond));
        FAIL() << "2^32 was accepted";
      } catch (const IllegalActionError& error) {
        EXPECT_EQ(std::string(error.what()), "copy 1: uavbs: step 0, agent 0: action 4294967296 is outside [0, " +
                                                 std::to_string(spec.num_actions) + ")");
      }
      EXPECT_EQ(wide.episode_steps()[0], 0) << "no copy was stepped";
    }
    wide.step(std::span<const std::int64_t>(wide_actions));
    narrow.step(actions);
    EXPECT_EQ(std::vector<float>(wide.observations().begin(), wide.observations().end()),
              std::vector<float>(narrow.observations().begin(), narrow.observations().end()));
    EXPECT_EQ(std::vector<float>(wide.rewards().begin(), wide.rewards().end()),
              std::vector<float>(narrow.rewards().begin(), narrow.rewards().end()));
  }
  const std::vector<std::uint8_t> masks(wide.masks().begin(), wide.masks().begin() + spec.mask_size());
  const std::vector<std::int64_t> below(static_cast<std::size_t>(spec.num_agents), -(std::int64_t{1} << 40));
  EXPECT_THROW(check_joint_action(spec, masks, below, 0), IllegalActionError);
}

// ---------------------------------------------------------------------------------------------
// What only Python reads (python/marlcpp/vector.py's infos["final_observation"] and
// infos["episode"]): the end of each episode and the auto-reset, checked copy by copy against
// plain environments stepped by hand with the same seeds and actions. Every expected value comes
// from the MultiAgentEnv API; the seed of each later episode is worked out from derive_seed as
// batched_env.h documents it, not taken from EpisodeSeedStream.

// One copy played by hand through the plain Env API, with the episode's return and length
// summed by hand.
struct HandPlayedCopy {
  std::unique_ptr<MultiAgentEnv> env;
  std::uint64_t first_seed = 0;
  std::uint64_t episodes_started = 0;  // the next episode's seed is derive_seed(first_seed, episodes_started)
  std::vector<float> observations, states;
  std::vector<std::uint8_t> masks;
  std::vector<double> return_per_agent;
  int length = 0;
  std::vector<int> first_joint_action;  // of the current episode (matrix_game's choice of game)

  void keep(const EnvSpec& spec, const StepView& view) {
    observations.assign(view.observations.begin(), view.observations.end());
    masks.assign(view.action_masks.begin(), view.action_masks.end());
    const std::span<const float> state = global_state(spec, view);
    states.assign(state.begin(), state.end());
  }
  void start(const EnvSpec& spec, std::uint64_t seed) {
    keep(spec, env->reset(seed));
    ++episodes_started;
    return_per_agent.assign(static_cast<std::size_t>(spec.num_agents), 0.0);
    length = 0;
    first_joint_action.clear();
  }
};

// Copy k's rows of a [copies, width] buffer.
template <typename T>
std::vector<T> row_of(std::span<const T> all, int k, std::size_t width) {
  const auto first = all.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(k) * width);
  return std::vector<T>(first, first + static_cast<std::ptrdiff_t>(width));
}

// Checks a scenario's reported metrics of an ended episode against what the hand-played copy
// summed and recorded.
using HandMetricsCheck = std::function<void(const EpisodeMetrics& reported, const HandPlayedCopy& copy)>;

struct EndCounts {
  int terminated = 0, truncated = 0;
  std::set<int> lengths;       // of the ended episodes
  int steps_some_ended = 0;    // steps in which some copies ended and others went on
};

EndCounts check_ends_against_hand_played_copies(const ScenarioInfo& info, const config::Params& params, int copies,
                                                int threads, int steps, const HandMetricsCheck& hand_metrics) {
  BatchedEnv batch([&] { return info.make(params, 7); }, copies, threads);
  const EnvSpec& spec = batch.spec();
  const std::size_t obs_width = spec.observation_size(), mask_width = spec.mask_size(),
                    state_width = static_cast<std::size_t>(batch.state_size()),
                    agents = static_cast<std::size_t>(spec.num_agents);
  std::vector<HandPlayedCopy> hand(static_cast<std::size_t>(copies));
  std::vector<std::uint64_t> seeds;
  for (int k = 0; k < copies; ++k) {
    HandPlayedCopy& copy = hand[static_cast<std::size_t>(k)];
    copy.env = info.make(params, 7);
    copy.first_seed = 500 + 3 * static_cast<std::uint64_t>(k);
    copy.start(spec, copy.first_seed);
    seeds.push_back(copy.first_seed);
  }
  batch.reset(seeds);
  Rng rng(11);
  EndCounts counts;
  for (int t = 0; t < steps; ++t) {
    SCOPED_TRACE("step " + std::to_string(t));
    std::vector<std::uint8_t> hand_masks;
    for (const HandPlayedCopy& copy : hand) hand_masks.insert(hand_masks.end(), copy.masks.begin(), copy.masks.end());
    const std::vector<int> actions = random_legal_actions(spec, hand_masks, copies, rng);
    // What the copies that go on must leave untouched.
    const std::vector<float> final_observations_before(batch.final_observations().begin(), batch.final_observations().end());
    const std::vector<std::uint8_t> final_masks_before(batch.final_masks().begin(), batch.final_masks().end());
    const std::vector<float> final_states_before(batch.final_states().begin(), batch.final_states().end());
    const std::vector<EpisodeMetrics> ended_metrics_before = batch.ended_metrics();
    const std::vector<std::uint64_t> seeds_before(batch.episode_seeds().begin(), batch.episode_seeds().end());
    batch.step(actions);
    int ended_now = 0;
    for (int k = 0; k < copies; ++k) {
      SCOPED_TRACE("copy " + std::to_string(k));
      HandPlayedCopy& copy = hand[static_cast<std::size_t>(k)];
      const std::span<const int> joint(actions.data() + static_cast<std::size_t>(k) * agents, agents);
      if (copy.length == 0) copy.first_joint_action.assign(joint.begin(), joint.end());
      const StepView view = copy.env->step(joint);
      const std::vector<float> step_rewards(view.rewards.begin(), view.rewards.end());
      for (std::size_t a = 0; a < agents; ++a) copy.return_per_agent[a] += step_rewards[a];
      ++copy.length;
      copy.keep(spec, view);
      const bool terminated = view.terminated, truncated = view.truncated;
      EXPECT_EQ(batch.terminated()[k], terminated ? 1 : 0);
      EXPECT_EQ(batch.truncated()[k], truncated ? 1 : 0);
      // The step's rewards, also where the copy was reset after it.
      EXPECT_EQ(row_of(batch.rewards(), k, agents), step_rewards);
      if (!terminated && !truncated) {
        EXPECT_EQ(row_of(batch.observations(), k, obs_width), copy.observations);
        EXPECT_EQ(row_of(batch.masks(), k, mask_width), copy.masks);
        EXPECT_EQ(row_of(batch.states(), k, state_width), copy.states);
        EXPECT_EQ(batch.episode_steps()[k], copy.length);
        EXPECT_EQ(batch.episode_seeds()[k], seeds_before[static_cast<std::size_t>(k)]);
        EXPECT_EQ(row_of(batch.final_observations(), k, obs_width), row_of(std::span<const float>(final_observations_before), k, obs_width));
        EXPECT_EQ(row_of(batch.final_masks(), k, mask_width), row_of(std::span<const std::uint8_t>(final_masks_before), k, mask_width));
        EXPECT_EQ(row_of(batch.final_states(), k, state_width), row_of(std::span<const float>(final_states_before), k, state_width));
        EXPECT_EQ(batch.ended_metrics()[static_cast<std::size_t>(k)].scalars, ended_metrics_before[static_cast<std::size_t>(k)].scalars);
        continue;
      }
      ++ended_now;
      counts.terminated += terminated;
      counts.truncated += truncated;
      counts.lengths.insert(copy.length);
      // The ended episode's last step.
      EXPECT_EQ(row_of(batch.final_observations(), k, obs_width), copy.observations);
      EXPECT_EQ(row_of(batch.final_masks(), k, mask_width), copy.masks);
      EXPECT_EQ(row_of(batch.final_states(), k, state_width), copy.states);
      const EpisodeMetrics metrics = copy.env->metrics();
      const EpisodeMetrics& reported = batch.ended_metrics()[static_cast<std::size_t>(k)];
      EXPECT_EQ(reported.scalars, metrics.scalars);
      EXPECT_EQ(reported.series, metrics.series);
      hand_metrics(reported, copy);
      // The next episode: the stream's next seed after the copy's first.
      const std::uint64_t next_seed = derive_seed(copy.first_seed, copy.episodes_started);
      copy.start(spec, next_seed);
      EXPECT_EQ(batch.episode_seeds()[k], next_seed);
      EXPECT_EQ(batch.episode_steps()[k], 0);
      EXPECT_EQ(row_of(batch.observations(), k, obs_width), copy.observations);
      EXPECT_EQ(row_of(batch.masks(), k, mask_width), copy.masks);
      EXPECT_EQ(row_of(batch.states(), k, state_width), copy.states);
    }
    counts.steps_some_ended += ended_now > 0 && ended_now < copies;
  }
  return counts;
}

// CartPole cut at 30 steps: random pushes topple some poles before the horizon (terminated) and
// not others (truncated), so the copies end at different steps.
TEST(BatchedEnv, EndedEpisodesMatchHandPlayedCartPolesForAnyThreadCount) {
  const ScenarioInfo& info = registries().scenarios.get("cartpole");
  config::Table table;
  config::apply_overrides(table, {"max_steps=30"});
  const config::Params params = validate_scenario_table(info, table);
  const auto hand_metrics = [](const EpisodeMetrics& reported, const HandPlayedCopy& copy) {
    // CartPole pays 1 per step, so the return, the length and balanced_steps coincide.
    EXPECT_EQ(reported.scalars.at("balanced_steps"), copy.length);
    EXPECT_EQ(reported.scalars.at("balanced_steps"), copy.return_per_agent[0]);
  };
  for (int threads : {1, 2, 3, 8}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    const EndCounts counts = check_ends_against_hand_played_copies(info, params, 40, threads, 100, hand_metrics);
    EXPECT_GT(counts.terminated, 0) << "some poles must fall";
    EXPECT_GT(counts.truncated, 0) << "some episodes must reach the horizon";
    EXPECT_GT(counts.lengths.size(), 5u) << "the episodes must end after different numbers of steps";
    EXPECT_GT(counts.steps_some_ended, 10) << "copies must end while others go on";
  }
}

// The two-step game of QMIX: its global state (the stage, one-hot) is not the observations, and
// the final state says which game agent 0 chose, which the first state of the next episode does
// not. Both endings: terminal (terminated) and the repeated game (truncated).
TEST(BatchedEnv, EndedEpisodesMatchHandPlayedTwoStepGamesWithTheirOwnState) {
  const ScenarioInfo& info = registries().scenarios.get("matrix_game");
  for (const bool terminal : {true, false}) {
    SCOPED_TRACE(terminal ? "terminal" : "truncated");
    const config::Table table = config::parse_toml_text(std::string("steps = 1\nterminal = ") + (terminal ? "true" : "false") +
                                                            "\npayoff = [[7.0, 7.0], [7.0, 7.0]]\n"
                                                            "[[other_games]]\npayoff = [[0.0, 1.0], [1.0, 8.0]]\n",
                                                        "two_step");
    const config::Params params = validate_scenario_table(info, table);
    ASSERT_GT(info.make(params, 7)->spec().state_dim, 0) << "the game has a state of its own";
    const auto hand_metrics = [](const EpisodeMetrics& reported, const HandPlayedCopy& copy) {
      // The choice step pays nothing; the one play after it pays the return.
      ASSERT_EQ(copy.length, 2);
      EXPECT_EQ(reported.scalars.at("game"), copy.first_joint_action[0]);
      EXPECT_EQ(reported.scalars.at("payoff_mean"), copy.return_per_agent[0]);
      EXPECT_EQ(reported.scalars.at("payoff_mean"), copy.return_per_agent[1]);
      EXPECT_EQ(reported.scalars.at("optimal_rate"), copy.return_per_agent[0] == 8.0 ? 1.0 : 0.0);
    };
    for (int threads : {1, 3}) {
      SCOPED_TRACE("threads " + std::to_string(threads));
      const EndCounts counts = check_ends_against_hand_played_copies(info, params, 40, threads, 7, hand_metrics);
      EXPECT_EQ(counts.terminated, terminal ? 3 * 40 : 0);
      EXPECT_EQ(counts.truncated, terminal ? 0 : 3 * 40);
    }
  }
}

}  // namespace
}  // namespace marl
