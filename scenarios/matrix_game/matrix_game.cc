#include "scenarios/matrix_game/matrix_game.h"

#include <algorithm>
#include <fmt/format.h>

#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::scenarios {

const config::BoundSchema<MatrixGameConfig>& matrix_game_parameters() {
  using C = MatrixGameConfig;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    s.bind("payoff", &C::payoff,
           "payoff[row][col] shared by both agents; agent 0 picks the row, agent 1 the column (default: the climbing "
           "game)");
    s.bind("steps", &C::steps, "one-shot games per episode (the horizon)").range(1, 100000);
    s.bind("noise_std", &C::noise_std, "standard deviation of Gaussian noise added to each payoff").at_least(0);
    return s;
  }();
  return bound;
}

const config::Schema& matrix_game_schema() {
  static const config::Schema schema = matrix_game_parameters().schema();
  return schema;
}

MatrixGameConfig MatrixGameConfig::from_params(const config::Params& params) {
  MatrixGameConfig config = matrix_game_parameters().make(params);
  if (config.payoff.empty()) params.fail("payoff", "needs at least one row");
  for (const auto& row : config.payoff)
    if (row.size() != config.payoff.front().size() || row.empty())
      params.fail("payoff", "every row needs the same, non-zero number of columns");
  return config;
}

MatrixGame::MatrixGame(MatrixGameConfig config) : config_(std::move(config)) {
  const int rows = static_cast<int>(config_.payoff.size());
  const int cols = static_cast<int>(config_.payoff.front().size());
  spec_.name = "matrix_game";
  spec_.num_agents = 2;
  spec_.obs_dim = 2;
  spec_.num_actions = std::max(rows, cols);
  spec_.state_dim = 0;
  spec_.horizon = config_.steps;
  spec_.seed_dependent = config_.noise_std > 0;
  spec_.observation_fields = {{"bias", 0, 1, "constant 1"}, {"time", 1, 1, "step / steps"}};
  best_payoff_ = config_.payoff[0][0];
  for (const auto& row : config_.payoff)
    for (double p : row) best_payoff_ = std::max(best_payoff_, p);
  buffers_.resize(spec_);
  // A non-square game masks the extra actions of the agent with fewer choices.
  for (int a = 0; a < spec_.num_actions; ++a) {
    buffers_.masks[a] = a < rows;
    buffers_.masks[spec_.num_actions + a] = a < cols;
  }
}

void MatrixGame::write_observations() {
  for (int agent = 0; agent < 2; ++agent) {
    buffers_.observations[agent * 2] = 1.0f;
    buffers_.observations[agent * 2 + 1] = static_cast<float>(step_) / static_cast<float>(config_.steps);
  }
}

StepView MatrixGame::view() const { return buffers_.view(step_, terminated_, truncated_); }

StepView MatrixGame::reset(std::uint64_t seed) {
  rng_.seed(seed);
  step_ = 0;
  payoff_sum_ = 0.0;
  optimal_count_ = 0;
  terminated_ = truncated_ = false;
  std::fill(buffers_.rewards.begin(), buffers_.rewards.end(), 0.0f);
  write_observations();
  return view();
}

StepView MatrixGame::step(std::span<const int> actions) {
  if (terminated_ || truncated_) throw Error("matrix_game: step() after the episode ended; call reset()");
  check_joint_action(spec_, buffers_.masks, actions, step_);
  const double payoff = config_.payoff[actions[0]][actions[1]];
  const double reward = payoff + (config_.noise_std > 0 ? rng_.normal(0.0, config_.noise_std) : 0.0);
  buffers_.rewards[0] = buffers_.rewards[1] = static_cast<float>(reward);
  payoff_sum_ += payoff;
  optimal_count_ += payoff == best_payoff_;
  ++step_;
  truncated_ = step_ >= config_.steps;
  write_observations();
  return view();
}

EpisodeMetrics MatrixGame::metrics() const {
  EpisodeMetrics metrics;
  const double steps = std::max(step_, 1);
  metrics.scalars["payoff_mean"] = payoff_sum_ / steps;
  metrics.scalars["optimal_rate"] = optimal_count_ / steps;
  return metrics;
}

namespace {

ScenarioInfo matrix_game_info() {
  ScenarioInfo info;
  info.name = "matrix_game";
  info.description = "repeated two-player cooperative matrix game (climbing and penalty games of Claus & Boutilier)";
  info.params = matrix_game_schema();
  info.make = [](const config::Params& params, std::uint64_t) {
    return std::make_unique<MatrixGame>(MatrixGameConfig::from_params(params));
  };
  return info;
}

}  // namespace

MARL_REGISTER_SCENARIO(matrix_game_info);

}  // namespace marl::scenarios
