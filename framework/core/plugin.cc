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
  const auto check_new = [&](const auto& added, const auto& existing) {
    for (const auto& [name, info] : added.entries())
      if (existing.contains(name))
        throw Error("--plugin " + path + ": " + existing.kind() + " '" + name + "' is already registered (from " +
                    existing.get(name).origin + ")");
  };
  check_new(scratch.scenarios, target.scenarios);
  check_new(scratch.algorithms, target.algorithms);
  check_new(scratch.adapters, target.adapters);
  const auto move_in = [&](const auto& added, auto& existing) {
    for (auto [name, info] : added.entries()) {
      info.origin = path;
      existing.add(std::move(info));
    }
  };
  move_in(scratch.scenarios, target.scenarios);
  move_in(scratch.algorithms, target.algorithms);
  move_in(scratch.adapters, target.adapters);
  loaded_plugins().push_back(std::move(library));
}

}  // namespace marl
