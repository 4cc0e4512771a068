#include "framework/core/registry.h"

#include "framework/core/error.h"

namespace marl {

template <typename Info>
void Registry<Info>::add(Info info) {
  if (info.name.empty()) throw Error("cannot register a " + kind_ + " without a name");
  if (!info.make) throw Error("cannot register " + kind_ + " '" + info.name + "' without a factory");
  if (auto found = entries_.find(info.name); found != entries_.end())
    throw Error(kind_ + " '" + info.name + "' from " + info.origin + " is already registered (from " +
                found->second.origin + ")");
  entries_.emplace(info.name, std::move(info));
}

template <typename Info>
const Info& Registry<Info>::get(const std::string& name) const {
  auto found = entries_.find(name);
  if (found != entries_.end()) return found->second;
  std::string message = "unknown " + kind_ + " '" + name + "'";
  if (auto suggestion = config::closest_match(name, names())) message += " (did you mean '" + *suggestion + "'?)";
  std::string list;
  for (const auto& known : names()) list += (list.empty() ? "" : ", ") + known;
  message += "; registered: " + (list.empty() ? std::string("none") : list) +
             " (a plugin's components need --plugin PATH)";
  throw Error(message);
}

template <typename Info>
std::vector<std::string> Registry<Info>::names() const {
  std::vector<std::string> result;
  for (const auto& [name, info] : entries_) result.push_back(name);
  return result;
}

template class Registry<ScenarioInfo>;
template class Registry<AlgorithmInfo>;
template class Registry<AdapterInfo>;

std::string adapter_name(const std::string& algorithm, const std::string& scenario) {
  return algorithm + "@" + scenario;
}

void Registries::add_adapter(AdapterInfo info) {
  if (info.algorithm.empty() || info.scenario.empty())
    throw Error("cannot register an adapter without both its algorithm and its scenario (got '" + info.algorithm +
                "' and '" + info.scenario + "')");
  info.name = adapter_name(info.algorithm, info.scenario);
  adapters.add(std::move(info));
}

const AdapterInfo* Registries::find_adapter(const std::string& algorithm, const std::string& scenario) const {
  const auto found = adapters.entries().find(adapter_name(algorithm, scenario));
  return found == adapters.entries().end() ? nullptr : &found->second;
}

std::string unsupported_scenario_message(const std::string& algorithm, const std::string& scenario,
                                         const std::string& view, const Registries& from) {
  std::string adapted;
  for (const auto& [name, info] : from.adapters.entries())
    if (info.algorithm == algorithm) adapted += (adapted.empty() ? "" : ", ") + info.scenario;
  return algorithm + ": scenario '" + scenario + "' offers no " + view + " and no " + algorithm +
         " adapter is registered for it (scenarios with an adapter: " + (adapted.empty() ? "none" : adapted) + ")";
}

std::unique_ptr<Learner> make_learner(const AlgorithmInfo& algorithm, const EnvSpec& spec, const config::Params& params,
                                      const LearnerContext& context, const Registries& from) {
  if (const AdapterInfo* adapter = from.find_adapter(algorithm.name, spec.name)) return adapter->make(spec, params, context);
  return algorithm.make(spec, params, context);
}

Registries& registries() {
  static Registries instance;
  return instance;
}

}  // namespace marl
