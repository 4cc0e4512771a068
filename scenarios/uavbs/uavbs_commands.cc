// `marl probe uavbs` (the channel and energy models on JSON Lines) and `marl rollout` (a scripted
// uavbs episode, written as the JSON Lines trace of scenarios/uavbs/MODEL.md section 10).

#include <cmath>
#include <cstdio>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "framework/cli/commands.h"
#include "framework/config/loader.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "scenarios/uavbs/trace.h"
#include "scenarios/uavbs/uavbs_env.h"
#include "scenarios/uavbs/uavbs_inputs.h"

namespace marl::uavbs {
namespace {

int run_probe(const std::string& scenario, const std::vector<std::string>& sets) {
  if (scenario != "uavbs") throw Error(fmt::format("probe: unknown scenario '{}' (probe supports: uavbs)", scenario));
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  config::Table table;
  config::apply_overrides(table, cli::scenario_overrides(sets));
  const config::Params params = validate_scenario_table(info, table);
  const Prober prober(UavbsConfig::from_params(params));
  std::string line;
  int number = 0, errors = 0;
  while (std::getline(std::cin, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const Prober::Answer answer = prober.answer_line(line, number);
    errors += answer.error;
    std::cout << answer.json << '\n';
  }
  std::cout.flush();
  return errors ? 1 : 0;
}

struct RolloutOptions {
  std::string config, actions, trace;
  std::vector<std::string> sets;
  std::int64_t seed = -1;
};

int run_rollout(const RolloutOptions& o) {
  const Experiment experiment = load_experiment(o.config, o.sets);
  if (experiment.scenario->name != "uavbs")
    throw Error(fmt::format("{}: rollout needs [scenario] name = \"uavbs\", got \"{}\"", o.config, experiment.scenario->name));
  auto base = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  auto* env = dynamic_cast<UavbsEnv*>(base.get());
  if (!env) throw Error("rollout: the uavbs scenario did not build a UavbsEnv");
  std::ifstream actions_in(o.actions);
  if (!actions_in) throw Error(fmt::format("{}: cannot open the actions file", o.actions));
  std::ofstream trace_file;
  if (!o.trace.empty()) {
    trace_file.open(o.trace);
    if (!trace_file) throw Error(fmt::format("{}: cannot write the trace", o.trace));
  }
  std::ostream& trace = o.trace.empty() ? std::cout : trace_file;
  const std::uint64_t seed = o.seed >= 0 ? static_cast<std::uint64_t>(o.seed) : derive_seed(experiment.seed, 0);
  env->reset(seed);
  trace << reset_record(*env).dump() << '\n';
  std::string line;
  int number = 0, slot = 0;
  std::vector<int> actions;
  while (std::getline(actions_in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = fmt::format("{}:{}: slot {}", o.actions, number, slot);
    if (env->terminated() || env->truncated())
      throw Error(fmt::format("{}: the episode already ended ({}) after slot {}", where,
                              env->terminated() ? "all users served" : "horizon", slot - 1));
    actions = read_rollout_actions(line, where, *env);
    env->step(actions);
    trace << slot_record(*env).dump() << '\n';
    ++slot;
  }
  trace.flush();
  const EpisodeMetrics metrics = env->metrics();
  std::FILE* summary = o.trace.empty() ? stderr : stdout;
  std::fprintf(summary, "rollout: %d slot(s), %d/%d users served, terminated %s, truncated %s, trace %s\n", slot,
               static_cast<int>(metrics.scalars.at("served")), env->user_count(), env->terminated() ? "yes" : "no",
               env->truncated() ? "yes" : "no", o.trace.empty() ? "on stdout" : o.trace.c_str());
  return 0;
}

const cli::CommandRegistrar probe_command(
    {"probe", "answer channel and energy queries of a scenario's models (JSON Lines on stdin)",
     [](CLI::App& command) -> std::function<int()> {
       struct Options {
         std::string scenario;
         std::vector<std::string> sets;
       };
       auto o = std::make_shared<Options>();
       command.add_option("scenario", o->scenario, "the scenario (uavbs)")->required();
       command.add_option("--set", o->sets, "scenario parameter override: --set channel.g1=10 (repeatable)");
       command.footer(
           "Input lines: {\"user\":[x,y,z],\"uav\":[x,y,z]} (path loss terms and SNR), "
           "{\"links\":[{\"uav\":[..],\"user\":[..]},...]} (SINR, MCS and rate of each link), "
           "{\"speed_mps\":v} (hover and propulsion power).");
       return [o] { return run_probe(o->scenario, o->sets); };
     }});

const cli::CommandRegistrar rollout_command(
    {"rollout", "play a scripted uavbs episode from a file of joint actions and write its trace",
     [](CLI::App& command) -> std::function<int()> {
       auto o = std::make_shared<RolloutOptions>();
       command.add_option("config", o->config, "run config with [scenario] name = \"uavbs\"")->required();
       command.add_option("--actions", o->actions, "file with one JSON array of per-agent actions per line")->required();
       command.add_option("--trace", o->trace, "JSON Lines trace (default: stdout)");
       command.add_option("--set", o->sets, "config override: --set scenario.users.count=20 (repeatable)");
       command.add_option("--seed", o->seed, "episode seed of reset() (default: derived from [run] seed)");
       return [o] { return run_rollout(*o); };
     }});

}  // namespace
}  // namespace marl::uavbs
