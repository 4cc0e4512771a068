// marlcpp._core: the pybind11 module behind the Python package (python/marlcpp). It exposes the
// scenario registry (libmarl_core.so: the framework core and the scenarios, torch-free) as two
// classes, which the Python layer dresses as PettingZoo and Gymnasium-style environments:
//   Environment        one scenario instance, its buffers as NumPy views (marlcpp.ParallelEnv)
//   VectorEnvironment  K copies stepped in C++ on threads, GIL released (framework/core/batched_env.h)
// Parameters arrive as Python gives them (nested dicts, dotted keys) and become the config tree
// the TOML's [scenario] table would, validated by the scenario's declared schema; the run seed is
// validated by the run schema, as `marl train` validates [run] seed; actions are checked by
// check_joint_action (framework/core), the scenarios' own rule. Errors raise marlcpp.Error (a
// ValueError) or IllegalActionError with marl's message.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "framework/config/loader.h"
#include "framework/config/params.h"
#include "framework/config/value.h"
#include "framework/core/batched_env.h"
#include "framework/core/env.h"
#include "framework/core/error.h"
#include "framework/core/plugin.h"
#include "framework/core/registry.h"
#include "framework/experiments/aggregate_statistics.h"
#include "framework/core/rng.h"
#include "framework/train/config_tables.h"
#include "framework/train/experiment.h"

namespace py = pybind11;

