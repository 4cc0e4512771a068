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
    s.bind("terminal", &C::terminal,
           "the last step ends the episode in a terminal state (a finite game: no bootstrapping past it) instead of "
           "the horizon truncating a repeated game");
    static const config::BoundSchema<MatrixGameTable> table = [] {
      config::BoundSchema<MatrixGameTable> t;
      t.bind("payoff", &MatrixGameTable::payoff, "payoff[row][col] of this game");
      return t;
    }();
    s.bind_table_list("other_games", &C::other_games, table,
                      "more games ([[scenario.other_games]] payoff = ...): each episode then opens with a choice step, "
                      "paid nothing, in which agent 0's action picks the game played for `steps` steps (0: payoff, k: "
                      "the k-th other game); the QMIX paper's two-step game is configs/matrix_game/two_step.toml");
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
  for (int game = 0; game < config.game_count(); ++game) {
    const std::string key = game == 0 ? "payoff" : "other_games";
    const std::string which = game == 0 ? "" : fmt::format("game {}: ", game);
    const auto& payoff = config.table(game);
    if (payoff.empty()) params.fail(key, which + "needs at least one row");
    for (const auto& row : payoff)
      if (row.size() != payoff.front().size() || row.empty())
        params.fail(key, which + "every row needs the same, non-zero number of columns");
  }
  return config;
}

MatrixGame::MatrixGame(MatrixGameConfig config) : config_(std::move(config)) {
  const int games = config_.game_count();
  int num_actions = games > 1 ? games : 1;
  best_payoff_ = config_.payoff[0][0];
  for (int game = 0; game < games; ++game) {
    const auto& payoff = config_.table(game);
    num_actions = std::max({num_actions, static_cast<int>(payoff.size()), static_cast<int>(payoff.front().size())});
    for (const auto& row : payoff)
      for (double p : row) best_payoff_ = std::max(best_payoff_, p);
  }
  spec_.name = "matrix_game";
  spec_.num_agents = 2;
  spec_.num_actions = num_actions;
  spec_.observation_fields = {{"bias", 0, 1, "constant 1"}, {"time", 1, 1, "step / horizon"}};
  // With a choice step, every agent sees which stage it is in (the choice, or the game chosen),
  // and so does the global state a mixer or a centralised critic reads.
  spec_.obs_dim = games > 1 ? 2 + 1 + games : 2;
  spec_.state_dim = games > 1 ? 1 + games : 0;
  if (games > 1) spec_.observation_fields.push_back({"stage", 2, 1 + games, "one-hot: the choice step, then game 0, 1, ..."});
  spec_.horizon = config_.steps + (games > 1 ? 1 : 0);
  spec_.seed_dependent = config_.noise_std > 0;
  buffers_.resize(spec_);
  write_masks();
}

void MatrixGame::write_masks() {
  // A non-square game masks the extra actions of the agent with fewer choices; in the choice
  // step agent 0 picks among the games and agent 1's (ignored) action ranges over game 0's columns.
  const auto& payoff = config_.table(game_);
  const int rows = choosing() ? config_.game_count() : static_cast<int>(payoff.size());
  const int cols = static_cast<int>(choosing() ? config_.payoff.front().size() : payoff.front().size());
  for (int a = 0; a < spec_.num_actions; ++a) {
    buffers_.masks[a] = a < rows;
    buffers_.masks[spec_.num_actions + a] = a < cols;
  }
}

void MatrixGame::write_observations() {
  const int games = config_.game_count();
  const int width = spec_.obs_dim;
  const int stage = choosing() ? 0 : 1 + game_;
  for (int agent = 0; agent < 2; ++agent) {
    float* row = buffers_.observations.data() + agent * width;
    row[0] = 1.0f;
    row[1] = static_cast<float>(step_) / static_cast<float>(spec_.horizon);
    if (games > 1)
      for (int k = 0; k <= games; ++k) row[2 + k] = k == stage ? 1.0f : 0.0f;
  }
  for (int k = 0; k < spec_.state_dim; ++k) buffers_.state[k] = k == stage ? 1.0f : 0.0f;
}

StepView MatrixGame::view() const { return buffers_.view(step_, terminated_, truncated_); }

StepView MatrixGame::reset(std::uint64_t seed) {
  rng_.seed(seed);
  step_ = 0;
  game_ = 0;
  plays_ = 0;
  payoff_sum_ = 0.0;
  optimal_count_ = 0;
  terminated_ = truncated_ = false;
  std::fill(buffers_.rewards.begin(), buffers_.rewards.end(), 0.0f);
  write_masks();
  write_observations();
  return view();
}

StepView MatrixGame::step(std::span<const int> actions) {
  if (terminated_ || truncated_) throw Error("matrix_game: step() after the episode ended; call reset()");
  check_joint_action(spec_, buffers_.masks, actions, step_);
  if (choosing()) {
    game_ = actions[0];
    buffers_.rewards[0] = buffers_.rewards[1] = 0.0f;
  } else {
    const double payoff = config_.table(game_)[actions[0]][actions[1]];
    const double reward = payoff + (config_.noise_std > 0 ? rng_.normal(0.0, config_.noise_std) : 0.0);
    buffers_.rewards[0] = buffers_.rewards[1] = static_cast<float>(reward);
    payoff_sum_ += payoff;
    optimal_count_ += payoff == best_payoff_;
    ++plays_;
  }
  ++step_;
  const bool last = step_ >= spec_.horizon;
  terminated_ = last && config_.terminal;
  truncated_ = last && !config_.terminal;
  write_masks();
  write_observations();
  return view();
}

EpisodeMetrics MatrixGame::metrics() const {
  EpisodeMetrics metrics;
  const double plays = std::max(plays_, 1);
  metrics.scalars["payoff_mean"] = payoff_sum_ / plays;
  metrics.scalars["optimal_rate"] = optimal_count_ / plays;
  if (config_.game_count() > 1) metrics.scalars["game"] = game_;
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
  // `marl report --aggregate`: the share of plays at the game's optimum (1: always the best
  // joint action), comparable across games whose payoffs differ in scale.
  info.report.scores = {{"plays at the optimum", "optimal_rate", "", 0.0, "", 1.0, false}};
  return info;
}

}  // namespace

MARL_REGISTER_SCENARIO(matrix_game_info);

}  // namespace marl::scenarios
