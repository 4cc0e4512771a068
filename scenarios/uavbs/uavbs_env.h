#pragma once
// The uavbs environment (scenarios/uavbs/MODEL.md, sections 1 and 4-8): M UAV base stations
// around a building serve N indoor users with the dual movement/association action space of the
// seed paper. The physics (geometry, path loss, SINR, MCS, energy) lives in the files beside
// this one and the configuration (UavbsConfig, its parameters) in uavbs_params.h; this file
// composes them into episodes.
//
// Action index per agent (A = 7 + users.max_count): 0 hover, 1 +x, 2 -x, 3 +y, 4 -y, 5 +z,
// 6 -z (one grid step), 7 + i "associate with user slot i".
//
// Observation per agent (eq. 29, length 6 + 3 N_max): [x, y, z] normalised over the agent's own
// region, E_m / E0, t / T, (users served by this agent) / N, then per user slot i:
// clip(SNR_dB / snr_scale, -1, 1) (0 when absent, served or below the sensing threshold), the
// "observed" bit and the "candidate" bit (i in C_m). Two optional blocks follow (beyond the
// paper, off by default): observation.leakage adds N_max entries, per unserved user the feature
// of its largest SNR at any other flying UAV (the interference a request for it would cause
// there); observation.request_history adds 2 N_max bits, per user "another UAV requested it in
// the previous slot" and "this agent requested it without serving since it last served or moved"
// (cleared as well once that covers its whole candidate set).
// state = the M observations concatenated.
//
// Full-information view for the non-learning baselines fitted to uavbs (baselines/: the cbba and
// planner adapters): they dynamic_cast the MultiAgentEnv to UavbsEnv and use the const accessors
// below, which describe the state after the latest reset()/step() and stay valid until the next
// call.

#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/rng.h"
#include "scenarios/uavbs/energy.h"
#include "scenarios/uavbs/geometry.h"
#include "scenarios/uavbs/mcs.h"
#include "scenarios/uavbs/path_loss.h"
#include "scenarios/uavbs/sinr.h"
#include "scenarios/uavbs/uavbs_params.h"

namespace marl::uavbs {

// One association request of a slot, after duplicate removal (the trace's "requests").
struct Request {
  int uav = 0;
  int user = 0;
  double sinr_db = 0.0;
  bool success = false;
};

// One successful association (section 8: the SINR, MCS and rate of every association).
struct Association {
  int slot = 0;  // 0-based slot index
  int uav = 0;
  int user = 0;
  double sinr_db = 0.0;
  int mcs = -1;  // -1: below the table
  double rate_mbps = 0.0;
};

// The unweighted terms of eq. (33) for one agent and slot.
struct RewardTerms {
  double individual = 0.0;  // r_m (or the potential difference)
  double common = 0.0;      // r_c
  double zeta1 = 0.0;       // out-of-region term (reward.zeta1 when incurred, else 0)
  double zeta2 = 0.0;       // wrong-mode term (reward.zeta2 when incurred, else 0)
  double energy = 0.0;      // p_e = energy spent / (P_h * delta_t)
};

class UavbsEnv final : public MultiAgentEnv {
 public:
  // `run_seed` draws the fixed layout (users.layout = "fixed").
  UavbsEnv(UavbsConfig config, std::uint64_t run_seed);

  const EnvSpec& spec() const override { return spec_; }
  StepView reset(std::uint64_t seed) override;
  StepView step(std::span<const int> actions) override;
  EpisodeMetrics metrics() const override;
  // The trace record (scenarios/uavbs/trace.h) of the latest reset() (step_index() == 0) or step().
  std::string trace_record_json() const override;