namespace marl::python {
namespace {

// ---- Parameters --------------------------------------------------------------------------------

// Values given from Python carry their caller as origin ("make_env: scenario.x: ..."): a config
// file's values carry its path and line instead.
config::Origin python_origin(const std::string& caller) { return config::Origin{caller, 0, 0}; }
bool from_python(const config::Value& value, const std::string& caller) {
  return value.origin.line == 0 && value.origin.source == caller;
}

// A Python str as the UTF-8 text C++ holds. A lone surrogate (which no UTF-8 text holds) or a
// NUL (where C++'s messages and file names would end early) is refused, naming `what` as
// Python's ascii() writes it and `where` it was given.
std::string text_of(py::handle text, const std::string& where, const std::string& what) {
  const auto spelled = [&] { return py::str(py::module_::import("builtins").attr("ascii")(text)).cast<std::string>(); };
  Py_ssize_t size = 0;
  const char* data = PyUnicode_AsUTF8AndSize(text.ptr(), &size);
  if (data == nullptr) {
    PyErr_Clear();
    throw Error(where + ": " + what + " " + spelled() + " holds a lone surrogate, which is not UTF-8 text");
  }
  std::string out(data, static_cast<std::size_t>(size));
  if (out.find('\0') != std::string::npos) throw Error(where + ": " + what + " " + spelled() + " holds a NUL character");
  return out;
}

// One Python value as the value the TOML would hold: bool, int (64 bits), float, str, a list or
// tuple as an array, a dict as a table, NumPy scalars and arrays as their Python values.
// `key` ("scenario.users.count") names it in messages.
config::Value to_config_value(py::handle object, const std::string& key, const config::Origin& origin) {
  static const py::handle numpy_generic = py::object(py::module_::import("numpy").attr("generic")).release();
  if (py::isinstance<py::array>(object)) return to_config_value(object.attr("tolist")(), key, origin);
  if (py::isinstance(object, numpy_generic)) return to_config_value(object.attr("item")(), key, origin);
  config::Value value;
  value.origin = origin;
  if (py::isinstance<py::bool_>(object)) {
    value.data = object.cast<bool>();
  } else if (py::isinstance<py::int_>(object)) {
    int overflow = 0;
    const long long number = PyLong_AsLongLongAndOverflow(object.ptr(), &overflow);
    if (overflow != 0)
      throw Error(origin.describe() + ": " + key + ": " + py::repr(object).cast<std::string>() +
                  " is outside TOML's integers (signed 64-bit)");
    value.data = static_cast<std::int64_t>(number);
  } else if (py::isinstance<py::float_>(object)) {
    value.data = object.cast<double>();
  } else if (py::isinstance<py::str>(object)) {
    value.data = text_of(object, origin.describe() + ": " + key, "the string");
  } else if (py::isinstance<py::dict>(object)) {
    config::Table table;
    for (const auto& [name, item] : object.cast<py::dict>()) {
      const std::string part = text_of(py::str(name), origin.describe() + ": " + key, "the key");
      table[part] = to_config_value(item, key + "." + part, origin);
    }
    value.data = std::move(table);
  } else if (py::isinstance<py::list>(object) || py::isinstance<py::tuple>(object)) {
    config::Array array;
    for (const auto& item : object) array.push_back(to_config_value(item, key, origin));
    value.data = std::move(array);
  } else {
    throw Error(origin.describe() + ": " + key + ": a Python " +
                py::str(py::type::handle_of(object).attr("__name__")).cast<std::string>() +
                " is not a parameter value (bool, int, float, str, list or dict)");
  }
  return value;
}

// Sets Python's scenario parameters into `table` (empty, or a config's [scenario]) as they are:
// a dict is a table and a key "a.b" the path a -> b, as TOML reads a dotted key. A value from
// Python replaces the config's; one Python sets twice (users={"count": 3} beside
// params={"users.count": 4}) is an error.
void set_from_python(config::Table& table, const py::dict& dict, const std::string& prefix, const std::string& caller) {
  const config::Origin origin = python_origin(caller);
  for (const auto& [name, item] : dict) {
    const std::string key = text_of(py::str(name), caller + ": " + prefix, "the key");
    config::Table* node = &table;
    std::string path = prefix;
    std::size_t start = 0;
    for (std::size_t dot = key.find('.'); dot != std::string::npos; dot = key.find('.', start)) {
      path += "." + key.substr(start, dot - start);
      const std::string part = key.substr(start, dot - start);
      auto child = node->find(part);
      if (child == node->end()) {
        config::Value table_value;
        table_value.data = config::Table{};
        table_value.origin = origin;
        child = node->emplace(part, std::move(table_value)).first;
      } else if (!child->second.is_table()) {
        throw Error(caller + ": " + prefix + "." + key + ": " + path + " is not a table");
      }
      node = &child->second.as_table();
      start = dot + 1;
    }
    const std::string last = key.substr(start);
    path += "." + last;
    auto found = node->find(last);
    const bool set_before = found != node->end() && from_python(found->second, caller);
    if (py::isinstance<py::dict>(item)) {
      if (set_before && !found->second.is_table()) throw Error(caller + ": " + path + " is given twice");
      if (found == node->end() || !found->second.is_table()) {
        config::Value child;
        child.data = config::Table{};
        child.origin = origin;
        found = node->insert_or_assign(last, std::move(child)).first;
      }
      set_from_python(found->second.as_table(), item.cast<py::dict>(), path, caller);
    } else {
      if (set_before) throw Error(caller + ": " + path + " is given twice");
      (*node)[last] = to_config_value(item, path, origin);
    }
  }
}

py::object to_python(const config::Value& value) {
  if (value.is_bool()) return py::bool_(value.as_bool());
  if (value.is_int()) return py::int_(value.as_int());
  if (value.is_real()) return py::float_(value.as_real());
  if (value.is_string()) return py::str(value.as_string());
  if (value.is_array()) {
    py::list list;
    for (const auto& item : value.as_array()) list.append(to_python(item));
    return std::move(list);
  }
  py::dict dict;
  for (const auto& [key, item] : value.as_table()) dict[py::str(key)] = to_python(item);
  return std::move(dict);
}

// A scenario with validated parameters, ready to build copies.
struct ScenarioChoice {
  const ScenarioInfo* info = nullptr;
  config::Params params;
  std::uint64_t run_seed = 1;

