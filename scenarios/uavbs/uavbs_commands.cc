// `marl probe uavbs` (the channel and energy models on JSON Lines) and `marl rollout` (a scripted
// uavbs episode, written as the JSON Lines trace of shared/docs/uavbs-scenario.md section 10).

#include <cmath>
#include <cstdio>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "framework/cli/commands.h"
#include "framework/config/loader.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "scenarios/uavbs/uavbs_env.h"

namespace marl::uavbs {
namespace {

using json = nlohmann::ordered_json;  // keys in the order of the spec's trace format

struct LineError {
  std::string text;
};

Vec3 read_point(const json& object, const char* key) {
  if (!object.contains(key)) throw LineError{fmt::format("missing \"{}\"", key)};
  const json& value = object.at(key);
  if (!value.is_array() || value.size() != 3)
    throw LineError{fmt::format("\"{}\" must be an array [x, y, z] of 3 numbers", key)};
  Vec3 p;
  for (int i = 0; i < 3; ++i) {
    if (!value[i].is_number()) throw LineError{fmt::format("\"{}\"[{}] is not a number", key, i)};
    p[i] = value[i].get<double>();
    if (!std::isfinite(p[i])) throw LineError{fmt::format("\"{}\"[{}] is not finite", key, i)};
  }
  return p;
}

json point_json(const Vec3& p) { return json::array({p.x(), p.y(), p.z()}); }

json number_or_null(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

void check_pair(const Building& building, const Vec3& user, const Vec3& uav) {
  if (!strictly_inside(building, user))
    throw LineError{fmt::format("user [{}, {}, {}] is not strictly inside the building [0, {}] x [0, {}] x [0, {}]",
                                user.x(), user.y(), user.z(), building.size_m.x(), building.size_m.y(),
                                building.size_m.z())};
  const bool outside = uav.x() < 0 || uav.y() < 0 || uav.z() < 0 || uav.x() > building.size_m.x() ||
                       uav.y() > building.size_m.y() || uav.z() > building.size_m.z();
  if (!outside)
    throw LineError{fmt::format("uav [{}, {}, {}] is not outside the building", uav.x(), uav.y(), uav.z())};
}

struct Prober {
  UavbsConfig config;
  std::unique_ptr<PathLossModel> model;

  json answer(const json& input) const {
    if (!input.is_object()) throw LineError{"expected a JSON object"};
    const Building& building = config.building;
    const ChannelParams& channel = config.channel;
    if (input.contains("links")) {
      const json& links = input.at("links");
      if (!links.is_array() || links.empty()) throw LineError{"\"links\" must be a non-empty array"};
      // Identical positions are the same UAV (or user): eq. 17 excludes the same UAV's links.
      std::vector<Vec3> uavs, users;
      std::vector<Link> link_list;
      auto index_of = [](std::vector<Vec3>& list, const Vec3& p) {
        for (std::size_t i = 0; i < list.size(); ++i)
          if (list[i] == p) return static_cast<int>(i);
        list.push_back(p);
        return static_cast<int>(list.size() - 1);
      };
      for (std::size_t i = 0; i < links.size(); ++i) {
        if (!links[i].is_object()) throw LineError{fmt::format("links[{}] must be an object {{\"uav\", \"user\"}}", i)};
        try {
          const Vec3 uav = read_point(links[i], "uav");
          const Vec3 user = read_point(links[i], "user");
          check_pair(building, user, uav);
          link_list.push_back({index_of(uavs, uav), index_of(users, user)});
        } catch (const LineError& error) {
          throw LineError{fmt::format("links[{}]: {}", i, error.text)};
        }
      }
      std::vector<double> received(uavs.size() * users.size());
      for (std::size_t m = 0; m < uavs.size(); ++m)
        for (std::size_t n = 0; n < users.size(); ++n)
          received[m * users.size() + n] =
              dbm_to_mw(channel.user_tx_dbm - model->path_loss_db(users[n], uavs[m]));
      std::vector<double> sinr(link_list.size());
      link_sinr_db(ReceivedPowerView(received, uavs.size(), users.size()), link_list,
                   dbm_to_mw(channel.noise_dbm), sinr);
      json out{{"sinr_db", json::array()}, {"mcs", json::array()}, {"rate_mbps", json::array()}};
      for (double s : sinr) {
        const McsEntry* mcs = mcs_for_sinr(s);
        out["sinr_db"].push_back(number_or_null(s));
        out["mcs"].push_back(mcs ? json(mcs->index) : json(nullptr));
        out["rate_mbps"].push_back(data_rate_bps(mcs, channel.bandwidth_mhz * 1e6) * 1e-6);
      }
      return out;
    }
    if (input.contains("user") || input.contains("uav")) {
      const Vec3 user = read_point(input, "user");
      const Vec3 uav = read_point(input, "uav");
      check_pair(building, user, uav);
      const PathLossComponents c = model->components(user, uav);
      return json{{"pl_db", c.pl_db},         {"pl_b_db", c.pl_b_db},     {"pl_wall_db", c.pl_wall_db},
                  {"pl_in_db", c.pl_in_db},   {"pl_floor_db", c.pl_floor_db},
                  {"pl_interior_walls_db", c.pl_interior_walls_db}, {"interior_walls", c.interior_walls_crossed},
                  {"n_floor", c.n_floor},     {"theta_rad", c.theta_rad}, {"d_out_m", c.d_out_m},
                  {"d_in_m", c.d_in_m},       {"p_int", point_json(c.p_int_m)},
                  {"snr_db", channel.user_tx_dbm - c.pl_db - channel.noise_dbm}};
    }
    if (input.contains("speed_mps")) {
      const json& v = input.at("speed_mps");
      if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < 0)
        throw LineError{"\"speed_mps\" must be a non-negative number"};
      return json{{"hover_w", hover_power_w(config.rotorcraft)},
                  {"propulsion_w", propulsion_power_w(config.rotorcraft, v.get<double>())}};
    }
    throw LineError{"expected one of {\"user\", \"uav\"}, {\"links\"} or {\"speed_mps\"}"};
  }
};

int run_probe(const std::string& scenario, const std::vector<std::string>& sets) {
  if (scenario != "uavbs") throw Error(fmt::format("probe: unknown scenario '{}' (probe supports: uavbs)", scenario));
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  config::Table table;
  config::apply_overrides(table, cli::scenario_overrides(sets));
  const config::Params params = validate_scenario_table(info, table);
  Prober prober{UavbsConfig::from_params(params), nullptr};
  prober.model = make_path_loss_model(prober.config.building, prober.config.channel);
  std::string line;
  int number = 0, errors = 0;
  while (std::getline(std::cin, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    json out;
    try {
      out = prober.answer(json::parse(line));
    } catch (const json::parse_error& error) {
      out = json{{"error", fmt::format("line {}: malformed JSON: {}", number, error.what())}, {"line", number}};
    } catch (const LineError& error) {
      out = json{{"error", fmt::format("line {}: {}", number, error.text)}, {"line", number}};
    } catch (const std::exception& error) {
      out = json{{"error", fmt::format("line {}: {}", number, error.what())}, {"line", number}};
    }
    errors += out.contains("error");
    std::cout << out.dump() << '\n';
  }
  std::cout.flush();
  return errors ? 1 : 0;
}

json masks_json(const UavbsEnv& env) {
  json masks = json::array();
  const int A = env.spec().num_actions, shown = kMoveActionCount + env.user_count();
  for (int m = 0; m < env.uav_count(); ++m) {
    json row = json::array();
    for (int a = 0; a < shown; ++a) row.push_back(static_cast<int>(env.action_masks()[m * A + a]));
    masks.push_back(row);
  }
  return masks;
}

json positions_json(const UavbsEnv& env) {
  json out = json::array();
  for (const Vec3& p : env.uav_positions_m()) out.push_back(point_json(p));
  return out;
}

json slot_json(const UavbsEnv& env, int slot) {
  json requests = json::array();
  for (const Request& r : env.last_requests())
    requests.push_back({{"uav", r.uav}, {"user", r.user}, {"sinr_db", number_or_null(r.sinr_db)}, {"success", r.success}});
  json terms{{"individual", json::array()}, {"common", json::array()}, {"zeta1", json::array()},
             {"zeta2", json::array()}, {"energy", json::array()}};
  for (const RewardTerms& t : env.last_reward_terms()) {
    terms["individual"].push_back(t.individual);
    terms["common"].push_back(t.common);
    terms["zeta1"].push_back(t.zeta1);
    terms["zeta2"].push_back(t.zeta2);
    terms["energy"].push_back(t.energy);
  }
  json rewards = json::array();
  for (float r : env.last_rewards()) rewards.push_back(static_cast<double>(r));
  return json{{"t", slot},
              {"actions", std::vector<int>(env.last_actions().begin(), env.last_actions().end())},
              {"requests", requests},
              {"served", std::vector<int>(env.last_served().begin(), env.last_served().end())},
              {"positions", positions_json(env)},
              {"energy_j", std::vector<double>(env.energy_j().begin(), env.energy_j().end())},
              {"rewards", rewards},
              {"reward_terms", terms},
              {"masks", masks_json(env)},
              {"terminated", env.terminated()},
              {"truncated", env.truncated()}};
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
  trace << json{{"reset", true}, {"positions", positions_json(*env)},
                {"energy_j", std::vector<double>(env->energy_j().begin(), env->energy_j().end())},
                {"masks", masks_json(*env)}}.dump()
        << '\n';
  const int M = env->uav_count(), A = env->spec().num_actions;
  std::string line;
  int number = 0, slot = 0;
  std::vector<int> actions(M);
  while (std::getline(actions_in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = fmt::format("{}:{}: slot {}", o.actions, number, slot);
    if (env->terminated() || env->truncated())
      throw Error(fmt::format("{}: the episode already ended ({}) after slot {}", where,
                              env->terminated() ? "all users served" : "horizon", slot - 1));
    json parsed;
    try {
      parsed = json::parse(line);
    } catch (const json::parse_error& error) {
      throw Error(fmt::format("{}: malformed JSON: {}", where, error.what()));
    }
    if (!parsed.is_array() || static_cast<int>(parsed.size()) != M)
      throw Error(fmt::format("{}: expected a JSON array of {} action indices (one per agent)", where, M));
    for (int m = 0; m < M; ++m) {
      if (!parsed[m].is_number_integer())
        throw Error(fmt::format("{}, agent {}: the action must be an integer", where, m));
      const int a = parsed[m].get<int>();
      if (a < 0 || a >= A) throw Error(fmt::format("{}, agent {}: action {} is outside [0, {})", where, m, a, A));
      if (!env->action_masks()[m * A + a]) {
        std::string legal;
        for (int b = 0; b < A; ++b)
          if (env->action_masks()[m * A + b]) legal += (legal.empty() ? "" : ",") + std::to_string(b);
        throw Error(fmt::format("{}, agent {}: action {} is masked (legal: {})", where, m, a, legal));
      }
      actions[m] = a;
    }
    env->step(actions);
    trace << slot_json(*env, slot).dump() << '\n';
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
