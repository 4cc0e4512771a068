#include "scenarios/spread/spread.h"

#include <algorithm>
#include <cmath>

#include "framework/core/error.h"
#include "framework/config/bound_schema.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"

namespace marl::scenarios {

Vec2 spread_action_direction(int action) {
  switch (action) {
    case 1: return {-1, 0};
    case 2: return {1, 0};
    case 3: return {0, -1};
    case 4: return {0, 1};
    default: return {0, 0};
  }
}

SpreadState spread_physics_step(const SpreadState& s, const std::vector<int>& actions, const SpreadConfig& c) {
  const std::size_t n = s.agent_pos.size();
  std::vector<Vec2> force(n);
  for (std::size_t a = 0; a < n; ++a) {
    const Vec2 d = spread_action_direction(actions[a]);
    force[a] = {d.x * c.sensitivity, d.y * c.sensitivity};
  }
  if (c.contact_forces) {
    // MPE's soft contact: penetration = k * log(1 + exp(-(dist - dist_min) / k)), along the
    // line between the two centres, equal and opposite.
    for (std::size_t a = 0; a < n; ++a)
      for (std::size_t b = a + 1; b < n; ++b) {
        const double dx = s.agent_pos[a].x - s.agent_pos[b].x, dy = s.agent_pos[a].y - s.agent_pos[b].y;
        const double dist = std::sqrt(dx * dx + dy * dy);
        if (dist <= 0) continue;
        const double k = c.contact_margin, dist_min = 2 * c.agent_radius;
        const double z = -(dist - dist_min) / k;
        const double penetration = k * (z > 30 ? z : std::log1p(std::exp(z)));
        const double scale = c.contact_force * penetration / dist;
        force[a].x += scale * dx;
        force[a].y += scale * dy;
        force[b].x -= scale * dx;
        force[b].y -= scale * dy;
      }
  }
  SpreadState next = s;
  for (std::size_t a = 0; a < n; ++a) {
    next.agent_vel[a].x = s.agent_vel[a].x * (1 - c.damping) + force[a].x * c.dt;
    next.agent_vel[a].y = s.agent_vel[a].y * (1 - c.damping) + force[a].y * c.dt;
    next.agent_pos[a].x = s.agent_pos[a].x + next.agent_vel[a].x * c.dt;
    next.agent_pos[a].y = s.agent_pos[a].y + next.agent_vel[a].y * c.dt;
  }
  return next;
}

int spread_collisions(const SpreadState& s, const SpreadConfig& c) {
  int count = 0;
  for (std::size_t a = 0; a < s.agent_pos.size(); ++a)
    for (std::size_t b = a + 1; b < s.agent_pos.size(); ++b)
      count += std::hypot(s.agent_pos[a].x - s.agent_pos[b].x, s.agent_pos[a].y - s.agent_pos[b].y) <
               2 * c.agent_radius;
  return count;
}

double spread_coverage_distance(const SpreadState& s) {
  double sum = 0;
  for (const Vec2& l : s.landmark_pos) {
    double best = INFINITY;
    for (const Vec2& p : s.agent_pos) best = std::min(best, std::hypot(p.x - l.x, p.y - l.y));
    sum += best;
  }
  return sum;
}

double spread_reward(const SpreadState& s, const SpreadConfig& c) {
  return -spread_coverage_distance(s) - c.collision_penalty * spread_collisions(s, c);
}

SpreadEnv::SpreadEnv(SpreadConfig config) : config_(config) {
  const int n = config_.agents;
  spec_.name = "spread";
  spec_.num_agents = n;
  spec_.obs_dim = 4 + 2 * n + 2 * (n - 1);
  spec_.num_actions = 5;
  spec_.state_dim = n * spec_.obs_dim;
  spec_.horizon = config_.max_steps;
  spec_.observation_fields = {{"velocity", 0, 2, "own velocity (x, y)"},
                              {"position", 2, 2, "own position (x, y)"},
                              {"landmarks", 4, 2 * n, "landmark positions relative to the agent"},
                              {"others", 4 + 2 * n, 2 * (n - 1), "other agents' positions relative to the agent"}};
  spec_.action_names = {"noop", "left", "right", "down", "up"};
  buffers_.resize(spec_);
  std::fill(buffers_.masks.begin(), buffers_.masks.end(), 1);  // every move is always legal
  state_.agent_pos.assign(n, {});
  state_.agent_vel.assign(n, {});
  state_.landmark_pos.assign(n, {});
}

void SpreadEnv::write_observations() {
  const int n = config_.agents;
  for (int a = 0; a < n; ++a) {
    float* o = buffers_.observation(a).data();
    const Vec2 p = state_.agent_pos[a];
    *o++ = static_cast<float>(state_.agent_vel[a].x);
    *o++ = static_cast<float>(state_.agent_vel[a].y);
    *o++ = static_cast<float>(p.x);
    *o++ = static_cast<float>(p.y);
    for (const Vec2& l : state_.landmark_pos) {
      *o++ = static_cast<float>(l.x - p.x);
      *o++ = static_cast<float>(l.y - p.y);
    }
    for (int b = 0; b < n; ++b) {
      if (b == a) continue;
      *o++ = static_cast<float>(state_.agent_pos[b].x - p.x);
      *o++ = static_cast<float>(state_.agent_pos[b].y - p.y);
    }
  }
  buffers_.state = buffers_.observations;
}

StepView SpreadEnv::view() const { return buffers_.view(step_, false, truncated_); }

void SpreadEnv::set_state(const SpreadState& state) {
  if (state.agent_pos.size() != static_cast<std::size_t>(config_.agents) ||
      state.agent_vel.size() != state.agent_pos.size() || state.landmark_pos.size() != state.agent_pos.size())
    throw Error("spread: set_state needs " + std::to_string(config_.agents) + " agents and landmarks");
  state_ = state;
  write_observations();
}

StepView SpreadEnv::reset(std::uint64_t seed) {
  Rng rng(seed);
  for (auto& p : state_.agent_pos) p = {rng.uniform(-1, 1), rng.uniform(-1, 1)};
  for (auto& v : state_.agent_vel) v = {0, 0};
  for (auto& l : state_.landmark_pos) l = {rng.uniform(-1, 1), rng.uniform(-1, 1)};
  step_ = 0;
  truncated_ = false;
  reward_sum_ = distance_sum_ = 0;
  collision_sum_ = 0;
  std::fill(buffers_.rewards.begin(), buffers_.rewards.end(), 0.0f);
  write_observations();
  return view();
}

StepView SpreadEnv::step(std::span<const int> actions) {
  if (truncated_) throw Error("spread: step() after the episode ended; call reset()");
  check_joint_action(spec_, buffers_.masks, actions, step_);
  state_ = spread_physics_step(state_, std::vector<int>(actions.begin(), actions.end()), config_);
  ++step_;
  truncated_ = step_ >= spec_.horizon;
  const double distance = spread_coverage_distance(state_);
  const int collisions = spread_collisions(state_, config_);
  const double reward = -distance - config_.collision_penalty * collisions;
  std::fill(buffers_.rewards.begin(), buffers_.rewards.end(), static_cast<float>(reward));
  reward_sum_ += reward;
  distance_sum_ += distance;
  collision_sum_ += collisions;
  write_observations();
  return view();
}

EpisodeMetrics SpreadEnv::metrics() const {
  EpisodeMetrics metrics;
  const double steps = std::max(step_, 1);
  metrics.scalars["shared_return"] = reward_sum_;
  metrics.scalars["coverage_distance_mean"] = distance_sum_ / steps;
  metrics.scalars["coverage_distance_final"] = spread_coverage_distance(state_);
  metrics.scalars["collisions"] = collision_sum_;
  return metrics;
}

namespace {

ScenarioInfo spread_info() {
  using namespace config;
  ScenarioInfo info;
  info.name = "spread";
  info.description = "multi-agent particle \"simple spread\": N agents cover N landmarks, shared reward, 5 moves";
  using C = SpreadConfig;
  static const BoundSchema<C> bound = [] {
    BoundSchema<C> s;
    s.bind("agents", &C::agents, "number of agents (and of landmarks)").range(1, 64);
    s.bind("max_steps", &C::max_steps, "truncation horizon (MPE: 25)").range(1, 100000);
    s.bind("damping", &C::damping, "velocity damping per step (MPE: 0.25)").range(0, 1);
    s.bind("dt", &C::dt, "integration time step (MPE: 0.1)").above(0);
    s.bind("sensitivity", &C::sensitivity, "force per unit action (MPE: 5)").above(0);
    s.bind("agent_radius", &C::agent_radius, "agent radius; pairs closer than two radii collide (MPE: 0.15)").above(0);
    s.bind("collision_penalty", &C::collision_penalty, "reward subtracted per colliding pair (MPE: 1)").at_least(0);
    s.bind("contact_forces", &C::contact_forces, "MPE's soft contact forces between overlapping agents");
    return s;
  }();
  info.params = bound.schema();
  info.make = [](const Params& p, std::uint64_t) { return std::make_unique<SpreadEnv>(bound.make(p)); };
  return info;
}

}  // namespace

MARL_REGISTER_SCENARIO(spread_info);

}  // namespace marl::scenarios