  std::unique_ptr<MultiAgentEnv> make() const { return info->make(params, run_seed); }
};

// `caller` (make_env, VectorEnv) names Python's values in messages. The config file is parsed
// once (`extends` resolved, as `marl train` reads it); its [scenario] table takes Python's
// parameters over it and is validated by the scenario's schema, and its [run] table, with
// `run_seed` over its seed, by the run schema `marl train` validates it with.
ScenarioChoice choose_scenario(const std::string& caller, std::string name, const std::string& config_path,
                               const py::dict& params, const py::dict& keywords, const py::object& run_seed) {
  for (const auto& [what, text] : {std::pair<const char*, const std::string&>{"the scenario's name", name},
                                   {"the config path", config_path}})
    if (text.find('\0') != std::string::npos) throw Error(caller + ": " + what + " holds a NUL character");
  config::Table tree;
  if (!config_path.empty()) tree = config::load_config_file(config_path);
  config::Table table = config_path.empty() ? config::Table{} : scenario_table_of(tree, config_path, name);
  if (name.empty() && !config_path.empty()) {
    auto found = table.find("name");
    if (found == table.end() || !found->second.is_string())
      throw Error(config_path + ": [scenario] has no name; pass the scenario's name to " + caller);
    name = found->second.as_string();
  }
  if (name.empty()) throw Error(caller + ": name a scenario (or pass config=PATH of a run config)");
  ScenarioChoice choice;
  choice.info = &registries().scenarios.get(name);
  set_from_python(table, params, "scenario", caller);
  set_from_python(table, keywords, "scenario", caller);
  // [scenario] name chooses the scenario and is no parameter (the schema passes it over): given
  // beside the choice, it may repeat the scenario chosen, never name another, which would be
  // ignored.
  if (auto given = table.find("name");
      given != table.end() && (!given->second.is_string() || given->second.as_string() != name))
    throw Error(given->second.origin.describe() + ": scenario.name: " + given->second.to_toml() + " is not the scenario chosen, '" +
                name + "'");
  choice.params = validate_scenario_table(*choice.info, table);

  config::Table run = config_table(tree, "run");
  if (!run_seed.is_none()) run["seed"] = to_config_value(run_seed, "run.seed", python_origin(caller + " run_seed"));
  choice.run_seed = run_parameters().make(config::validate_section("run", run_schema(), run)).seed;
  return choice;
}

py::list describe_scenarios() {
  py::list out;
  for (const auto& [name, info] : registries().scenarios.entries()) {
    py::list params;
    for (const config::ParamSpec& spec : info.params) {
      if (!spec.retired_for.empty()) continue;  // read by nothing: not a parameter
      py::dict param;
      param["key"] = spec.key;
      param["type"] = config::to_string(spec.type);
      param["default"] = to_python(spec.default_value);
      param["allowed"] = spec.describe_allowed();
      param["help"] = spec.help;
      params.append(param);
    }
    py::dict entry;
    entry["name"] = name;
    entry["description"] = info.description;
    entry["origin"] = info.origin;
    entry["params"] = params;
    out.append(entry);
  }
  return out;
}

// ---- NumPy views -------------------------------------------------------------------------------

// A read-only array over memory `owner` keeps alive (no copy): the buffers change in place at the
// next reset() or step(), which is why they cannot be written from Python.
template <typename T>
py::array view_of(const T* data, std::vector<py::ssize_t> shape, py::handle owner, py::dtype dtype = py::dtype::of<T>()) {
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = static_cast<py::ssize_t>(sizeof(T));
  for (std::size_t i = shape.size(); i-- > 0;) {
    strides[i] = stride;
    stride *= shape[i];
  }
  py::array array(dtype, shape, strides, data, owner);
  array.attr("flags").attr("writeable") = false;
  return array;
}

py::dict metrics_to_python(const EpisodeMetrics& metrics) {
  py::dict scalars, series;
  for (const auto& [name, value] : metrics.scalars) scalars[py::str(name)] = value;
  for (const auto& [name, values] : metrics.series) series[py::str(name)] = py::array_t<double>(values.size(), values.data());
  py::dict out;
  out["scalars"] = scalars;
  out["series"] = series;
  return out;
}

py::dict spec_to_python(const EnvSpec& spec, const ScenarioInfo& info, int state_size) {
  py::dict out;
  out["name"] = spec.name;
  out["description"] = info.description;
  out["num_agents"] = spec.num_agents;
  out["obs_dim"] = spec.obs_dim;
  out["num_actions"] = spec.num_actions;
  out["state_dim"] = spec.state_dim;
  out["state_size"] = state_size;
  out["horizon"] = spec.horizon;
  out["seed_dependent"] = spec.seed_dependent;
  py::list fields;
  for (const auto& field : spec.observation_fields) fields.append(py::make_tuple(field.name, field.offset, field.length, field.description));
  out["observation_fields"] = fields;
  out["action_names"] = spec.action_names;
  // The entity declaration (EnvSpec::entities), None when the scenario declares none.
  if (spec.entities) {
    py::dict entities;
    entities["name"] = spec.entities->name;
    entities["max_count"] = spec.entities->max_count;
    py::list features;
    for (const auto& feature : spec.entities->features)
      features.append(py::make_tuple(feature.name, feature.offset, feature.stride));
    entities["features"] = features;
    entities["presence_feature"] = spec.entities->presence_feature;
    entities["first_action"] = spec.entities->first_action;
    out["entities"] = entities;
  } else {
    out["entities"] = py::none();
  }
  return out;
}

// ---- One environment ---------------------------------------------------------------------------

class Environment {
 public:
  Environment(const std::string& name, const std::string& config, const py::dict& params, const py::dict& keywords,
              const py::object& run_seed)
      : choice_(choose_scenario("make_env", name, config, params, keywords, run_seed)),
        env_(choice_.make()),
        spec_(env_->spec()) {
    buffers_.resize(spec_);
    state_size_ = global_state_size(spec_);
    state_.assign(static_cast<std::size_t>(state_size_), 0.0f);
    seeds_ = EpisodeSeedStream(choice_.run_seed);
  }

