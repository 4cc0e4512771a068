#include "framework/train/run_folder.h"

#include "framework/core/folder_lock.h"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>

#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/io.h"

namespace marl {
namespace fs = std::filesystem;

fs::path checkpoint_path(const fs::path& run_dir, std::int64_t episodes) {
  return run_dir / "checkpoints" / fmt::format("episode_{:09}.ckpt", episodes);
}

std::vector<std::pair<std::int64_t, fs::path>> list_checkpoints(const fs::path& run_dir) {
  std::vector<std::pair<std::int64_t, fs::path>> found;
  const fs::path folder = run_dir / "checkpoints";
  if (!fs::is_directory(folder)) return found;
  static const std::regex pattern("episode_([0-9]{9})\\.ckpt");
  for (const auto& entry : fs::directory_iterator(folder)) {
    std::smatch match;
    const std::string name = entry.path().filename().string();
    if (std::regex_match(name, match, pattern)) found.emplace_back(std::stoll(match[1]), entry.path());
  }
  std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  return found;
}

void write_checkpoint(const fs::path& run_dir, const TrainerCheckpoint& progress, const Learner& learner,
                      std::int64_t keep) {
  BinaryWriter out;
  out.write_tag("trainer");
  out.write<std::int64_t>(progress.episodes_done);
  out.write<std::int64_t>(progress.total_steps);
  write_rng_state(out, progress.explore_rng);
  out.write<std::uint64_t>(progress.train_rows);
  out.write<std::uint64_t>(progress.eval_rows);
  out.write(progress.wall_s);
  out.write_string(progress.last_eval);
  out.write_string(progress.last_eval_summary);
  out.write_string(progress.inference_latency);  // null until the final evaluation
  out.write_tag("learner");
  learner.save(out);
  write_archive_file(checkpoint_path(run_dir, progress.episodes_done), out.bytes());
  // Keep the newest few.
  const auto checkpoints = list_checkpoints(run_dir);
  for (std::size_t i = static_cast<std::size_t>(keep); i < checkpoints.size(); ++i) fs::remove(checkpoints[i].second);
}

TrainerCheckpoint read_checkpoint(const fs::path& path, Learner& learner) {
  std::uint32_t version = 0;
  const std::vector<std::uint8_t> payload = read_archive_file(path, &version);
  BinaryReader in(payload, path.string());
  in.expect_tag("trainer");
  TrainerCheckpoint checkpoint;
  checkpoint.episodes_done = in.read<std::int64_t>();
  checkpoint.total_steps = in.read<std::int64_t>();
  checkpoint.explore_rng = read_rng_state(in);
  checkpoint.train_rows = in.read<std::uint64_t>();
  checkpoint.eval_rows = in.read<std::uint64_t>();
  checkpoint.wall_s = in.read<double>();
  checkpoint.last_eval = in.read_string();
  checkpoint.last_eval_summary = in.read_string();
  if (!nlohmann::json::accept(checkpoint.last_eval_summary)) in.fail("the latest evaluation summary is not JSON");
  if (version >= 3) {
    checkpoint.inference_latency = in.read_string();
    const auto latency = nlohmann::json::parse(checkpoint.inference_latency, nullptr, /*allow_exceptions=*/false);
    const bool complete = latency.is_object() && latency.contains("latency_us_median") &&
                          latency.contains("latency_us_p90") && latency.contains("acts_timed") && latency.contains("threads");
    if (!latency.is_null() && !complete) in.fail("the inference latency is neither null nor a complete timing record");
  }
  // A correct checksum does not make the counts right (a file renamed or copied over another):
  // resuming from them would repeat or skip episodes.
  if (checkpoint.episodes_done < 0 || path.filename() != checkpoint_path("", checkpoint.episodes_done).filename())
    in.fail("it holds " + std::to_string(checkpoint.episodes_done) + " episodes, but its name is " +
            path.filename().string());
  if (checkpoint.total_steps < checkpoint.episodes_done || !std::isfinite(checkpoint.wall_s) || checkpoint.wall_s < 0)
    in.fail("inconsistent progress (" + std::to_string(checkpoint.total_steps) + " steps in " +
            std::to_string(checkpoint.episodes_done) + " episodes, " + std::to_string(checkpoint.wall_s) + " s)");
  in.expect_tag("learner");
  learner.load(in);
  in.expect_end();
  return checkpoint;
}

void check_same_experiment(const config::Table& stored, const config::Table& current, const fs::path& stored_path) {
  if (auto difference = experiment_difference(stored, current, /*ignore_episodes=*/true))
    throw Error("--resume: the config differs from the run's " + stored_path.string() + " (" + *difference +
                "); only trainer.episodes, trainer.threads, trainer.absolute_metric_factor and the progress display may "
                "change on resume");
}

bool holds_nothing_but_its_lock(const fs::path& run_dir) {
  if (!fs::is_directory(run_dir)) return true;
  for (const auto& entry : fs::directory_iterator(run_dir))
    if (entry.path().filename() != FolderLock::kFileName) return false;
  return true;
}

bool holds_only_an_interrupted_start(const fs::path& run_dir) {
  if (holds_nothing_but_its_lock(run_dir)) return false;
  for (const auto& entry : fs::directory_iterator(run_dir)) {
    const std::string name = entry.path().filename().string();
    if (name == FolderLock::kFileName) continue;
    if (name == "checkpoints" && entry.is_directory() && fs::is_empty(entry.path())) continue;
    if (name.rfind("config.toml.tmp.", 0) == 0 && entry.is_regular_file()) continue;
    // The plugin record is written just before config.toml.
    if ((name == kPluginRecordFile || name.rfind(std::string(kPluginRecordFile) + ".tmp.", 0) == 0) &&
        entry.is_regular_file())
      continue;
    return false;
  }
  return true;
}

void remove_interrupted_start(const fs::path& run_dir) {
  for (const auto& entry : fs::directory_iterator(run_dir)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("config.toml.tmp.", 0) == 0 || name == kPluginRecordFile ||
        name.rfind(std::string(kPluginRecordFile) + ".tmp.", 0) == 0)
      fs::remove(entry.path());
  }
}

