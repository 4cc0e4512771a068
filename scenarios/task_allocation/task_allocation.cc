#include "scenarios/task_allocation/task_allocation.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::scenarios {

const config::BoundSchema<TaskAllocationConfig>& task_allocation_parameters() {
  using C = TaskAllocationConfig;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    s.bind("agents", &C::agents, "number of agents").range(1, 64);
    s.bind("tasks", &C::tasks, "number of tasks").range(1, 256);
    s.bind("bundle_size", &C::bundle_size, "L: the most tasks one agent takes (also the episode's steps)").range(1, 32);
    s.bind("discount", &C::discount, "score discount per position in an agent's path (DMG holds for any value)")
        .above(0)
        .at_most(1);
    s.bind("length_scale", &C::length_scale, "base score c_ij = v_j * exp(-distance / length_scale)").above(0);
    s.bind("value_min", &C::value_min, "smallest task value (values are uniform in [value_min, value_max])").above(0);
    s.bind("value_max", &C::value_max, "largest task value").above(0);
    return s;
  }();
  return bound;
}

const config::Schema& task_allocation_schema() {
  static const config::Schema schema = task_allocation_parameters().schema();
  return schema;
}

TaskAllocationConfig TaskAllocationConfig::from_params(const config::Params& params) {
  TaskAllocationConfig config = task_allocation_parameters().make(params);
  // The refusal points at the bound the user set: value_min raised past a default value_max is
  // value_min's mistake, and the message says so rather than citing value_max's "default".
  if (config.value_max < config.value_min) {
    if (params.origin("value_max").source == "default")
      params.fail("value_min", fmt::format("must be at most value_max ({}), got {}", config.value_max, config.value_min));
    params.fail("value_max", fmt::format("must be at least value_min ({}), got {}", config.value_min, config.value_max));
  }
  return config;
}

TaskAllocationInstance TaskAllocationInstance::generate(const TaskAllocationConfig& config, std::uint64_t seed) {
  TaskAllocationInstance instance;
  instance.agents = config.agents;
  instance.tasks = config.tasks;
  instance.bundle_size = config.bundle_size;
  instance.discount = config.discount;
  Rng rng(seed);
  instance.agent_xy.resize(2 * static_cast<std::size_t>(config.agents));
  instance.task_xy.resize(2 * static_cast<std::size_t>(config.tasks));
  instance.values.resize(config.tasks);
  for (auto& x : instance.agent_xy) x = rng.uniform();
  for (auto& x : instance.task_xy) x = rng.uniform();
  for (auto& v : instance.values) v = rng.uniform(config.value_min, config.value_max);
  instance.base.resize(static_cast<std::size_t>(config.agents) * config.tasks);
  for (int i = 0; i < config.agents; ++i)
    for (int j = 0; j < config.tasks; ++j) {
      const double dx = instance.agent_xy[2 * i] - instance.task_xy[2 * j];
      const double dy = instance.agent_xy[2 * i + 1] - instance.task_xy[2 * j + 1];
      instance.base[static_cast<std::size_t>(i) * config.tasks + j] =
          instance.values[j] * std::exp(-std::sqrt(dx * dx + dy * dy) / config.length_scale);
    }
  return instance;
}

double TaskAllocationInstance::path_score(int agent, std::span<const int> path) const {
  double score = 0.0, weight = 1.0;
  for (int task : path) {
    score += weight * base_score(agent, task);
    weight *= discount;
  }
  return score;
}

double TaskAllocationInstance::bundle_score(int agent, std::span<const int> bundle) const {
  std::vector<double> scores;
  scores.reserve(bundle.size());
  for (int task : bundle) scores.push_back(base_score(agent, task));
  std::sort(scores.begin(), scores.end(), std::greater<>());
  double score = 0.0, weight = 1.0;
  for (double c : scores) {
    score += weight * c;
    weight *= discount;
  }
  return score;
}

double TaskAllocationInstance::assignment_score(std::span<const int> task_owner) const {
  std::vector<std::vector<int>> bundles(agents);
  for (int task = 0; task < static_cast<int>(task_owner.size()); ++task)
    if (task_owner[task] >= 0) bundles[task_owner[task]].push_back(task);
  double total = 0.0;
  for (int agent = 0; agent < agents; ++agent) total += bundle_score(agent, bundles[agent]);
  return total;
}

// ---------------------------------------------------------------- the environment

namespace {
constexpr int kPerTask = 5;  // dx, dy, value, free, base score
constexpr int kOwn = 3;      // x, y, time
}  // namespace

