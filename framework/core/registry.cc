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

Registries& registries() {
  static Registries instance;
  return instance;
}

}  // namespace marl