std::optional<std::string> experiment_difference(const config::Table& stored, const config::Table& current,
                                                 bool ignore_episodes) {
  auto strip = [&](config::Table table) {
    if (auto trainer = table.find("trainer"); trainer != table.end() && trainer->second.is_table()) {
      for (const char* key : kTrainerKeysWithoutEffectOnResults) trainer->second.as_table().erase(key);
      if (ignore_episodes) trainer->second.as_table().erase("episodes");
    }
    return table;
  };
  const std::string a = config::format_toml_document(strip(stored));
  const std::string b = config::format_toml_document(strip(current));
  if (a == b) return std::nullopt;
  // Name the first line that differs.
  std::istringstream sa(a), sb(b);
  std::string la, lb;
  while (true) {
    const bool ga = static_cast<bool>(std::getline(sa, la));
    const bool gb = static_cast<bool>(std::getline(sb, lb));
    if (!ga) la.clear();
    if (!gb) lb.clear();
    if (la != lb || ga != gb) return "stored: '" + la + "', now: '" + lb + "'";
    if (!ga && !gb) break;
  }
  return "the documents differ";
}

std::int64_t load_latest_checkpoint(const fs::path& run_dir, Learner& learner) {
  const auto checkpoints = list_checkpoints(run_dir);
  if (checkpoints.empty()) throw Error(run_dir.string() + ": no checkpoint in " + (run_dir / "checkpoints").string());
  return read_checkpoint(checkpoints.front().second, learner).episodes_done;
}

Experiment load_run_experiment(const fs::path& run_dir) {
  const fs::path config_path = run_dir / "config.toml";
  if (!fs::exists(config_path)) throw Error(run_dir.string() + " is not a run folder (no config.toml)");
  load_recorded_plugins(run_dir);
  return load_experiment(config_path.string(), {});
}

