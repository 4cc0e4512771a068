#include "framework/core/plugin.h"

#include <array>
#include <cerrno>
#include <boost/dll/shared_library.hpp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <vector>

#include <zlib.h>

#include "framework/core/error.h"

namespace marl {
namespace fs = std::filesystem;
namespace {

// One load: the library (never unloaded: the registries hold factories whose code lives in it,
// and the registries are destroyed at exit after any static owner of the libraries would be),
// the registries it went into and what it registered there.
struct PluginLoad {
  std::unique_ptr<boost::dll::shared_library> library;
  const Registries* target = nullptr;
  LoadedPlugin record;
};

std::vector<PluginLoad>& plugin_loads() {
  static auto* loads = new std::vector<PluginLoad>;
  return *loads;
}

// Whether `load` is in `target` now: the same registries, still holding what it registered
// (a Registries destroyed and another built at the same address holds none of it).
bool still_loaded_into(const PluginLoad& load, const Registries& target) {
  if (load.target != &target) return false;
  const auto holds = [&](const auto& registry, const std::vector<std::string>& names) {
    for (const auto& name : names)
      if (!registry.contains(name) || registry.get(name).origin != load.record.path) return false;
    return true;
  };
  return holds(target.scenarios, load.record.scenarios) && holds(target.algorithms, load.record.algorithms) &&
         holds(target.adapters, load.record.adapters);
}

}  // namespace

namespace {

std::string hex8(unsigned long crc) {
  char digits[9];
  std::snprintf(digits, sizeof digits, "%08lx", crc & 0xffffffffUL);
  return digits;
}

}  // namespace

std::string crc32_hex(const void* data, std::size_t size) {
  return hex8(crc32_z(crc32(0L, Z_NULL, 0), static_cast<const Bytef*>(data), size));
}

PluginFileDigest plugin_file_digest(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path.string() + ": cannot be read (" + std::strerror(errno) + ")");
  unsigned long crc = crc32(0L, Z_NULL, 0);
  PluginFileDigest digest;
  std::vector<char> buffer(1 << 16);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const auto got = static_cast<std::size_t>(in.gcount());
    crc = crc32_z(crc, reinterpret_cast<const Bytef*>(buffer.data()), got);
    digest.bytes += got;
  }
  if (in.bad()) throw Error(path.string() + ": reading it failed");
  digest.crc32 = hex8(crc);
  return digest;
}

LoadedPlugin load_plugin(const std::string& given_path, Registries& target) {
  if (!fs::exists(given_path)) throw Error("--plugin " + given_path + ": file not found");
  const std::string path = fs::absolute(given_path).lexically_normal().string();
  const PluginFileDigest digest = plugin_file_digest(path);
  // The same contents, from this path or a copy elsewhere, are in the registries already.
  for (const PluginLoad& load : plugin_loads())
    if (load.record.digest.crc32 == digest.crc32 && still_loaded_into(load, target)) return load.record;

  auto library = std::make_unique<boost::dll::shared_library>();
  boost::system::error_code error;
  library->load(boost::dll::fs::path(path), boost::dll::load_mode::rtld_now | boost::dll::load_mode::rtld_global, error);
  if (error) throw Error("--plugin " + given_path + ": cannot load the shared library: " + error.message());
  if (!library->has("marl_plugin_api_version") || !library->has("marl_register_plugin"))
    throw Error("--plugin " + given_path +
                ": not a marl plugin (it exports no marl_register_plugin entry point; use MARL_PLUGIN)");
  const int version = library->get<int()>("marl_plugin_api_version")();
  if (version != kPluginApiVersion)
    throw Error("--plugin " + given_path + ": built for plugin API version " + std::to_string(version) +
                ", this marl has version " + std::to_string(kPluginApiVersion) + "; rebuild the plugin");
  // Register into a scratch copy first so that a failing plugin leaves the registries intact,
  // and mark everything it adds with its path.
  Registries scratch;
  try {
    library->get<void(Registries&)>("marl_register_plugin")(scratch);
  } catch (const std::exception& e) {
    throw Error("--plugin " + given_path + ": registration failed: " + e.what());
  }
  const auto check_new = [&](const auto& added, const auto& existing) {
    for (const auto& [name, info] : added.entries())
      if (existing.contains(name))
        throw Error("--plugin " + given_path + ": " + existing.kind() + " '" + name + "' is already registered (from " +
                    existing.get(name).origin + ")");
  };
  check_new(scratch.scenarios, target.scenarios);
  check_new(scratch.algorithms, target.algorithms);
  check_new(scratch.adapters, target.adapters);
  PluginLoad load;
  load.target = &target;
  load.record.path = path;
  load.record.digest = digest;
  load.record.api_version = version;
  const auto move_in = [&](const auto& added, auto& existing, std::vector<std::string>& names) {
    for (auto [name, info] : added.entries()) {
      info.origin = path;
      names.push_back(name);
      existing.add(std::move(info));
    }
  };
  move_in(scratch.scenarios, target.scenarios, load.record.scenarios);
  move_in(scratch.algorithms, target.algorithms, load.record.algorithms);
  move_in(scratch.adapters, target.adapters, load.record.adapters);
  load.library = std::move(library);
  plugin_loads().push_back(std::move(load));
  return plugin_loads().back().record;
}

std::vector<LoadedPlugin> loaded_plugins() {
  std::vector<LoadedPlugin> found;
  for (const PluginLoad& load : plugin_loads())
    if (still_loaded_into(load, registries())) found.push_back(load.record);
  return found;
}

}  // namespace marl
