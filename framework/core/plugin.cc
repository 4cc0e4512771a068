#include "framework/core/plugin.h"

#include <boost/dll/shared_library.hpp>
#include <filesystem>
#include <memory>
#include <vector>

#include "framework/core/error.h"

namespace marl {
namespace {

// Libraries are never unloaded: the registries hold factories whose code lives in them, and the
// registries are destroyed at exit after any static owner of the libraries would be.
std::vector<std::unique_ptr<boost::dll::shared_library>>& loaded_plugins() {
  static auto* libraries = new std::vector<std::unique_ptr<boost::dll::shared_library>>;
  return *libraries;
}

}  // namespace

void load_plugin(const std::string& path, Registries& target) {
  if (!std::filesystem::exists(path)) throw Error("--plugin " + path + ": file not found");
  auto library = std::make_unique<boost::dll::shared_library>();
  boost::system::error_code error;
  library->load(boost::dll::fs::path(path), boost::dll::load_mode::rtld_now | boost::dll::load_mode::rtld_global, error);
  if (error) throw Error("--plugin " + path + ": cannot load the shared library: " + error.message());
  if (!library->has("marl_plugin_api_version") || !library->has("marl_register_plugin"))
    throw Error("--plugin " + path +
                ": not a marl plugin (it exports no marl_register_plugin entry point; use MARL_PLUGIN)");
  const int version = library->get<int()>("marl_plugin_api_version")();
  if (version != kPluginApiVersion)
    throw Error("--plugin " + path + ": built for plugin API version " + std::to_string(version) +
                ", this marl has version " + std::to_string(kPluginApiVersion) + "; rebuild the plugin");
  // Register into a scratch copy first so that a failing plugin leaves the registries intact,
  // and mark everything it adds with its path.
  Registries scratch;
  try {
    library->get<void(Registries&)>("marl_register_plugin")(scratch);
  } catch (const std::exception& e) {
    throw Error("--plugin " + path + ": registration failed: " + e.what());
  }
  for (const auto& [name, info] : scratch.scenarios.entries())
    if (target.scenarios.contains(name))
      throw Error("--plugin " + path + ": scenario '" + name + "' is already registered (from " +
                  target.scenarios.get(name).origin + ")");
  for (const auto& [name, info] : scratch.algorithms.entries())
    if (target.algorithms.contains(name))
      throw Error("--plugin " + path + ": algorithm '" + name + "' is already registered (from " +
                  target.algorithms.get(name).origin + ")");
  for (auto [name, info] : scratch.scenarios.entries()) {
    info.origin = path;
    target.scenarios.add(std::move(info));
  }
  for (auto [name, info] : scratch.algorithms.entries()) {
    info.origin = path;
    target.algorithms.add(std::move(info));
  }
  loaded_plugins().push_back(std::move(library));
}

}  // namespace marl