  // ---- Full-information, read-only view (baselines, traces, tests) -------------------------
  const UavbsConfig& config() const { return config_; }
  const Building& building() const { return config_.building; }
  const ChannelParams& channel_params() const { return config_.channel; }
  double sinr_threshold_db() const { return config_.sinr_threshold_db; }  // Gamma (C3)
  const PathLossModel& path_loss_model() const { return *model_; }
  const std::vector<OperationalRegion>& regions() const { return regions_; }
  int uav_count() const { return uav_count_; }
  int user_count() const { return user_count_; }  // N of the current layout (<= N_max)
  int max_users() const { return config_.max_users; }
  int step_index() const { return step_; }         // slots taken in this episode
  bool terminated() const { return terminated_; }
  bool truncated() const { return truncated_; }

  std::span<const Vec3> uav_positions_m() const { return positions_; }
  std::span<const std::array<int, 3>> uav_grid_indices() const { return grid_index_; }
  std::span<const Vec3> user_positions_m() const { return users_; }
  const UserColumns& user_columns() const { return columns_; }
  std::span<const std::uint8_t> served() const { return served_; }       // per user, 1 = served
  std::span<const int> served_by() const { return served_by_; }          // UAV index or -1
  std::span<const double> energy_j() const { return energy_; }           // remaining per UAV
  std::span<const std::uint8_t> grounded() const { return grounded_; }   // per UAV
  double battery_j() const { return battery_j_; }                        // E0
  double hover_energy_j() const { return costs_.hover_j; }               // P_h * delta_t
  double move_energy_j() const { return costs_.move_j; }
  // Current channel matrices [M x N], row-major (row m = UAV m, stride user_count()).
  std::span<const double> path_loss_db() const { return path_loss_; }
  std::span<const double> received_power_mw() const { return received_mw_; }
  std::span<const double> snr_db() const { return snr_db_; }
  double snr_db(int uav, int user) const { return snr_db_[static_cast<std::size_t>(uav) * user_count_ + user]; }
  ReceivedPowerView received_power_view() const {
    return ReceivedPowerView(received_mw_.data(), uav_count_, user_count_, user_count_);
  }
  double noise_mw() const { return noise_mw_; }
  // Candidate set C_m as a bit per user slot [M x N_max].
  std::span<const std::uint8_t> candidates() const { return candidate_; }
  bool is_candidate(int uav, int user) const {
    return candidate_[static_cast<std::size_t>(uav) * config_.max_users + user] != 0;
  }
  // The masks of the current step [M x A] (as in the StepView).
  std::span<const std::uint8_t> action_masks() const { return buffers_.masks; }
  // Recomputes the candidate sets, masks and observations from the current state, exactly as
  // the end of step() does (for benchmarks; the returned view is the same as the last one).
  StepView refresh_observations() {
    update_candidates_and_masks();
    write_observations();
    return view();
  }
  // Whether the move `action` (1..6) of `uav` stays inside its region.
  bool move_in_region(int uav, int action) const;

  // ---- Records (rollout trace, metrics) ----------------------------------------------------
  // Of the latest step: the joint action, the requests after duplicate removal in UAV order,
  // the users served (ascending), the reward terms and totals per agent.
  std::span<const int> last_actions() const { return last_actions_; }
  std::span<const Request> last_requests() const { return last_requests_; }
  std::span<const int> last_served() const { return last_served_; }
  std::span<const RewardTerms> last_reward_terms() const { return last_terms_; }
  std::span<const float> last_rewards() const { return buffers_.rewards; }
  // Of the whole episode: positions after each slot, flat [slot * M + uav] with slot 0 = after
  // the reset (step_index() + 1 slots), the joint actions per slot [slot * M + uav], and every
  // association in order.
  std::span<const Vec3> trajectory() const { return trajectory_; }
  std::span<const int> action_history() const { return action_history_; }
  std::span<const Association> associations() const { return associations_; }
  std::span<const double> energy_spent_j() const { return spent_; }     // per UAV, this episode
  std::span<const double> total_rewards() const { return total_reward_; }  // per agent, this episode