TaskAllocationEnv::TaskAllocationEnv(TaskAllocationConfig config) : config_(config) {
  spec_.name = "task_allocation";
  spec_.num_agents = config_.agents;
  spec_.obs_dim = kOwn + kPerTask * config_.tasks;
  spec_.num_actions = config_.tasks + 1;
  spec_.state_dim = 0;
  spec_.horizon = config_.bundle_size;
  spec_.seed_dependent = true;
  spec_.observation_fields = {
      {"position", 0, 2, "the agent's position in the unit square"},
      {"time", 2, 1, "step / bundle_size"},
      {"tasks", kOwn, kPerTask * config_.tasks,
       "per task: offset from the agent (dx, dy), value / value_max, 1 if still free, base score / value_max"},
  };
  for (int j = 0; j < config_.tasks; ++j) spec_.action_names.push_back("task_" + std::to_string(j));
  spec_.action_names.push_back("none");
  // Every task is an entity (there is no padding: all slots hold a task); action j claims task j.
  EntitySet tasks;
  tasks.name = "tasks";
  tasks.max_count = config_.tasks;
  for (const char* name : {"dx", "dy", "value", "free", "base_score"})
    tasks.features.push_back({name, kOwn + static_cast<int>(tasks.features.size()), kPerTask});
  tasks.first_action = 0;
  spec_.entities = tasks;
  buffers_.resize(spec_);
}

void TaskAllocationEnv::write_observations_and_masks() {
  const int tasks = config_.tasks;
  const double scale = config_.value_max;
  for (int i = 0; i < config_.agents; ++i) {
    float* obs = buffers_.observation(i).data();
    obs[0] = static_cast<float>(instance_.agent_xy[2 * i]);
    obs[1] = static_cast<float>(instance_.agent_xy[2 * i + 1]);
    obs[2] = static_cast<float>(step_) / static_cast<float>(config_.bundle_size);
    std::uint8_t* mask = buffers_.mask(i).data();
    for (int j = 0; j < tasks; ++j) {
      float* t = obs + kOwn + kPerTask * j;
      t[0] = static_cast<float>(instance_.task_xy[2 * j] - instance_.agent_xy[2 * i]);
      t[1] = static_cast<float>(instance_.task_xy[2 * j + 1] - instance_.agent_xy[2 * i + 1]);
      t[2] = static_cast<float>(instance_.values[j] / scale);
      t[3] = owner_[j] < 0 ? 1.0f : 0.0f;
      t[4] = static_cast<float>(instance_.base_score(i, j) / scale);
      mask[j] = owner_[j] < 0 && !truncated_;
    }
    mask[tasks] = 1;  // none is always legal
  }
}

StepView TaskAllocationEnv::view() const {
  return buffers_.view(step_, /*terminated=*/truncated_, false);  // the episode ends by its nature after L picks
}

StepView TaskAllocationEnv::reset(std::uint64_t seed) {
  instance_ = TaskAllocationInstance::generate(config_, seed);
  owner_.assign(config_.tasks, -1);
  bundles_.assign(config_.agents, {});
  step_ = 0;
  collisions_ = 0;
  total_score_ = 0.0;
  truncated_ = false;
  std::fill(buffers_.rewards.begin(), buffers_.rewards.end(), 0.0f);
  write_observations_and_masks();
  return view();
}

StepView TaskAllocationEnv::step(std::span<const int> actions) {
  if (truncated_) throw Error("task_allocation: step() after the episode ended; call reset()");
  check_joint_action(spec_, buffers_.masks, actions, step_);
  // Marginal score of each pick; the best claim on a task wins it.
  std::vector<double> gain(config_.agents, 0.0);
  std::vector<int> claimant(config_.tasks, -1);
  for (int i = 0; i < config_.agents; ++i) {
    const int task = actions[i];
    if (task == none_action()) continue;
    std::vector<int> with = bundles_[i];
    with.push_back(task);
    gain[i] = instance_.bundle_score(i, with) - instance_.bundle_score(i, bundles_[i]);
    const int other = claimant[task];
    if (other < 0 || gain[i] > gain[other]) claimant[task] = i;  // ties: the lower index, seen first
  }
  for (int i = 0; i < config_.agents; ++i) {
    const int task = actions[i];
    if (task == none_action()) continue;
    if (claimant[task] != i) {
      ++collisions_;
      continue;
    }
    owner_[task] = i;
    bundles_[i].push_back(task);
  }
  const double total = instance_.assignment_score(owner_);
  const float reward = static_cast<float>(total - total_score_);
  total_score_ = total;
  std::fill(buffers_.rewards.begin(), buffers_.rewards.end(), reward);
  ++step_;
  truncated_ = step_ >= config_.bundle_size;
  write_observations_and_masks();
  return view();
}

EpisodeMetrics TaskAllocationEnv::metrics() const {
  EpisodeMetrics metrics;
  int assigned = 0;
  for (int owner : owner_) assigned += owner >= 0;
  metrics.scalars["total_score"] = total_score_;
  metrics.scalars["tasks_assigned"] = assigned;
  metrics.scalars["assigned_ratio"] = static_cast<double>(assigned) /
                                      std::min(config_.tasks, config_.agents * config_.bundle_size);
  metrics.scalars["collisions"] = collisions_;
  return metrics;
}

namespace {

ScenarioInfo task_allocation_info() {
  ScenarioInfo info;
  info.name = "task_allocation";
  info.description = "agents pick bundles of tasks with diminishing marginal gains (the CBBA test bed)";
  info.params = task_allocation_schema();
  info.make = [](const config::Params& params, std::uint64_t) {
    return std::make_unique<TaskAllocationEnv>(TaskAllocationConfig::from_params(params));
  };
  return info;
}

}  // namespace

MARL_REGISTER_SCENARIO(task_allocation_info);

}  // namespace marl::scenarios
