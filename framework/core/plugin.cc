#include "framework/core/plugin.h"

#include <array>
#include <cerrno>
#include <boost/dll/shared_library.hpp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <vector>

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

// SHA-256 (FIPS 180-4).
class Sha256 {
 public:
  void update(const std::uint8_t* data, std::size_t size) {
    for (std::size_t i = 0; i < size; ++i) {
      block_[filled_++] = data[i];
      if (filled_ == 64) {
        compress();
        filled_ = 0;
      }
    }
    length_ += size;
  }

  std::string hex() {
    const std::uint64_t bits = length_ * 8;
    const std::uint8_t one = 0x80, zero = 0;
    update(&one, 1);
    while (filled_ != 56) update(&zero, 1);
    std::uint8_t tail[8];
    for (int i = 0; i < 8; ++i) tail[i] = static_cast<std::uint8_t>(bits >> (56 - 8 * i));
    update(tail, 8);
    std::string out;
    char digits[9];
    for (const std::uint32_t word : state_) {
      std::snprintf(digits, sizeof digits, "%08x", word);
      out += digits;
    }
    return out;
  }

 private:
  static std::uint32_t rotr(std::uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }

  void compress() {
    static constexpr std::array<std::uint32_t, 64> k = {
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
        0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
        0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
        0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
        0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
        0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
        0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};
    std::uint32_t w[64];
    for (int i = 0; i < 16; ++i)
      w[i] = (std::uint32_t{block_[4 * i]} << 24) | (std::uint32_t{block_[4 * i + 1]} << 16) |
             (std::uint32_t{block_[4 * i + 2]} << 8) | std::uint32_t{block_[4 * i + 3]};
    for (int i = 16; i < 64; ++i) {
      const std::uint32_t s0 = rotr(w[i - 15], 7) ^ rotr(w[i - 15], 18) ^ (w[i - 15] >> 3);
      const std::uint32_t s1 = rotr(w[i - 2], 17) ^ rotr(w[i - 2], 19) ^ (w[i - 2] >> 10);
      w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    std::uint32_t a = state_[0], b = state_[1], c = state_[2], d = state_[3], e = state_[4], f = state_[5],
                  g = state_[6], h = state_[7];
    for (int i = 0; i < 64; ++i) {
      const std::uint32_t t1 = h + (rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25)) + ((e & f) ^ (~e & g)) + k[i] + w[i];
      const std::uint32_t t2 = (rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
      h = g;
      g = f;
      f = e;
      e = d + t1;
      d = c;
      c = b;
      b = a;
      a = t1 + t2;
    }
    state_[0] += a;
    state_[1] += b;
    state_[2] += c;
    state_[3] += d;
    state_[4] += e;
    state_[5] += f;
    state_[6] += g;
    state_[7] += h;
  }

  std::array<std::uint32_t, 8> state_ = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                         0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  std::array<std::uint8_t, 64> block_{};
  std::size_t filled_ = 0;
  std::uint64_t length_ = 0;
};

}  // namespace

std::string sha256_hex(const void* data, std::size_t size) {
  Sha256 hash;
  hash.update(static_cast<const std::uint8_t*>(data), size);
  return hash.hex();
}

PluginFileDigest plugin_file_digest(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path.string() + ": cannot be read (" + std::strerror(errno) + ")");
  Sha256 hash;
  PluginFileDigest digest;
  std::vector<char> buffer(1 << 16);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const auto got = static_cast<std::size_t>(in.gcount());
    hash.update(reinterpret_cast<const std::uint8_t*>(buffer.data()), got);
    digest.bytes += got;
  }
  if (in.bad()) throw Error(path.string() + ": reading it failed");
  digest.sha256 = hash.hex();
  return digest;
}

LoadedPlugin load_plugin(const std::string& given_path, Registries& target) {
  if (!fs::exists(given_path)) throw Error("--plugin " + given_path + ": file not found");
  const std::string path = fs::absolute(given_path).lexically_normal().string();
  const PluginFileDigest digest = plugin_file_digest(path);
  // The same contents, from this path or a copy elsewhere, are in the registries already.
  for (const PluginLoad& load : plugin_loads())
    if (load.record.digest.sha256 == digest.sha256 && still_loaded_into(load, target)) return load.record;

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