  py::dict spec() const { return spec_to_python(spec_, *choice_.info, state_size_); }
  py::dict params() const { return py::cast<py::dict>(to_python(config::Value{choice_.params.values(), {}})); }
  std::uint64_t run_seed() const { return choice_.run_seed; }

  std::uint64_t reset(std::optional<std::uint64_t> seed) {
    episode_seed_ = seed ? seeds_.restart(*seed) : seeds_.next();
    keep(env_->reset(episode_seed_));
    started_ = true;
    return episode_seed_;
  }

  // `actions`: int64 (Python converts the types); checked under the scenarios' rule before they
  // are narrowed to int, so a value beyond int's range is refused, not wrapped.
  void step(const py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>& actions) {
    if (!started_) throw Error(spec_.name + ": call reset() before step()");
    if (terminated_ || truncated_) throw Error(spec_.name + ": the episode has ended; call reset() to start the next one");
    if (actions.ndim() != 1 || actions.shape(0) != spec_.num_agents)
      throw Error(spec_.name + ": step takes one action per agent (" + std::to_string(spec_.num_agents) + "), got " +
                  std::to_string(actions.size()) + " in " + std::to_string(actions.ndim()) + " dimension(s)");
    const std::span<const std::int64_t> wide(actions.data(), static_cast<std::size_t>(spec_.num_agents));
    check_joint_action(spec_, buffers_.masks, wide, step_);
    narrowed_.assign(wide.begin(), wide.end());
    keep(env_->step(narrowed_));
  }

