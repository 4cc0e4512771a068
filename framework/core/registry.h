#pragma once
// The registry: scenarios and algorithms by name, each with its parameter declarations and a
// factory, and the adapters that fit an algorithm to one scenario. Built-in components register
// themselves with MARL_REGISTER_SCENARIO / MARL_REGISTER_ALGORITHM / MARL_REGISTER_ADAPTER;
// plugins register through their entry point (see plugin.h).

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "framework/config/params.h"
#include "framework/core/env.h"
#include "framework/core/learner.h"
#include "framework/core/report_spec.h"

namespace marl {

struct ScenarioInfo {
  std::string name;
  std::string description;
  config::Schema params;  // keys relative to [scenario]
  // Builds the environment. `seed` is the run seed: scenarios whose layout is fixed per run
  // draw it from this seed; each episode's randomness comes from reset(seed).
  std::function<std::unique_ptr<MultiAgentEnv>(const config::Params& params, std::uint64_t seed)> make;
  // The tables `marl report` renders for sweeps of this scenario (default: the final return).
  ReportSpec report;
  std::string origin = "built-in";  // or the plugin's path
};

struct AlgorithmInfo {
  std::string name;
  std::string description;
  config::Schema params;  // keys relative to [algo]
  std::function<std::unique_ptr<Learner>(const EnvSpec& spec, const config::Params& params,
                                         const LearnerContext& context)>
      make;
  std::string origin = "built-in";
};

// One algorithm fitted to one scenario, registered beside the scenario (for example
// scenarios/uavbs/baselines/) when the algorithm's generic form does not fit it: the generic
// cbba bids on the tasks of a TaskUtilityView, the paper's CBBA baseline on uavbs bids on users
// with the scenario's channel model. An adapter takes the algorithm's parameters ([algo],
// validated by the algorithm's schema); make_learner prefers it to the algorithm's own factory.
struct AdapterInfo {
  std::string algorithm;
  std::string scenario;
  std::string description;
  std::function<std::unique_ptr<Learner>(const EnvSpec& spec, const config::Params& params,
                                         const LearnerContext& context)>
      make;
  std::string origin = "built-in";
  std::string name;  // its registry key, adapter_name(algorithm, scenario); Registries::add_adapter sets it
};

// "cbba@uavbs": the registry key of an adapter.
std::string adapter_name(const std::string& algorithm, const std::string& scenario);

// Name -> entry, for one kind of component.
template <typename Info>
class Registry {
 public:
  explicit Registry(std::string kind) : kind_(std::move(kind)) {}

  void add(Info info);
  bool contains(const std::string& name) const { return entries_.count(name) > 0; }
  // Throws marl::Error listing the registered names (with a "did you mean") when absent.
  const Info& get(const std::string& name) const;
  std::vector<std::string> names() const;
  const std::map<std::string, Info>& entries() const { return entries_; }
  const std::string& kind() const { return kind_; }

 private:
  std::string kind_;
  std::map<std::string, Info> entries_;
};

struct Registries {
  Registry<ScenarioInfo> scenarios{"scenario"};
  Registry<AlgorithmInfo> algorithms{"algorithm"};
  Registry<AdapterInfo> adapters{"adapter"};

  // Adds an adapter under adapter_name(info.algorithm, info.scenario).
  void add_adapter(AdapterInfo info);
  // The adapter of `algorithm` for `scenario`, or nullptr.
  const AdapterInfo* find_adapter(const std::string& algorithm, const std::string& scenario) const;
};

// The process-wide registries that built-in components and plugins register into.
Registries& registries();

// Builds the learner of `algorithm` for the environment `spec` describes: the adapter registered
// for that algorithm and scenario if there is one, else the algorithm's own factory.
std::unique_ptr<Learner> make_learner(const AlgorithmInfo& algorithm, const EnvSpec& spec, const config::Params& params,
                                      const LearnerContext& context, const Registries& from = registries());

// The error of a generic full-information baseline attached to a scenario that offers neither
// the capability view it plans with nor an adapter for it; names the adapters that exist.
std::string unsupported_scenario_message(const std::string& algorithm, const std::string& scenario,
                                         const std::string& view, const Registries& from = registries());

namespace detail {
struct Registrar {
  template <typename Function>
  explicit Registrar(Function&& function) { function(registries()); }
};
}  // namespace detail

}  // namespace marl

#define MARL_DETAIL_CONCAT2(a, b) a##b
#define MARL_DETAIL_CONCAT(a, b) MARL_DETAIL_CONCAT2(a, b)
// MARL_REGISTER_SCENARIO(make_info) where make_info() returns a ScenarioInfo.
#define MARL_REGISTER_SCENARIO(make_info)                                                   \
  static const ::marl::detail::Registrar MARL_DETAIL_CONCAT(marl_registrar_, __COUNTER__)( \
      [](::marl::Registries& r) { r.scenarios.add(make_info()); })
#define MARL_REGISTER_ALGORITHM(make_info)                                                  \
  static const ::marl::detail::Registrar MARL_DETAIL_CONCAT(marl_registrar_, __COUNTER__)( \
      [](::marl::Registries& r) { r.algorithms.add(make_info()); })
// MARL_REGISTER_ADAPTER(make_info) where make_info() returns an AdapterInfo.
#define MARL_REGISTER_ADAPTER(make_info)                                                    \
  static const ::marl::detail::Registrar MARL_DETAIL_CONCAT(marl_registrar_, __COUNTER__)( \
      [](::marl::Registries& r) { r.add_adapter(make_info()); })