 private:
  void place_layout(std::uint64_t seed);
  void recompute_row(int uav);
  // Steps 1-3 of a slot for `actions` with UAV `excluded`'s request left out (-1: none): the
  // requests inside C_m, duplicates resolved, in UAV order, with their SINR and success under the
  // association rule. Returns the number of successes. Changes no episode state.
  int resolve_requests(std::span<const int> actions, int excluded, std::vector<Request>& requests);
  // UAV `uav`'s row of failed_requests_ (N_max entries).
  std::uint8_t* failed_requests_of(int uav) {
    return failed_requests_.data() + static_cast<std::size_t>(uav) * config_.max_users;
  }
  // Forgets the UAV's failed requests once they cover `candidates` (its candidate bits, with
  // `candidate_count` set; users marked in `served`, when given, count as covered).
  void forget_failures_covering(int uav, const std::uint8_t* candidates, int candidate_count,
                                const std::uint8_t* served);
  void update_candidates_and_masks();
  void write_observations();
  // observation.user_position, user_floor and neighbour_snr of UAV m, into its observation `obs`.
  void write_entity_features(int m, float* obs);
  double potential(int uav) const;  // max D over the unserved users this UAV observes
  double feature(double snr_db) const;
  StepView view() const;
  // The stages of step(), in order (uavbs_env.cc, MODEL.md section 5.4).
  void charge_wrong_modes(std::span<const int> actions);
  void resolve_slot_requests(std::span<const int> actions);
  void serve_successful_requests();
  void move_and_spend_energy(std::span<const int> actions);
  void assign_rewards();
  void remember_failed_requests(std::span<const int> actions);

  UavbsConfig config_;
  EnvSpec spec_;
  std::unique_ptr<PathLossModel> model_;
  std::vector<OperationalRegion> regions_;
  Layout fixed_layout_;
  int uav_count_ = 0, user_count_ = 0, action_count_ = 0, obs_dim_ = 0;
  double battery_j_ = 0.0, noise_mw_ = 0.0, gamma_db_ = 0.0, sensing_db_ = 0.0, inv_snr_scale_ = 0.0;
  SlotEnergyCosts costs_;

  // Episode state.
  int step_ = 0;
  bool terminated_ = false, truncated_ = false;
  int served_count_ = 0;
  int steps_to_full_ = -1;
  std::vector<Vec3> users_;
  UserColumns columns_;
  std::vector<Vec3> positions_;
  std::vector<std::array<int, 3>> grid_index_;
  std::vector<double> energy_, spent_, total_reward_;
  std::vector<int> active_slots_;
  std::vector<std::uint8_t> grounded_;
  std::vector<std::uint8_t> served_;
  std::vector<int> served_by_, served_per_uav_;
  std::vector<double> path_loss_, received_mw_, snr_db_;
  std::vector<double> neighbour_path_loss_, neighbour_snr_db_;  // observation.neighbour_snr's row scratch (N_max)
  // observation.user_best_point: per UAV and user slot [M x N_max], the grid point of the UAV's
  // region with the user's highest SNR, and that SNR; found at reset (the users do not move).
  std::vector<Vec3> best_point_m_;
  std::vector<double> best_point_snr_db_;
  void find_best_points();
  std::vector<std::uint8_t> candidate_;
  std::vector<int> candidate_count_;

  // Output buffers.
  StepBuffers buffers_;

  // Step scratch and records (reserved at construction; no allocation in step()).
  std::vector<int> last_actions_, last_served_;
  std::vector<Request> last_requests_, counterfactual_requests_;
  std::vector<int> served_without_;
  std::vector<std::uint8_t> failed_requests_;  // [M x N_max]: unsuccessful requests since the UAV last served or moved  // difference reward: successes without each UAV's request
  std::vector<Link> links_;
  std::vector<double> link_sinr_;
  std::vector<int> request_of_user_;
  std::vector<RewardTerms> last_terms_;
  std::vector<std::uint8_t> moved_, served_now_;
  std::vector<double> potential_before_;
  std::vector<Vec3> trajectory_;
  std::vector<int> action_history_;
  std::vector<Association> associations_;
  std::vector<double> served_cumulative_;
};

}  // namespace marl::uavbs