  static py::array observations(py::object self) {
    auto& e = self.cast<Environment&>();
    return view_of(e.buffers_.observations.data(), {e.spec_.num_agents, e.spec_.obs_dim}, self);
  }
  static py::array masks(py::object self) {
    auto& e = self.cast<Environment&>();
    return view_of(e.buffers_.masks.data(), {e.spec_.num_agents, e.spec_.num_actions}, self, py::dtype("int8"));
  }
  static py::array rewards(py::object self) {
    auto& e = self.cast<Environment&>();
    return view_of(e.buffers_.rewards.data(), {e.spec_.num_agents}, self);
  }
  static py::array state(py::object self) {
    auto& e = self.cast<Environment&>();
    return view_of(e.state_.data(), {e.state_size_}, self);
  }
  bool terminated() const { return terminated_; }
  bool truncated() const { return truncated_; }
  int step_count() const { return step_; }
  std::uint64_t episode_seed() const { return episode_seed_; }
  py::dict metrics() const { return metrics_to_python(env_->metrics()); }
  std::string trace_record() const { return env_->trace_record_json(); }

 private:
  // Copies the view's buffers into ours, whose addresses never change (the NumPy views' memory).
  void keep(const StepView& view) {
    std::copy(view.observations.begin(), view.observations.end(), buffers_.observations.begin());
    std::copy(view.action_masks.begin(), view.action_masks.end(), buffers_.masks.begin());
    std::copy(view.rewards.begin(), view.rewards.end(), buffers_.rewards.begin());
    const std::span<const float> state = global_state(spec_, view);
    std::copy(state.begin(), state.end(), state_.begin());
    terminated_ = view.terminated;
    truncated_ = view.truncated;
    step_ = view.step;
  }

  ScenarioChoice choice_;
  std::unique_ptr<MultiAgentEnv> env_;
  EnvSpec spec_;
  StepBuffers buffers_;
  std::vector<float> state_;
  std::vector<int> narrowed_;  // step()'s actions as int, once checked
  int state_size_ = 0;
  EpisodeSeedStream seeds_;
  std::uint64_t episode_seed_ = 0;
  bool started_ = false, terminated_ = false, truncated_ = false;
  int step_ = 0;
};

// ---- K copies ----------------------------------------------------------------------------------

class VectorEnvironment {
 public:
  VectorEnvironment(const std::string& name, const std::string& config, const py::dict& params, const py::dict& keywords,
                    const py::object& run_seed, int num_envs, int num_threads)
      : choice_(choose_scenario("VectorEnv", name, config, params, keywords, run_seed)),
        batch_([this] { return choice_.make(); }, num_envs, num_threads) {}

  py::dict spec() const { return spec_to_python(batch_.spec(), *choice_.info, batch_.state_size()); }
  int num_envs() const { return batch_.copies(); }
  int num_threads() const { return batch_.threads(); }
  std::uint64_t run_seed() const { return choice_.run_seed; }

  // With the GIL released, two Python threads could call in at once: they take turns.
  void reset(const std::vector<std::uint64_t>& seeds) {
    py::gil_scoped_release release;
    const std::lock_guard lock(calls_);
    batch_.reset(seeds);
  }
  // `actions`: int64 (Python converts the types), checked by BatchedEnv under the scenarios' rule.
  void step(const py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>& actions) {
    const EnvSpec& spec = batch_.spec();
    if (actions.ndim() != 2 || actions.shape(0) != batch_.copies() || actions.shape(1) != spec.num_agents)
      throw Error(spec.name + ": step takes actions shaped (num_envs, agents) = (" + std::to_string(batch_.copies()) + ", " +
                  std::to_string(spec.num_agents) + ")");
    const std::span<const std::int64_t> flat(actions.data(), static_cast<std::size_t>(actions.size()));
    py::gil_scoped_release release;
    const std::lock_guard lock(calls_);
    batch_.step(flat);
  }

