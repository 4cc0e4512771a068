#pragma once
// Repeated two-player cooperative matrix games (Claus & Boutilier, 1998): agent 0 picks a row,
// agent 1 a column, both receive payoff[row][col] (plus optional Gaussian noise). The climbing
// and penalty games are the classic tests of whether independent learners coordinate on the
// optimal joint action rather than a safer, suboptimal one. With other_games the episode opens
// with a choice of game, which makes the two-step game of QMIX (value decomposition's test of
// whether a mixer can represent a non-additive joint value).

#include <cstdint>
#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/core/env.h"
#include "framework/core/rng.h"

namespace marl::scenarios {

// One more payoff table of a game that opens with a choice step ([[scenario.other_games]]).
struct MatrixGameTable {
  std::vector<std::vector<double>> payoff;
};

// Each member's initial value is its parameter's default (matrix_game_parameters() binds them).
struct MatrixGameConfig {
  // rows x cols; Claus & Boutilier's climbing game, whose optimum (0, 0) is surrounded by heavy
  // penalties.
  std::vector<std::vector<double>> payoff = {{11, -30, 0}, {-30, 7, 6}, {0, 0, 5}};
  int steps = 1;                            // one-shot games per episode
  double noise_std = 0.0;                   // stddev of Gaussian noise added to the payoff
  // Whether the last step ends the episode in a terminal state (learners do not bootstrap past
  // it: a finite game) or the horizon truncates a repeated game (the default).
  bool terminal = false;
  // Empty: the game is `payoff`, repeated. Else each episode opens with a choice step (no
  // payoff) in which agent 0's action picks the table played afterwards: 0 is `payoff`, k the
  // k-th of these. With payoff = [[7, 7], [7, 7]] and one other game [[0, 1], [1, 8]] this is the
  // two-step game of the QMIX paper (Rashid et al., 2018, Section 6.1).
  std::vector<MatrixGameTable> other_games;

  // The table of game g (0: payoff, k: other_games[k - 1]).
  const std::vector<std::vector<double>>& table(int game) const {
    return game == 0 ? payoff : other_games[static_cast<std::size_t>(game - 1)].payoff;
  }
  int game_count() const { return 1 + static_cast<int>(other_games.size()); }

  static MatrixGameConfig from_params(const config::Params& params);
};

const config::BoundSchema<MatrixGameConfig>& matrix_game_parameters();
const config::Schema& matrix_game_schema();

class MatrixGame final : public MultiAgentEnv {
 public:
  explicit MatrixGame(MatrixGameConfig config);

  const EnvSpec& spec() const override { return spec_; }
  StepView reset(std::uint64_t seed) override;
  StepView step(std::span<const int> actions) override;
  EpisodeMetrics metrics() const override;

 private:
  StepView view() const;
  void write_observations();
  void write_masks();
  bool choosing() const { return config_.game_count() > 1 && step_ == 0; }

  MatrixGameConfig config_;
  EnvSpec spec_;
  Rng rng_;
  int step_ = 0;
  int game_ = 0;  // the table being played
  int plays_ = 0;  // steps that paid (all but the choice step)
  double best_payoff_ = 0.0;
  double payoff_sum_ = 0.0;
  int optimal_count_ = 0;
  bool terminated_ = false, truncated_ = false;
  StepBuffers buffers_;
};

}  // namespace marl::scenarios
