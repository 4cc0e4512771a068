#pragma once
// Plugins: a shared library that registers scenarios, algorithms or adapters at run time.
//
//   // my_plugin.cc, linked against libmarl.so
//   #include "framework/core/plugin.h"
//   MARL_PLUGIN(registries) { registries.scenarios.add(make_my_scenario_info()); }
//
//   marl --plugin build/plugins/libmy_plugin.so list
//
// A plugin is known by its file's contents (zlib's CRC-32 and its size): loading the same file, or a copy of it at
// another path, into the same registries a second time changes nothing. Run folders record the
// plugins a run was trained with (framework/train/run_folder.h, <run>/plugins.json).

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "framework/core/registry.h"

namespace marl {

// Bumped whenever the interfaces a plugin sees change incompatibly (2: MultiAgentEnv gained
// the virtual trace_record_json(), which changes its vtable; 3: Registries gained the adapters,
// ScenarioInfo its report, EnvSpec its evaluation_protocol; 4: Learner gained the virtual
// export_acting_network(), and the scenarios moved to libmarl_core.so; 5: config::ParamSpec, which
// every ScenarioInfo's and AlgorithmInfo's schema holds, gained retired_for; 6: ReportSpec, every
// ScenarioInfo's report, gained the normalised scores and settings of `marl report --aggregate`).
inline constexpr int kPluginApiVersion = 6;

// A plugin file's identity: its contents' CRC-32 (zlib's, 8 lowercase hex digits) and size: a
// check that the file is the one recorded, not a defence against a forged one.
struct PluginFileDigest {
  std::string crc32;
  std::uintmax_t bytes = 0;
};
// Throws marl::Error naming the file when it cannot be read.
PluginFileDigest plugin_file_digest(const std::filesystem::path& path);
// zlib's CRC-32 of bytes, as 8 lowercase hex digits.
std::string crc32_hex(const void* data, std::size_t size);

// A plugin loaded into the process-wide registries(): what a run folder records.
struct LoadedPlugin {
  std::string path;        // absolute, as loaded
  PluginFileDigest digest;
  int api_version = 0;
  // What it registered, by name (adapters as "<algorithm>@<scenario>").
  std::vector<std::string> scenarios, algorithms, adapters;
};

// Loads a plugin (kept loaded for the rest of the process) and runs its entry point; components
// it registers carry its absolute path as their origin. Errors name the path and what went wrong.
// A plugin whose contents are already loaded into `target` is not registered again: the call
// returns that earlier load's record.
LoadedPlugin load_plugin(const std::string& path, Registries& target = registries());

// The plugins loaded into registries(), in the order they were loaded.
std::vector<LoadedPlugin> loaded_plugins();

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