  static py::array observations(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.observations().data(), v.agent_shape(v.batch_.spec().obs_dim), self);
  }
  static py::array masks(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.masks().data(), v.agent_shape(v.batch_.spec().num_actions), self, py::dtype("int8"));
  }
  static py::array rewards(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.rewards().data(), {v.batch_.copies(), v.batch_.spec().num_agents}, self);
  }
  static py::array states(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.states().data(), {v.batch_.copies(), v.batch_.state_size()}, self);
  }
  static py::array terminated(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.terminated().data(), {v.batch_.copies()}, self, py::dtype("bool"));
  }
  static py::array truncated(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.truncated().data(), {v.batch_.copies()}, self, py::dtype("bool"));
  }
  static py::array episode_steps(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.episode_steps().data(), {v.batch_.copies()}, self);
  }
  static py::array episode_seeds(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.episode_seeds().data(), {v.batch_.copies()}, self);
  }
  static py::array final_observations(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.final_observations().data(), v.agent_shape(v.batch_.spec().obs_dim), self);
  }
  static py::array final_masks(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.final_masks().data(), v.agent_shape(v.batch_.spec().num_actions), self, py::dtype("int8"));
  }
  static py::array final_states(py::object self) {
    auto& v = self.cast<VectorEnvironment&>();
    return view_of(v.batch_.final_states().data(), {v.batch_.copies(), v.batch_.state_size()}, self);
  }
  py::dict ended_metrics(int k) {
    if (k < 0 || k >= batch_.copies()) throw py::index_error("copy " + std::to_string(k) + " of " + std::to_string(batch_.copies()));
    const auto lock = lock_calls();
    return metrics_to_python(batch_.ended_metrics()[static_cast<std::size_t>(k)]);
  }
  // Every scalar metric of the episodes that ended in the latest step, as float64 arrays over
  // the copies (NaN for the copies whose episode goes on): one call for all of them.
  py::dict ended_scalars() {
    const auto lock = lock_calls();
    const auto copies = static_cast<std::size_t>(batch_.copies());
    std::map<std::string, std::vector<double>> columns;
    for (std::size_t k = 0; k < copies; ++k) {
      if (!batch_.terminated()[k] && !batch_.truncated()[k]) continue;
      for (const auto& [name, value] : batch_.ended_metrics()[k].scalars) {
        auto& column = columns[name];
        if (column.empty()) column.assign(copies, std::numeric_limits<double>::quiet_NaN());
        column[k] = value;
      }
    }
    py::dict out;
    for (const auto& [name, column] : columns) out[py::str(name)] = py::array_t<double>(column.size(), column.data());
    return out;
  }
  std::string trace_record(int k) {
    if (k < 0 || k >= batch_.copies()) throw py::index_error("copy " + std::to_string(k) + " of " + std::to_string(batch_.copies()));
    const auto lock = lock_calls();
    return batch_.copy(k).trace_record_json();
  }

 private:
  // The calls' lock, for reads of what a step leaves (ended metrics, trace records): a step
  // running on another Python thread (without the GIL) rewrites them. The GIL is released while
  // waiting, so that the stepping thread can finish; every wait for calls_ releases it, so no
  // thread holds the GIL while it waits for calls_.
  std::unique_lock<std::mutex> lock_calls() {
    py::gil_scoped_release release;
    return std::unique_lock(calls_);
  }

  std::vector<py::ssize_t> agent_shape(int width) const { return {batch_.copies(), batch_.spec().num_agents, width}; }

  ScenarioChoice choice_;
  BatchedEnv batch_;
  std::mutex calls_;
};

std::vector<std::string> load_plugin_into_registry(const std::string& path) {
  if (path.find('\0') != std::string::npos) throw Error("load_plugin: the path holds a NUL character");
  const std::vector<std::string> before = registries().scenarios.names();
  load_plugin(path);
  std::vector<std::string> added;
  for (const auto& name : registries().scenarios.names())
    if (std::find(before.begin(), before.end(), name) == before.end()) added.push_back(name);
  return added;
}

}  // namespace
}  // namespace marl::python

