#pragma once
// Repeated two-player cooperative matrix games (Claus & Boutilier, 1998): agent 0 picks a row,
// agent 1 a column, both receive payoff[row][col] (plus optional Gaussian noise). The climbing
// and penalty games are the classic tests of whether independent learners coordinate on the
// optimal joint action rather than a safer, suboptimal one.

#include <cstdint>
#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/core/env.h"
#include "framework/core/rng.h"

namespace marl::scenarios {

// Each member's initial value is its parameter's default (matrix_game_parameters() binds them).
struct MatrixGameConfig {
  // rows x cols; Claus & Boutilier's climbing game, whose optimum (0, 0) is surrounded by heavy
  // penalties.
  std::vector<std::vector<double>> payoff = {{11, -30, 0}, {-30, 7, 6}, {0, 0, 5}};
  int steps = 1;                            // one-shot games per episode
  double noise_std = 0.0;                   // stddev of Gaussian noise added to the payoff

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

  MatrixGameConfig config_;
  EnvSpec spec_;
  Rng rng_;
  int step_ = 0;
  double best_payoff_ = 0.0;
  double payoff_sum_ = 0.0;
  int optimal_count_ = 0;
  bool terminated_ = false, truncated_ = false;
  StepBuffers buffers_;
};

}  // namespace marl::scenarios