void write_plugin_record(const fs::path& run_dir, const std::vector<LoadedPlugin>& plugins) {
  if (plugins.empty()) return;
  nlohmann::json list = nlohmann::json::array();
  for (const LoadedPlugin& plugin : plugins)
    list.push_back({{"path", plugin.path},
                    {"crc32", plugin.digest.crc32},
                    {"bytes", plugin.digest.bytes},
                    {"api_version", plugin.api_version},
                    {"scenarios", plugin.scenarios},
                    {"algorithms", plugin.algorithms},
                    {"adapters", plugin.adapters}});
  write_file_atomically(run_dir / kPluginRecordFile, nlohmann::json{{"plugins", list}}.dump(2) + "\n");
}

std::vector<LoadedPlugin> read_plugin_record(const fs::path& run_dir) {
  const fs::path path = run_dir / kPluginRecordFile;
  std::vector<LoadedPlugin> plugins;
  if (!fs::exists(path)) return plugins;
  const auto record = nlohmann::json::parse(read_text_file(path), nullptr, /*allow_exceptions=*/false);
  const std::string expected =
      "; expected {\"plugins\": [{\"path\": \"/absolute/libx.so\", \"crc32\": \"<8 hex digits>\", \"bytes\": N, "
      "\"api_version\": N, \"scenarios\": [...], \"algorithms\": [...], \"adapters\": [...]}, ...]}";
  if (record.is_discarded()) throw Error(path.string() + ": not valid JSON" + expected);
  if (!record.is_object() || !record.contains("plugins") || !record["plugins"].is_array())
    throw Error(path.string() + ": no \"plugins\" list" + expected);
  static const std::regex hex8("[0-9a-f]{8}");
  for (std::size_t i = 0; i < record["plugins"].size(); ++i) {
    const auto& entry = record["plugins"][i];
    const auto fail = [&](const std::string& what) {
      throw Error(fmt::format("{}: plugin {} (of {}): {}{}", path.string(), i + 1, record["plugins"].size(), what, expected));
    };
    if (!entry.is_object()) fail("not an object");
    LoadedPlugin plugin;
    if (!entry.contains("path") || !entry["path"].is_string() || !fs::path(entry["path"].get<std::string>()).is_absolute())
      fail("\"path\" must be an absolute path (a string)");
    plugin.path = entry["path"].get<std::string>();
    if (!entry.contains("crc32") || !entry["crc32"].is_string() ||
        !std::regex_match(entry["crc32"].get<std::string>(), hex8))
      fail("\"crc32\" must be 8 lowercase hex digits");
    plugin.digest.crc32 = entry["crc32"].get<std::string>();
    if (!entry.contains("bytes") || !entry["bytes"].is_number_unsigned()) fail("\"bytes\" must be a whole number");
    plugin.digest.bytes = entry["bytes"].get<std::uintmax_t>();
    if (!entry.contains("api_version") || !entry["api_version"].is_number_integer())
      fail("\"api_version\" must be a whole number");
    plugin.api_version = entry["api_version"].get<int>();
    for (const auto& [key, names] : {std::pair{"scenarios", &plugin.scenarios}, std::pair{"algorithms", &plugin.algorithms},
                                     std::pair{"adapters", &plugin.adapters}}) {
      if (!entry.contains(key)) continue;
      if (!entry[key].is_array()) fail(std::string("\"") + key + "\" must be a list of names");
      for (const auto& name : entry[key]) {
        if (!name.is_string()) fail(std::string("\"") + key + "\" must be a list of names");
        names->push_back(name.get<std::string>());
      }
    }
    plugins.push_back(std::move(plugin));
  }
  return plugins;
}

namespace {

std::string short_digest(const PluginFileDigest& digest) {
  return fmt::format("CRC-32 {}, {} bytes", digest.crc32, digest.bytes);
}

// "scenario 'corridor'" for the first component of `recorded` that registries() holds from
// elsewhere, with where it is from; empty when none.
std::string component_taken(const LoadedPlugin& recorded, std::string* origin) {
  const Registries& r = registries();
  const auto taken = [&](const auto& registry, const std::vector<std::string>& names) -> std::string {
    for (const auto& name : names)
      if (registry.contains(name)) {
        *origin = registry.get(name).origin;
        return registry.kind() + " '" + name + "'";
      }
    return "";
  };
  std::string found = taken(r.scenarios, recorded.scenarios);
  if (found.empty()) found = taken(r.algorithms, recorded.algorithms);
  if (found.empty()) found = taken(r.adapters, recorded.adapters);
  return found;
}

}  // namespace