namespace marl::python {
namespace {

// marlcpp.aggregates (python/marlcpp/aggregates.py): the statistics of `marl report --aggregate`
// on scores given task by task (by_task[m]: task m's run scores). resamples = 0: the point
// estimate alone, the interval's ends NaN.
using Estimate = std::tuple<double, double, double>;

std::vector<Estimate> estimates_of(const std::vector<double>& points, const std::function<std::vector<IntervalEstimate>()>& intervals,
                                   int resamples) {
  std::vector<Estimate> out;
  if (resamples == 0) {
    for (double point : points) out.emplace_back(point, NAN, NAN);
    return out;
  }
  for (const auto& e : intervals()) out.emplace_back(e.estimate, e.low, e.high);
  return out;
}

Estimate aggregate_estimate(const std::string& statistic, std::vector<std::vector<double>> by_task, int resamples,
                            double confidence, std::uint64_t seed, double gamma) {
  ScoreStatistic function;
  if (statistic == "iqm") function = [](const TaskScores& s) { return std::vector<double>{aggregate_iqm(s)}; };
  else if (statistic == "median") function = [](const TaskScores& s) { return std::vector<double>{aggregate_median(s)}; };
  else if (statistic == "mean") function = [](const TaskScores& s) { return std::vector<double>{aggregate_mean(s)}; };
  else if (statistic == "optimality_gap")
    function = [gamma](const TaskScores& s) { return std::vector<double>{aggregate_optimality_gap(s, gamma)}; };
  else throw Error("aggregate: statistic \"" + statistic + "\" is none of iqm, median, mean, optimality_gap");
  const TaskScores scores{std::move(by_task)};
  return estimates_of(function(scores), [&] { return stratified_bootstrap(scores, function, {resamples, confidence, seed}); },
                      resamples)
      .front();
}

Estimate improvement_estimate(std::vector<std::vector<double>> x_by_task, std::vector<std::vector<double>> y_by_task,
                              int resamples, double confidence, std::uint64_t seed) {
  const TaskScores x{std::move(x_by_task)}, y{std::move(y_by_task)};
  const PairStatistic function = [](const TaskScores& a, const TaskScores& b) {
    return std::vector<double>{probability_of_improvement(a, b)};
  };
  return estimates_of(function(x, y), [&] { return stratified_bootstrap(x, y, function, {resamples, confidence, seed}); },
                      resamples)
      .front();
}

std::vector<Estimate> profile_estimates(std::vector<std::vector<double>> by_task, std::vector<double> taus, int resamples,
                                        double confidence, std::uint64_t seed) {
  const TaskScores scores{std::move(by_task)};
  const ScoreStatistic function = [taus](const TaskScores& s) {
    std::vector<double> fractions;
    for (double tau : taus) fractions.push_back(score_distribution(s, tau));
    return fractions;
  };
  return estimates_of(function(scores), [&] { return stratified_bootstrap(scores, function, {resamples, confidence, seed}); },
                      resamples);
}

}  // namespace
}  // namespace marl::python

