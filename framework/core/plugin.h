#pragma once
// Plugins: a shared library that registers scenarios, algorithms or adapters at run time.
//
//   // my_plugin.cc, linked against libmarl.so
//   #include "framework/core/plugin.h"
//   MARL_PLUGIN(registries) { registries.scenarios.add(make_my_scenario_info()); }
//
//   marl --plugin build/plugins/libmy_plugin.so list

#include <string>

#include "framework/core/registry.h"

namespace marl {

// Bumped whenever the interfaces a plugin sees change incompatibly (2: MultiAgentEnv gained
// the virtual trace_record_json(), which changes its vtable; 3: Registries gained the adapters,
// ScenarioInfo its report, EnvSpec its evaluation_protocol; 4: Learner gained the virtual
// export_acting_network(), and the scenarios moved to libmarl_core.so).
inline constexpr int kPluginApiVersion = 4;

// Loads a plugin (kept loaded for the rest of the process) and runs its entry point; components
// it registers carry the path as their origin. Errors name the path and what went wrong.
void load_plugin(const std::string& path, Registries& target = registries());

}  // namespace marl

#define MARL_PLUGIN(registries_name)                                                      \
  extern "C" __attribute__((visibility("default"))) int marl_plugin_api_version() {       \
    return ::marl::kPluginApiVersion;                                                      \
  }                                                                                        \
  static void marl_plugin_register_impl(::marl::Registries& registries_name);             \
  extern "C" __attribute__((visibility("default"))) void marl_register_plugin(            \
      ::marl::Registries& registries) {                                                    \
    marl_plugin_register_impl(registries);                                                 \
  }                                                                                        \
  static void marl_plugin_register_impl(::marl::Registries& registries_name)