void load_recorded_plugins(const fs::path& run_dir) {
  const std::vector<LoadedPlugin> recorded = read_plugin_record(run_dir);
  if (recorded.empty()) return;
  const std::string record = (run_dir / kPluginRecordFile).string();
  const std::vector<LoadedPlugin> loaded = loaded_plugins();
  for (const LoadedPlugin& plugin : recorded) {
    const bool already = std::any_of(loaded.begin(), loaded.end(), [&](const LoadedPlugin& other) {
      return other.digest.crc32 == plugin.digest.crc32;
    });
    if (already) continue;  // from its recorded path or from a --plugin elsewhere with the same contents
    const std::string trained_with = run_dir.string() + ": the run was trained with the plugin " + plugin.path + " (" +
                                     short_digest(plugin.digest) + ", recorded in " + record + ")";
    const std::string original = "--plugin PATH with the file the run was trained with (" + short_digest(plugin.digest) + ")";
    std::string origin;
    if (const std::string component = component_taken(plugin, &origin); !component.empty()) {
      std::string from = origin == "built-in" ? std::string("marl itself (built in)") : origin;
      for (const LoadedPlugin& other : loaded)
        if (other.path == origin) from += " (" + short_digest(other.digest) + ": other contents)";
      throw Error(trained_with + ", but " + component + " is already registered here from " + from + ": give " +
                  original + " instead");
    }
    if (!fs::exists(plugin.path))
      throw Error(trained_with + ", which is missing (moved or deleted): if it moved, pass " + original +
                  " where it is now; otherwise restore or rebuild it at " + plugin.path);
    const PluginFileDigest now = plugin_file_digest(plugin.path);
    if (now.crc32 != plugin.digest.crc32)
      throw Error(trained_with + ", which has changed since (now " + short_digest(now) +
                  "): a changed plugin may not be the scenario or algorithm the run was trained with, so it is not "
                  "loaded; pass " + original + ", or train the run again with the new plugin");
    try {
      load_plugin(plugin.path);
    } catch (const Error& error) {
      throw Error(trained_with + ": " + error.what());
    }
  }
}

NumericalError write_failure_record(const fs::path& run_dir, const NumericalFault& fault, bool evaluation,
                                    std::int64_t train_episodes_done) {
  const auto checkpoints = list_checkpoints(run_dir);
  const std::string kept = checkpoints.empty() ? "" : checkpoints.front().second.string();
  const auto optional = [](std::int64_t value) { return value >= 0 ? nlohmann::json(value) : nlohmann::json(nullptr); };
  nlohmann::json record;
  record["message"] = describe_numerical_fault(fault);
  record["phase"] = evaluation ? "evaluation" : "training";
  record["quantity"] = fault.quantity;
  record["where"] = fault.where;
  record["agent"] = optional(fault.agent);
  record["total_step"] = optional(fault.total_step);
  record["update"] = optional(fault.update);
  record["episode"] = optional(fault.episode);
  record["episode_step"] = optional(fault.episode_step);
  // An evaluation's faults belong to the episodes after this many training episodes.
  record["train_episodes_done"] = train_episodes_done;
  record["values"] = nlohmann::json::object();
  // JSON has no NaN or infinity: such values are written as the strings "nan", "inf", "-inf".
  for (const auto& [name, value] : fault.values)
    record["values"][name] = std::isfinite(value) ? nlohmann::json(value)
                             : std::isnan(value)  ? nlohmann::json("nan")
                                                  : nlohmann::json(value > 0 ? "inf" : "-inf");
  record["last_checkpoint"] = kept.empty() ? nlohmann::json(nullptr) : nlohmann::json(kept);
  const fs::path failure_path = run_dir / "failure.json";
  write_file_atomically(failure_path, record.dump(2) + "\n");
  std::string outcome = "; training stopped, ";
  if (kept.empty()) outcome.append("no checkpoint was written before the fault");
  else outcome.append("newest checkpoint kept: ").append(kept);
  outcome.append(" (what was seen: ").append(failure_path.string()).append(")");
  return NumericalError(fault, outcome);
}

}  // namespace marl