PYBIND11_MODULE(_core, m) {
  using namespace marl::python;
  m.doc() = "marl's scenarios in C++ (libmarl_core.so); use the marlcpp package rather than this module";

  // marl::Error carries a complete message (the file or key, what is allowed): a ValueError.
  // The types live as long as the interpreter (no destructor runs at exit).
  static PyObject* error_type = PyErr_NewException("marlcpp._core.Error", PyExc_ValueError, nullptr);
  static PyObject* illegal_action_type = PyErr_NewException("marlcpp._core.IllegalActionError", error_type, nullptr);
  m.attr("Error") = py::handle(error_type);
  m.attr("IllegalActionError") = py::handle(illegal_action_type);
  py::register_exception_translator([](std::exception_ptr pointer) {
    try {
      if (pointer) std::rethrow_exception(pointer);
    } catch (const marl::IllegalActionError& e) {
      PyErr_SetString(illegal_action_type, e.what());
    } catch (const marl::Error& e) {
      PyErr_SetString(error_type, e.what());
    }
  });

  m.attr("plugin_api_version") = marl::kPluginApiVersion;
  m.def("derive_seed", [](std::uint64_t parent, std::uint64_t stream) { return marl::derive_seed(parent, stream); },
        py::arg("parent"), py::arg("stream"), "marl's derive_seed (framework/core/rng.h)");
  m.def("scenarios", &describe_scenarios, "every registered scenario with its declared parameters");
  m.def("aggregate_estimate", &aggregate_estimate, py::arg("statistic"), py::arg("by_task"), py::arg("resamples"),
        py::arg("confidence"), py::arg("seed"), py::arg("gamma"), "framework/experiments/aggregate_statistics.h");
  m.def("improvement_estimate", &improvement_estimate, py::arg("x_by_task"), py::arg("y_by_task"), py::arg("resamples"),
        py::arg("confidence"), py::arg("seed"), "framework/experiments/aggregate_statistics.h");
  m.def("profile_estimates", &profile_estimates, py::arg("by_task"), py::arg("taus"), py::arg("resamples"),
        py::arg("confidence"), py::arg("seed"), "framework/experiments/aggregate_statistics.h");
  m.def("load_plugin", &load_plugin_into_registry, py::arg("path"),
        "loads a marl plugin (a shared library linked to libmarl_core.so); returns the scenarios it added");

  py::class_<Environment>(m, "Environment")
      .def(py::init<const std::string&, const std::string&, const py::dict&, const py::dict&, const py::object&>(),
           py::arg("name"), py::arg("config"), py::arg("params"), py::arg("keywords"), py::arg("run_seed"))
      .def_property_readonly("spec", &Environment::spec)
      .def_property_readonly("params", &Environment::params)
      .def_property_readonly("run_seed", &Environment::run_seed)
      .def("reset", &Environment::reset, py::arg("seed") = py::none())
      .def("step", &Environment::step, py::arg("actions"))
      .def_property_readonly("observations", &Environment::observations)
      .def_property_readonly("masks", &Environment::masks)
      .def_property_readonly("rewards", &Environment::rewards)
      .def_property_readonly("state", &Environment::state)
      .def_property_readonly("terminated", &Environment::terminated)
      .def_property_readonly("truncated", &Environment::truncated)
      .def_property_readonly("step_count", &Environment::step_count)
      .def_property_readonly("episode_seed", &Environment::episode_seed)
      .def("metrics", &Environment::metrics)
      .def("trace_record", &Environment::trace_record);

  py::class_<VectorEnvironment>(m, "VectorEnvironment")
      .def(py::init<const std::string&, const std::string&, const py::dict&, const py::dict&, const py::object&, int, int>(),
           py::arg("name"), py::arg("config"), py::arg("params"), py::arg("keywords"), py::arg("run_seed"), py::arg("num_envs"),
           py::arg("num_threads"))
      .def_property_readonly("spec", &VectorEnvironment::spec)
      .def_property_readonly("num_envs", &VectorEnvironment::num_envs)
      .def_property_readonly("num_threads", &VectorEnvironment::num_threads)
      .def_property_readonly("run_seed", &VectorEnvironment::run_seed)
      .def("reset", &VectorEnvironment::reset, py::arg("seeds"))
      .def("step", &VectorEnvironment::step, py::arg("actions"))
      .def_property_readonly("observations", &VectorEnvironment::observations)
      .def_property_readonly("masks", &VectorEnvironment::masks)
      .def_property_readonly("rewards", &VectorEnvironment::rewards)
      .def_property_readonly("states", &VectorEnvironment::states)
      .def_property_readonly("terminated", &VectorEnvironment::terminated)
      .def_property_readonly("truncated", &VectorEnvironment::truncated)
      .def_property_readonly("episode_steps", &VectorEnvironment::episode_steps)
      .def_property_readonly("episode_seeds", &VectorEnvironment::episode_seeds)
      .def_property_readonly("final_observations", &VectorEnvironment::final_observations)
      .def_property_readonly("final_masks", &VectorEnvironment::final_masks)
      .def_property_readonly("final_states", &VectorEnvironment::final_states)
      .def("ended_metrics", &VectorEnvironment::ended_metrics, py::arg("copy"))
      .def("ended_scalars", &VectorEnvironment::ended_scalars)
      .def("trace_record", &VectorEnvironment::trace_record, py::arg("copy"));
}
