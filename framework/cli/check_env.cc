#include "framework/cli/check_env.h"

#include <cmath>
#include <fmt/format.h>

#include "framework/cli/commands.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/config/loader.h"
#include "framework/train/experiment.h"

namespace marl {
namespace {

// Everything observable in one episode played with seeded random legal actions.
struct Trace {
  std::vector<float> observations, rewards, states;
  std::vector<std::uint8_t> masks;
  std::vector<int> actions;
  int steps = 0;
  bool terminated = false, truncated = false;
  bool operator==(const Trace&) const = default;
};

struct Problem {
  std::string text;
};

void require(bool condition, const std::string& text) {
  if (!condition) throw Problem{text};
}

void check_view(const EnvSpec& spec, const StepView& view, int step) {
  const std::string where = fmt::format("step {}", step);
  require(view.observations.size() == spec.observation_size(),
          fmt::format("{}: {} observation floats, spec says {} agents x {}", where, view.observations.size(),
                      spec.num_agents, spec.obs_dim));
  require(view.action_masks.size() == spec.mask_size(),
          fmt::format("{}: {} mask entries, spec says {} agents x {} actions", where, view.action_masks.size(),
                      spec.num_agents, spec.num_actions));
  require(view.rewards.size() == static_cast<std::size_t>(spec.num_agents),
          fmt::format("{}: {} rewards for {} agents", where, view.rewards.size(), spec.num_agents));
  require(view.state.size() == static_cast<std::size_t>(spec.state_dim),
          fmt::format("{}: state has {} floats, spec says {}", where, view.state.size(), spec.state_dim));
  for (float x : view.observations) require(std::isfinite(x), where + ": non-finite observation");
  for (float x : view.rewards) require(std::isfinite(x), where + ": non-finite reward");
  for (float x : view.state) require(std::isfinite(x), where + ": non-finite state");
  require(view.step == step, fmt::format("{}: the view reports step {}", where, view.step));
}

Trace play(MultiAgentEnv& env, std::uint64_t seed, std::uint64_t action_seed) {
  const EnvSpec& spec = env.spec();
  Rng rng(action_seed);
  Trace trace;
  StepView view = env.reset(seed);
  check_view(spec, view, 0);
  std::vector<int> actions(spec.num_agents);
  while (true) {
    trace.observations.insert(trace.observations.end(), view.observations.begin(), view.observations.end());
    trace.masks.insert(trace.masks.end(), view.action_masks.begin(), view.action_masks.end());
    trace.states.insert(trace.states.end(), view.state.begin(), view.state.end());
    for (int agent = 0; agent < spec.num_agents; ++agent) {
      std::vector<int> legal;
      for (int a = 0; a < spec.num_actions; ++a)
        if (view.action_masks[static_cast<std::size_t>(agent) * spec.num_actions + a]) legal.push_back(a);
      require(!legal.empty(), fmt::format("step {}: agent {} has no legal action", trace.steps, agent));
      actions[agent] = legal[rng.uniform_int(legal.size())];
    }
    trace.actions.insert(trace.actions.end(), actions.begin(), actions.end());
    view = env.step(actions);
    ++trace.steps;
    check_view(spec, view, trace.steps);
    trace.rewards.insert(trace.rewards.end(), view.rewards.begin(), view.rewards.end());
    require(!view.truncated || trace.steps == spec.horizon || view.terminated,
            fmt::format("truncated at step {} before the horizon {}", trace.steps, spec.horizon));
    if (view.terminated || view.truncated) break;
    require(trace.steps < spec.horizon,
            fmt::format("not truncated at the horizon (step {} of {})", trace.steps, spec.horizon));
  }
  trace.terminated = view.terminated;
  trace.truncated = view.truncated;
  trace.observations.insert(trace.observations.end(), view.observations.begin(), view.observations.end());
  return trace;
}

}  // namespace

std::vector<EnvCheck> check_environment(const std::function<std::unique_ptr<MultiAgentEnv>()>& make, int episodes,
                                        std::uint64_t seed) {
  std::vector<EnvCheck> checks;
  auto run = [&](const std::string& name, auto&& body) {
    EnvCheck check{name, EnvCheck::Outcome::Pass, ""};
    try {
      check.detail = body();
      if (check.detail.rfind("skipped", 0) == 0) check.outcome = EnvCheck::Outcome::Skip;
    } catch (const Problem& problem) {
      check.outcome = EnvCheck::Outcome::Fail;
      check.detail = problem.text;
    } catch (const std::exception& error) {
      check.outcome = EnvCheck::Outcome::Fail;
      check.detail = std::string("threw: ") + error.what();
    }
    checks.push_back(check);
  };
  std::unique_ptr<MultiAgentEnv> env;
  run("construct", [&] {
    env = make();
    const EnvSpec& spec = env->spec();
    require(spec.num_agents >= 1 && spec.obs_dim >= 1 && spec.num_actions >= 1 && spec.horizon >= 1,
            "spec needs at least one agent, observation entry, action and step");
    require(spec.state_dim >= 0, "negative state_dim");
    return fmt::format("{} agents, obs {}, actions {}, state {}, horizon {}", spec.num_agents, spec.obs_dim,
                       spec.num_actions, spec.state_dim, spec.horizon);
  });
  if (!env) return checks;
  const EnvSpec& spec = env->spec();
  std::vector<Trace> traces;
  run("shapes and legal actions", [&] {
    int terminated = 0, truncated = 0;
    for (int e = 0; e < episodes; ++e) {
      traces.push_back(play(*env, derive_seed(seed, e), derive_seed(seed, 1000 + e)));
      terminated += traces.back().terminated;
      truncated += traces.back().truncated;
    }
    return fmt::format("{} random episodes: {} terminated, {} truncated; every agent always had a legal action",
                       episodes, terminated, truncated);
  });
  run("truncation at the horizon", [&] {
    for (const auto& trace : traces)
      if (!trace.terminated)
        require(trace.truncated && trace.steps == spec.horizon,
                fmt::format("an episode ended after {} steps without termination (horizon {})", trace.steps, spec.horizon));
    return fmt::format("every episode that did not terminate was truncated at step {}", spec.horizon);
  });
  run("determinism under the same seed", [&] {
    auto other = make();
    for (int e = 0; e < episodes; ++e)
      require(play(*other, derive_seed(seed, e), derive_seed(seed, 1000 + e)) == traces.at(e),
              fmt::format("episode {} differs between two environments with the same seeds", e));
    // Reset must fully determine the episode, whatever ran before.
    require(play(*env, derive_seed(seed, 0), derive_seed(seed, 1000)) == traces.at(0),
            "replaying episode 0 after other episodes gives a different episode (state leaks across reset)");
    return std::string("same seeds give identical episodes, and reset(seed) does not depend on earlier episodes");
  });
  run("different seeds differ", [&]() -> std::string {
    if (!spec.seed_dependent) return "skipped: the scenario declares itself deterministic (seed_dependent = false)";
    for (int e = 1; e < std::max(episodes, 2); ++e) {
      // Same actions, different environment seeds: the episodes must not all coincide.
      if (!(play(*env, derive_seed(seed, e), derive_seed(seed, 1000)) == play(*env, derive_seed(seed, 0), derive_seed(seed, 1000))))
        return "different environment seeds give different episodes";
    }
    throw Problem{"every seed gave the same episode, but the spec says seed_dependent"};
  });
  run("illegal actions are rejected", [&] {
    env->reset(seed);
    std::vector<int> actions(spec.num_agents, 0);
    const StepView view = env->reset(seed);
    for (int agent = 0; agent < spec.num_agents; ++agent)
      for (int a = 0; a < spec.num_actions; ++a)
        if (view.action_masks[static_cast<std::size_t>(agent) * spec.num_actions + a]) {
          actions[agent] = a;
          break;
        }
    std::string detail;
    auto expect_rejected = [&](std::vector<int> attempt, const std::string& what) {
      env->reset(seed);
      try {
        env->step(attempt);
      } catch (const IllegalActionError& error) {
        detail += (detail.empty() ? "" : "; ") + what + " rejected (\"" + error.what() + "\")";
        return;
      } catch (const std::exception& error) {
        throw Problem{what + " threw something other than IllegalActionError: " + error.what()};
      }
      throw Problem{what + " was accepted"};
    };
    auto out_of_range = actions;
    out_of_range[0] = spec.num_actions;
    expect_rejected(out_of_range, "an out-of-range action");
    auto negative = actions;
    negative[spec.num_agents - 1] = -1;
    expect_rejected(negative, "a negative action");
    bool masked_found = false;
    for (int agent = 0; agent < spec.num_agents && !masked_found; ++agent)
      for (int a = 0; a < spec.num_actions && !masked_found; ++a)
        if (!view.action_masks[static_cast<std::size_t>(agent) * spec.num_actions + a]) {
          auto masked = actions;
          masked[agent] = a;
          expect_rejected(masked, fmt::format("masked action {} of agent {}", a, agent));
          masked_found = true;
        }
    if (!masked_found) detail += "; no action is masked at reset, so only out-of-range actions were tried";
    return detail;
  });
  run("entity declaration", [&]() -> std::string {
    if (!spec.entities) return "skipped: the scenario declares no entities (EnvSpec::entities)";
    const EntitySet& set = *spec.entities;
    const std::vector<std::string> problems = entity_set_problems(spec);
    require(problems.empty(), problems.empty() ? std::string() : problems.front());
    // A slot without an entity (padding) must never offer its action: a network's value for it
    // is not about anything. Checked at every step of the random episodes.
    int empty_slots_seen = 0;
    if (set.addresses_actions()) {
      for (std::size_t e = 0; e < traces.size(); ++e) {
        const Trace& trace = traces[e];
        for (int step = 0; step < trace.steps; ++step)
          for (int agent = 0; agent < spec.num_agents; ++agent) {
            const std::size_t row = static_cast<std::size_t>(step) * spec.num_agents + agent;
            const std::span<const float> observation(trace.observations.data() + row * spec.obs_dim,
                                                     static_cast<std::size_t>(spec.obs_dim));
            const std::uint8_t* mask = trace.masks.data() + row * spec.num_actions;
            for (int slot = 0; slot < set.max_count; ++slot) {
              if (entity_present(set, observation, slot)) continue;
              ++empty_slots_seen;
              if (set.presence_feature >= 0 && mask[set.first_action + slot])
                throw Problem{fmt::format("episode {}, step {}: agent {} may take action {} ({} slot {}), but the slot holds no "
                                  "entity (its presence feature '{}' is 0)",
                                  e, step, agent, set.first_action + slot, set.name, slot,
                                  set.features[static_cast<std::size_t>(set.presence_feature)].name)};
            }
          }
      }
    }
    return fmt::format("{} x {} features ({} own), actions {}; {} empty slots seen{}", set.max_count, set.feature_count(),
                       own_feature_indices(spec).size(),
                       set.addresses_actions() ? fmt::format("{}..{} address them", set.first_action,
                                                             set.first_action + set.max_count - 1)
                                               : std::string("address none"),
                       empty_slots_seen,
                       set.presence_feature < 0 ? " (no presence feature: empty means all features 0, masks not checked)"
                                                : ", none with a legal action");
  });
  run("episode metrics", [&] {
    play(*env, seed, seed);
    const EpisodeMetrics metrics = env->metrics();
    std::string names;
    for (const auto& [key, value] : metrics.scalars) {
      require(!std::isinf(value), "metric " + key + " is infinite");
      names += (names.empty() ? "" : ", ") + key;
    }
    return "scalars: " + (names.empty() ? std::string("none") : names);
  });
  return checks;
}

namespace cli {
namespace {

const CommandRegistrar check_env_command({"check-env", "check a scenario against the environment contract",
  [](CLI::App& command) -> std::function<int()> {
    struct Options {
      std::string scenario;
      std::string config;
      std::vector<std::string> sets;
      int episodes = 5;
      std::uint64_t seed = 1;
    };
    auto o = std::make_shared<Options>();
    command.add_option("scenario", o->scenario, "registered scenario name")->required();
    command.add_option("--config", o->config, "take the [scenario] table of this run config (e.g. a preset)");
    command.add_option("--set", o->sets, "scenario parameter override: --set users.count=20 (repeatable)");
    command.add_option("--episodes", o->episodes, "random episodes per check")->check(CLI::Range(1, 100000));
    command.add_option("--seed", o->seed, "seed of the checks");
    return [o] {
      const ScenarioInfo& info = registries().scenarios.get(o->scenario);
      config::Table table = o->config.empty() ? config::Table{} : scenario_table_from_config(o->config, o->scenario);
      config::apply_overrides(table, scenario_overrides(o->sets));
      const config::Params params = validate_scenario_table(info, table);
      const auto checks = check_environment([&] { return info.make(params, o->seed); }, o->episodes, o->seed);
      int failed = 0;
      for (const auto& check : checks) {
        const char* label = check.outcome == EnvCheck::Outcome::Pass ? "PASS"
                            : check.outcome == EnvCheck::Outcome::Skip ? "SKIP" : "FAIL";
        failed += check.outcome == EnvCheck::Outcome::Fail;
        std::printf("%s  %-34s %s\n", label, check.name.c_str(), check.detail.c_str());
      }
      std::printf("%s: %s\n", o->scenario.c_str(), failed ? fmt::format("{} check(s) failed", failed).c_str() : "all checks passed");
      return failed ? 1 : 0;
    };
  }});

}  // namespace
}  // namespace cli
}  // namespace marl
