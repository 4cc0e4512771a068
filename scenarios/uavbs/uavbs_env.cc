#include "scenarios/uavbs/uavbs_env.h"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <limits>

#include "framework/core/error.h"
#include "framework/core/registry.h"

namespace marl::uavbs {

namespace {

constexpr std::array<std::array<int, 3>, kMoveActionCount> kMoveDelta = {{
    {0, 0, 0}, {1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}}};

std::array<int, 3> grid_index_of(const OperationalRegion& region, const Vec3& p) {
  std::array<int, 3> index{};
  for (int axis = 0; axis < 3; ++axis)
    index[axis] = static_cast<int>(std::lround((p[axis] - region.lower_m[axis]) / region.grid_step_m));
  return index;
}

}  // namespace

UavbsEnv::UavbsEnv(UavbsConfig config, std::uint64_t run_seed) : config_(std::move(config)) {
  model_ = make_path_loss_model(config_.building, config_.channel);
  regions_ = operational_regions(config_.building, config_.region, config_.uav_count);
  uav_count_ = config_.uav_count;
  action_count_ = config_.action_count();
  obs_dim_ = config_.obs_dim();
  battery_j_ = config_.battery_j();
  noise_mw_ = dbm_to_mw(config_.channel.noise_dbm);
  gamma_db_ = config_.sinr_threshold_db;
  sensing_db_ = config_.sensing_snr_db;
  inv_snr_scale_ = 1.0 / config_.snr_scale_db;
  SlotEnergyParams slot;
  slot.slot_s = config_.slot_s;
  slot.grid_step_m = config_.region.grid_step_m;
  slot.speed_m_s = config_.speed_mps;
  slot.move_model = config_.move_model;
  costs_ = slot_energy_costs(config_.rotorcraft, slot);

  const bool random_users = config_.file_users_m.empty();
  const bool random_starts = config_.start_positions_m.empty();
  spec_.name = "uavbs";
  spec_.num_agents = uav_count_;
  spec_.obs_dim = obs_dim_;
  spec_.num_actions = action_count_;
  spec_.state_dim = uav_count_ * obs_dim_;
  spec_.horizon = config_.max_steps;
  spec_.seed_dependent = config_.layout == LayoutMode::per_episode && (random_users || random_starts);
  // What the trainer's summary.json says of its evaluation (MODEL.md section 1.2: layouts).
  spec_.evaluation_protocol =
      spec_.seed_dependent
          ? "greedy episodes on evaluation seeds that no training episode uses: generalisation to unseen episodes "
            "(uavbs with users.layout = \"per_episode\": unseen layouts)"
          : "the episodes do not depend on the seed (uavbs with users.layout = \"fixed\": the run's own layout, drawn "
            "from run.seed): greedy episodes on the training environment; confidence across layouts comes from the "
            "training seeds";
  spec_.observation_fields = {
      {"position", 0, 3, "x, y, z normalised to [0, 1] over the agent's region"},
      {"energy", 3, 1, "remaining energy E_m / E0"},
      {"time", 4, 1, "t / T"},
      {"served_by_me", 5, 1, "users this agent has served / N"},
      {"users", 6, 3 * config_.max_users,
       "per user slot: clip(SNR_dB / scale, -1, 1) if observed else 0, observed bit, candidate bit"}};
  if (config_.observe_leakage)
    spec_.observation_fields.push_back({"leakage", config_.leakage_offset(), config_.max_users,
                                        "per user slot: D of its largest SNR at another flying UAV, 0 when served"});
  if (config_.observe_request_history)
    spec_.observation_fields.push_back(
        {"request_history", config_.request_history_offset(), 2 * config_.max_users,
         "per user slot: requested by another UAV in the previous slot; requested by this agent without serving "
         "since it last served or moved"});
  const int Nmax_slots = config_.max_users;
  if (config_.observe_user_position)
    spec_.observation_fields.push_back(
        {"user_position", config_.user_position_offset(), kUserPositionFeatures * Nmax_slots,
         "per user slot: present, served, offset from the UAV (dx, dy, dz) over the building's size"});
  if (config_.observe_user_floor)
    spec_.observation_fields.push_back(
        {"user_floor", config_.user_floor_offset(), Nmax_slots, "per user slot: floor k / (floors - 1)"});
  if (config_.observe_neighbour_snr)
    spec_.observation_fields.push_back(
        {"neighbour_snr", config_.neighbour_snr_offset(), (kMoveActionCount - 1) * Nmax_slots,
         "per user slot: D of its SNR at the grid points +x, -x, +y, -y, +z, -z (0 when served)"});
  if (config_.observe_user_best_point)
    spec_.observation_fields.push_back(
        {"user_best_point", config_.user_best_point_offset(), kUserBestPointFeatures * Nmax_slots,
         "per user slot: offset to the grid point of the UAV's region with its highest SNR, D of that SNR"});
  spec_.action_names.assign(kMoveActionNames.begin(), kMoveActionNames.end());
  for (int i = 0; i < config_.max_users; ++i) spec_.action_names.push_back(fmt::format("associate_{}", i));
  // The user slots are entities (MODEL.md section 4.3), action 7 + i addresses slot i.
  EntitySet users;
  users.name = "users";
  users.max_count = Nmax_slots;
  users.first_action = kMoveActionCount;
  users.features = {{"snr", 6, 3}, {"observed", 7, 3}, {"candidate", 8, 3}};
  if (config_.observe_leakage) users.features.push_back({"leakage", config_.leakage_offset(), 1});
  if (config_.observe_request_history) {
    users.features.push_back({"requested_by_other", config_.request_history_offset(), 1});
    users.features.push_back({"failed_request", config_.request_history_offset() + Nmax_slots, 1});
  }
  if (config_.observe_user_position) {
    users.presence_feature = users.feature_count();
    const int offset = config_.user_position_offset();
    for (const char* name : {"present", "served", "dx", "dy", "dz"})
      users.features.push_back({name, offset + static_cast<int>(users.features.size()) - users.presence_feature,
                                kUserPositionFeatures});
  }
  if (config_.observe_user_floor) users.features.push_back({"floor", config_.user_floor_offset(), 1});
  if (config_.observe_neighbour_snr)
    for (int move = 1; move < kMoveActionCount; ++move)
      users.features.push_back({fmt::format("snr_at_{}", kMoveActionNames[move]),
                                config_.neighbour_snr_offset() + move - 1, kMoveActionCount - 1});
  if (config_.observe_user_best_point) {
    const int first = users.feature_count();
    for (const char* name : {"best_dx", "best_dy", "best_dz", "best_snr"})
      users.features.push_back({name, config_.user_best_point_offset() + users.feature_count() - first,
                                kUserBestPointFeatures});
  }
  spec_.entities = std::move(users);

  // The fixed layout: drawn once from the run seed.
  if (config_.layout == LayoutMode::fixed) {
    Rng rng(derive_seed(run_seed, 0x75617662ULL));
    fixed_layout_ = sample_layout(config_.building, config_.users, regions_, config_.region.start_offset_m, rng);
    if (!random_users) fixed_layout_.users_m = config_.file_users_m;
    if (!random_starts) fixed_layout_.uav_starts_m = config_.start_positions_m;
  }

  const std::size_t M = uav_count_, Nmax = config_.max_users, T = config_.max_steps;
  users_.reserve(Nmax);
  positions_.resize(M);
  grid_index_.resize(M);
  energy_.assign(M, 0.0);
  spent_.assign(M, 0.0);
  total_reward_.assign(M, 0.0);
  active_slots_.assign(M, 0);
  grounded_.assign(M, 0);
  served_.reserve(Nmax);
  served_by_.reserve(Nmax);
  served_per_uav_.assign(M, 0);
  path_loss_.reserve(M * Nmax);
  received_mw_.reserve(M * Nmax);
  snr_db_.reserve(M * Nmax);
  if (config_.observe_neighbour_snr || config_.observe_user_best_point) {
    neighbour_path_loss_.resize(Nmax);
    neighbour_snr_db_.resize(Nmax);
  }
  if (config_.observe_user_best_point) {
    best_point_m_.resize(M * Nmax);
    best_point_snr_db_.resize(M * Nmax);
  }
  candidate_.assign(M * Nmax, 0);
  candidate_count_.assign(M, 0);
  buffers_.resize(spec_);
  buffers_.state.clear();  // the state is the observations (view())
  last_actions_.assign(M, 0);
  last_served_.reserve(M);
  last_requests_.reserve(M);
  counterfactual_requests_.reserve(M);
  served_without_.assign(M, 0);
  failed_requests_.assign(M * Nmax, 0);
  links_.reserve(M);
  link_sinr_.reserve(M);
  request_of_user_.reserve(Nmax);
  last_terms_.assign(M, RewardTerms{});
  moved_.assign(M, 0);
  served_now_.assign(M, 0);
  potential_before_.assign(M, 0.0);
  trajectory_.reserve((T + 1) * M);
  action_history_.reserve(T * M);
  associations_.reserve(Nmax);
  served_cumulative_.reserve(T);
}

bool UavbsEnv::move_in_region(int uav, int action) const {
  const auto& index = grid_index_[uav];
  const auto counts = regions_[uav].grid_counts();
  for (int axis = 0; axis < 3; ++axis) {
    const int target = index[axis] + kMoveDelta[action][axis];
    if (target < 0 || target >= counts[axis]) return false;
  }
  return true;
}

void UavbsEnv::place_layout(std::uint64_t seed) {
  if (config_.layout == LayoutMode::fixed) {
    users_.assign(fixed_layout_.users_m.begin(), fixed_layout_.users_m.end());
    std::copy(fixed_layout_.uav_starts_m.begin(), fixed_layout_.uav_starts_m.end(), positions_.begin());
    return;
  }
  UserLayoutParams users = config_.users;
  if (!config_.count_range.empty()) {
    // Its own stream, so that the layout's draws are those of a fixed count of the same size.
    Rng count_rng(derive_seed(seed, 0x636f756e74ULL));
    const int lo = config_.count_range[0], hi = config_.count_range[1];
    users.count = lo + static_cast<int>(count_rng.uniform_int(static_cast<std::uint64_t>(hi - lo + 1)));
  }
  Rng rng(seed);
  Layout layout = sample_layout(config_.building, users, regions_, config_.region.start_offset_m, rng);
  if (!config_.file_users_m.empty()) layout.users_m = config_.file_users_m;
  if (!config_.start_positions_m.empty()) layout.uav_starts_m = config_.start_positions_m;
  users_.assign(layout.users_m.begin(), layout.users_m.end());
  std::copy(layout.uav_starts_m.begin(), layout.uav_starts_m.end(), positions_.begin());
}

void UavbsEnv::recompute_row(int uav) {
  const std::size_t N = user_count_, offset = static_cast<std::size_t>(uav) * N;
  ChannelRow row;
  row.path_loss_db = std::span<double>(path_loss_).subspan(offset, N);
  row.received_power_mw = std::span<double>(received_mw_).subspan(offset, N);
  row.snr_db = std::span<double>(snr_db_).subspan(offset, N);
  compute_channel_row(*model_, config_.channel, positions_[uav], columns_, row);
}

double UavbsEnv::feature(double snr_db) const {
  return std::clamp(snr_db * inv_snr_scale_, -1.0, 1.0);
}

double UavbsEnv::potential(int uav) const {
  const double* snr = snr_db_.data() + static_cast<std::size_t>(uav) * user_count_;
  double best = -std::numeric_limits<double>::infinity();
  bool any = false;
  const bool every_unserved = config_.potential_users == PotentialUsers::unserved;
  for (int n = 0; n < user_count_; ++n)
    if (!served_[n] && (every_unserved || snr[n] >= sensing_db_)) {
      any = true;
      best = std::max(best, snr[n]);
    }
  return any ? feature(best) : 0.0;
}

void UavbsEnv::forget_failures_covering(int uav, const std::uint8_t* candidates, int candidate_count,
                                        const std::uint8_t* served) {
  std::uint8_t* failed = failed_requests_of(uav);
  bool covers = candidate_count > 0;
  for (int n = 0; n < user_count_ && covers; ++n) covers = !candidates[n] || (served && served[n]) || failed[n];
  if (covers) std::fill(failed, failed + config_.max_users, std::uint8_t{0});
}

void UavbsEnv::update_candidates_and_masks() {
  const int Nmax = config_.max_users, A = action_count_;
  for (int m = 0; m < uav_count_; ++m) {
    std::uint8_t* cand = candidate_.data() + static_cast<std::size_t>(m) * Nmax;
    const double* snr = snr_db_.data() + static_cast<std::size_t>(m) * user_count_;
    // Locals: stores through uint8_t* may alias any member, which would stop vectorisation.
    const int N = user_count_;
    const double gamma = gamma_db_;
    const std::uint8_t* served = served_.data();
    int count = 0;
    if (!grounded_[m]) {
      for (int n = 0; n < N; ++n) {
        const std::uint8_t c = static_cast<std::uint8_t>((served[n] == 0) & (snr[n] >= gamma));
        cand[n] = c;
        count += c;
      }
    } else {
      std::fill(cand, cand + N, std::uint8_t{0});
    }
    candidate_count_[m] = count;
    if (config_.tracks_failed_requests()) {
      // The no-repeat masks must leave a candidate: failed requests that cover the new candidate
      // set are forgotten (step() has done so for the previous set; this catches a set that
      // shrank onto them).
      forget_failures_covering(m, cand, count, nullptr);
    }
  }
  const bool dual = config_.action_space == ActionSpace::dual;
  // all_uavs: association mode only when every flying UAV has a candidate.
  bool every_flying_has_candidate = true;
  for (int m = 0; m < uav_count_; ++m) every_flying_has_candidate &= grounded_[m] || candidate_count_[m] > 0;
  for (int m = 0; m < uav_count_; ++m) {
    const std::uint8_t* cand = candidate_.data() + static_cast<std::size_t>(m) * Nmax;
    std::uint8_t* mask = buffers_.masks.data() + static_cast<std::size_t>(m) * A;
    std::fill(mask, mask + A, std::uint8_t{0});
    if (grounded_[m]) {
      mask[kHover] = 1;
      continue;
    }
    const bool association_mode =
        candidate_count_[m] > 0 && (config_.mode_rule == AssociationModeRule::per_uav || every_flying_has_candidate);
    if (!dual || !association_mode) {
      mask[kHover] = 1;
      for (int a = 1; a < kMoveActionCount; ++a)
        mask[a] = static_cast<std::uint8_t>(!config_.mask_out_of_region || move_in_region(m, a));
    } else if (config_.allow_hover_in_association) {
      mask[kHover] = 1;
    }
    if (dual) {
      if (association_mode) {
        std::copy(cand, cand + user_count_, mask + kMoveActionCount);
        // dual.repeat_failed_requests = false: not the users this UAV failed with since it last
        // served or moved (at least one candidate is left: see the clearing above).
        if (!config_.repeat_failed_requests) {
          const std::uint8_t* failed = failed_requests_of(m);
          for (int n = 0; n < user_count_; ++n) mask[kMoveActionCount + n] &= static_cast<std::uint8_t>(!failed[n]);
        }
      }
    } else {
      std::fill(mask + kMoveActionCount, mask + kMoveActionCount + user_count_, std::uint8_t{1});
    }
  }
}

void UavbsEnv::write_observations() {
  const int Nmax = config_.max_users;
  const float inv_T = 1.0f / static_cast<float>(config_.max_steps);
  const float inv_N = 1.0f / static_cast<float>(user_count_);
  for (int m = 0; m < uav_count_; ++m) {
    float* obs = buffers_.observations.data() + static_cast<std::size_t>(m) * obs_dim_;
    const Vec3 p = regions_[m].normalised(positions_[m]);
    obs[0] = static_cast<float>(p.x());
    obs[1] = static_cast<float>(p.y());
    obs[2] = static_cast<float>(p.z());
    obs[3] = battery_j_ > 0.0 ? static_cast<float>(energy_[m] / battery_j_) : 0.0f;  // E0 = 0: an empty battery
    obs[4] = static_cast<float>(step_) * inv_T;
    obs[5] = static_cast<float>(served_per_uav_[m]) * inv_N;
    const double* snr = snr_db_.data() + static_cast<std::size_t>(m) * user_count_;
    const std::uint8_t* cand = candidate_.data() + static_cast<std::size_t>(m) * Nmax;
    float* users = obs + 6;
    const std::uint8_t* served = served_.data();
    const double sensing = sensing_db_, scale = inv_snr_scale_;
    const int N = user_count_;
    for (int n = 0; n < N; ++n) {  // branch-free
      const double s = snr[n];
      const bool observed = (served[n] == 0) & (s >= sensing);
      const float d = static_cast<float>(std::min(std::max(s * scale, -1.0), 1.0));
      users[3 * n] = observed ? d : 0.0f;
      users[3 * n + 1] = static_cast<float>(observed);
      users[3 * n + 2] = static_cast<float>(cand[n]);
    }
    // Slots beyond N stay 0 (set at reset).
    if (config_.observe_leakage) {
      // The interference a request for user n would cause at the other UAVs is its received
      // power there (eq. 17's interference term), so the largest such SNR bounds it.
      float* leakage = obs + config_.leakage_offset();
      for (int n = 0; n < N; ++n) {
        double largest = -std::numeric_limits<double>::infinity();
        for (int k = 0; k < uav_count_; ++k)
          if (k != m && !grounded_[k]) largest = std::max(largest, snr_db_[static_cast<std::size_t>(k) * N + n]);
        leakage[n] = served[n] || largest == -std::numeric_limits<double>::infinity()
                         ? 0.0f
                         : static_cast<float>(std::min(std::max(largest * scale, -1.0), 1.0));
      }
    }
    if (config_.observe_request_history) {
      float* others_requested = obs + config_.request_history_offset();
      float* own_failed = others_requested + Nmax;
      std::fill(others_requested, others_requested + 2 * Nmax, 0.0f);
      if (step_ > 0) {
        for (int k = 0; k < uav_count_; ++k) {
          const int user = last_actions_[k] - kMoveActionCount;
          if (k != m && user >= 0 && user < N) others_requested[user] = 1.0f;
        }
      }
      const std::uint8_t* failed = failed_requests_of(m);
      for (int n = 0; n < N; ++n) own_failed[n] = static_cast<float>(failed[n]);
    }
    write_entity_features(m, obs);
  }
}

void UavbsEnv::find_best_points() {
  // Every grid point of each UAV's region (eq. 15 there): for each user, the point with the
  // highest SNR (ties: the first in index order).
  const int N = user_count_, Nmax = config_.max_users;
  ChannelRow row;
  row.path_loss_db = std::span<double>(neighbour_path_loss_).first(N);
  row.snr_db = std::span<double>(neighbour_snr_db_).first(N);
  for (int m = 0; m < uav_count_; ++m) {
    double* best = best_point_snr_db_.data() + static_cast<std::size_t>(m) * Nmax;
    Vec3* where = best_point_m_.data() + static_cast<std::size_t>(m) * Nmax;
    std::fill(best, best + N, -std::numeric_limits<double>::infinity());
    const OperationalRegion& region = regions_[m];
    const auto counts = region.grid_counts();
    for (int i = 0; i < counts[0]; ++i)
      for (int j = 0; j < counts[1]; ++j)
        for (int k = 0; k < counts[2]; ++k) {
          const Vec3 point = region.grid_point({i, j, k});
          compute_channel_row(*model_, config_.channel, point, columns_, row);
          for (int n = 0; n < N; ++n)
            if (neighbour_snr_db_[n] > best[n]) {
              best[n] = neighbour_snr_db_[n];
              where[n] = point;
            }
        }
  }
}

void UavbsEnv::write_entity_features(int m, float* obs) {
  const int N = user_count_;
  const std::uint8_t* served = served_.data();
  if (config_.observe_user_position) {
    float* slot = obs + config_.user_position_offset();
    const Vec3& uav = positions_[m];
    const Vec3& size = config_.building.size_m;
    for (int n = 0; n < N; ++n, slot += kUserPositionFeatures) {
      slot[0] = 1.0f;
      slot[1] = static_cast<float>(served[n]);
      for (int axis = 0; axis < 3; ++axis) slot[2 + axis] = static_cast<float>((users_[n][axis] - uav[axis]) / size[axis]);
    }
  }
  if (config_.observe_user_floor) {
    float* floor = obs + config_.user_floor_offset();
    const double top = std::max(1, config_.building.floors - 1);
    const std::span<const double> floor_index = columns_.floor_index();
    for (int n = 0; n < N; ++n) floor[n] = static_cast<float>(floor_index[n] / top);
  }
  if (config_.observe_neighbour_snr) {
    // The SNR the UAV would see from each neighbouring grid point (eq. 15 there), whether or not
    // the move is allowed: which way a user's link gets better.
    constexpr int kNeighbours = kMoveActionCount - 1;
    float* neighbour = obs + config_.neighbour_snr_offset();
    ChannelRow row;
    row.path_loss_db = std::span<double>(neighbour_path_loss_).first(N);
    row.snr_db = std::span<double>(neighbour_snr_db_).first(N);
    for (int move = 1; move < kMoveActionCount; ++move) {
      Vec3 point = positions_[m];
      for (int axis = 0; axis < 3; ++axis) point[axis] += kMoveDelta[move][axis] * config_.region.grid_step_m;
      compute_channel_row(*model_, config_.channel, point, columns_, row);
      for (int n = 0; n < N; ++n)
        neighbour[kNeighbours * n + move - 1] = served[n] ? 0.0f : static_cast<float>(feature(neighbour_snr_db_[n]));
    }
  }
  if (config_.observe_user_best_point) {
    float* slot = obs + config_.user_best_point_offset();
    const Vec3& uav = positions_[m];
    const Vec3& size = config_.building.size_m;
    const std::size_t row_start = static_cast<std::size_t>(m) * config_.max_users;
    for (int n = 0; n < N; ++n, slot += kUserBestPointFeatures) {
      if (served[n]) {
        std::fill(slot, slot + kUserBestPointFeatures, 0.0f);
        continue;
      }
      const Vec3& point = best_point_m_[row_start + n];
      for (int axis = 0; axis < 3; ++axis) slot[axis] = static_cast<float>((point[axis] - uav[axis]) / size[axis]);
      slot[3] = static_cast<float>(feature(best_point_snr_db_[row_start + n]));
    }
  }
}

StepView UavbsEnv::view() const {
  StepView view = buffers_.view(step_, terminated_, truncated_);
  view.state = buffers_.observations;  // the state is the concatenation of the observations
  return view;
}

StepView UavbsEnv::reset(std::uint64_t seed) {
  place_layout(seed);
  user_count_ = static_cast<int>(users_.size());
  columns_.assign(config_.building, users_);
  const std::size_t M = uav_count_, N = user_count_;
  for (std::size_t m = 0; m < M; ++m) grid_index_[m] = grid_index_of(regions_[m], positions_[m]);
  step_ = 0;
  terminated_ = truncated_ = false;
  served_count_ = 0;
  steps_to_full_ = -1;
  std::fill(energy_.begin(), energy_.end(), battery_j_);
  std::fill(spent_.begin(), spent_.end(), 0.0);
  std::fill(total_reward_.begin(), total_reward_.end(), 0.0);
  std::fill(active_slots_.begin(), active_slots_.end(), 0);
  // A UAV without energy (uav.battery_mah = 0) is grounded from the first slot.
  for (std::size_t m = 0; m < M; ++m) grounded_[m] = static_cast<std::uint8_t>(energy_[m] <= 0.0);
  std::fill(served_per_uav_.begin(), served_per_uav_.end(), 0);
  served_.assign(N, 0);
  served_by_.assign(N, -1);
  request_of_user_.assign(N, -1);
  path_loss_.assign(M * N, 0.0);
  received_mw_.assign(M * N, 0.0);
  snr_db_.assign(M * N, 0.0);
  std::fill(candidate_.begin(), candidate_.end(), std::uint8_t{0});
  std::fill(failed_requests_.begin(), failed_requests_.end(), std::uint8_t{0});
  std::fill(buffers_.observations.begin(), buffers_.observations.end(), 0.0f);
  std::fill(buffers_.rewards.begin(), buffers_.rewards.end(), 0.0f);
  std::fill(last_actions_.begin(), last_actions_.end(), 0);
  std::fill(last_terms_.begin(), last_terms_.end(), RewardTerms{});
  last_served_.clear();
  last_requests_.clear();
  trajectory_.clear();
  action_history_.clear();
  associations_.clear();
  served_cumulative_.clear();
  for (int m = 0; m < uav_count_; ++m) recompute_row(m);
  if (config_.observe_user_best_point) find_best_points();
  trajectory_.insert(trajectory_.end(), positions_.begin(), positions_.end());
  update_candidates_and_masks();
  write_observations();
  return view();
}

int UavbsEnv::resolve_requests(std::span<const int> actions, int excluded, std::vector<Request>& requests) {
  // 1. Requests at the current positions; requests outside C_m (flat space) are dropped.
  // Duplicates: the higher SNR keeps the request (ties: lower index).
  requests.clear();
  for (int m = 0; m < uav_count_; ++m) {
    const int action = actions[m];
    if (m == excluded || action < kMoveActionCount) continue;
    const int user = action - kMoveActionCount;
    if (!is_candidate(m, user)) continue;
    const int other = request_of_user_[user];
    if (other >= 0) {
      Request& kept = requests[other];
      if (snr_db(m, user) > snr_db(kept.uav, user)) kept.uav = m;  // ties keep the lower index
      continue;
    }
    request_of_user_[user] = static_cast<int>(requests.size());
    requests.push_back({m, user, 0.0, false});
  }
  for (const Request& request : requests) request_of_user_[request.user] = -1;
  // Requests in UAV order (duplicate resolution may have moved one to a later UAV).
  std::sort(requests.begin(), requests.end(), [](const Request& a, const Request& b) { return a.uav < b.uav; });

  // 2-3. SINR of each remaining request with the others as interferers (eq. 17); the rule.
  const std::size_t L = requests.size();
  links_.resize(L);
  link_sinr_.resize(L);
  for (std::size_t i = 0; i < L; ++i) links_[i] = {requests[i].uav, requests[i].user};
  if (L > 0) link_sinr_db(received_power_view(), links_, noise_mw_, link_sinr_);
  bool all_feasible = true;
  for (std::size_t i = 0; i < L; ++i) {
    requests[i].sinr_db = link_sinr_[i];
    all_feasible &= link_sinr_[i] >= gamma_db_;
  }
  int successes = 0;
  for (Request& request : requests) {
    request.success = config_.association == AssociationRule::joint ? all_feasible : request.sinr_db >= gamma_db_;
    successes += request.success;
  }
  return successes;
}

// One slot (MODEL.md section 5.4), stage by stage.
StepView UavbsEnv::step(std::span<const int> actions) {
  if (terminated_ || truncated_) throw Error("uavbs: step() after the episode ended; call reset()");
  check_joint_action(spec_, buffers_.masks, actions, step_);
  std::copy(actions.begin(), actions.end(), last_actions_.begin());
  action_history_.insert(action_history_.end(), actions.begin(), actions.end());
  if (config_.shaping == RewardShaping::potential)
    for (int m = 0; m < uav_count_; ++m) potential_before_[m] = potential(m);

  charge_wrong_modes(actions);
  resolve_slot_requests(actions);
  serve_successful_requests();
  move_and_spend_energy(actions);

  ++step_;
  terminated_ = served_count_ == user_count_;
  truncated_ = !terminated_ && step_ >= config_.max_steps;
  if (terminated_ && steps_to_full_ < 0) steps_to_full_ = step_;

  assign_rewards();
  if (config_.tracks_failed_requests()) remember_failed_requests(actions);
  served_cumulative_.push_back(static_cast<double>(served_count_));
  trajectory_.insert(trajectory_.end(), positions_.begin(), positions_.end());
  update_candidates_and_masks();
  write_observations();
  return view();
}

// 1. The wrong mode costs zeta2 (flat space: a movement while C_m is non-empty, or a request
// outside C_m, which is dropped). Starts the slot's reward terms.
void UavbsEnv::charge_wrong_modes(std::span<const int> actions) {
  const bool flat = config_.action_space == ActionSpace::flat;
  for (int m = 0; m < uav_count_; ++m) {
    RewardTerms& terms = last_terms_[m];
    terms = RewardTerms{};
    served_now_[m] = 0;
    const int action = actions[m];
    const bool wrong_request = action >= kMoveActionCount && !is_candidate(m, action - kMoveActionCount);
    if (wrong_request || (flat && action < kMoveActionCount && candidate_count_[m] > 0)) terms.zeta2 = config_.zeta2;
  }
}

// 1-3. Requests, their SINR and the association rule (last_requests_), and the difference
// reward's counterfactual: the same slot without UAV m's request (a UAV that does not request
// changes nothing).
void UavbsEnv::resolve_slot_requests(std::span<const int> actions) {
  const int served_now = resolve_requests(actions, -1, last_requests_);
  if (config_.common_reward == CommonReward::difference)
    for (int m = 0; m < uav_count_; ++m)
      served_without_[m] = actions[m] >= kMoveActionCount ? resolve_requests(actions, m, counterfactual_requests_)
                                                          : served_now;
}

// 4. Serve the successful requests: each UAV's individual term is the feature of the user it
// served (eq. 31), and the association is recorded with its MCS and rate.
void UavbsEnv::serve_successful_requests() {
  last_served_.clear();
  for (std::size_t i = 0; i < last_requests_.size(); ++i) {
    Request& request = last_requests_[i];
    if (!request.success) continue;
    served_[request.user] = 1;
    served_by_[request.user] = request.uav;
    ++served_per_uav_[request.uav];
    served_now_[request.uav] = 1;
    ++served_count_;
    last_served_.push_back(request.user);
    last_terms_[request.uav].individual = feature(snr_db(request.uav, request.user));
    const McsEntry* mcs = mcs_for_sinr(request.sinr_db);
    associations_.push_back({step_, request.uav, request.user, request.sinr_db, mcs ? mcs->index : -1,
                             data_rate_bps(mcs, config_.channel.bandwidth_mhz * 1e6) * 1e-6});
  }
  std::sort(last_served_.begin(), last_served_.end());
}

// 5. Moves (a move out of the region stays and costs zeta1, charged as hovering), then the
// slot's energy (eq. 20); an empty battery grounds the UAV.
void UavbsEnv::move_and_spend_energy(std::span<const int> actions) {
  for (int m = 0; m < uav_count_; ++m) {
    moved_[m] = 0;
    const int action = actions[m];
    if (action >= 1 && action < kMoveActionCount) {
      if (move_in_region(m, action)) {
        for (int axis = 0; axis < 3; ++axis) grid_index_[m][axis] += kMoveDelta[action][axis];
        positions_[m] = regions_[m].grid_point(grid_index_[m]);
        moved_[m] = 1;
      } else {
        last_terms_[m].zeta1 = config_.zeta1;  // stays where it is, charged as hovering
      }
    }
    if (!grounded_[m]) {
      ++active_slots_[m];
      const EnergyCharge charge = charge_energy(energy_[m], moved_[m] ? costs_.move_j : costs_.hover_j);
      energy_[m] = charge.remaining_j;
      spent_[m] += charge.spent_j;
      last_terms_[m].energy = charge.spent_j / costs_.hover_j;
      if (charge.remaining_j <= 0.0) grounded_[m] = 1;
    }
    if (moved_[m]) recompute_row(m);
  }
}

// 6. Rewards (eqs. 31-33), after the moves: the individual term of a UAV that served nothing is
// its potential (or the change in it), the common term the slot's count (or its difference).
void UavbsEnv::assign_rewards() {
  const bool potential_shaping = config_.shaping == RewardShaping::potential;
  const double common = static_cast<double>(last_served_.size());
  const auto& w = config_.w;
  for (int m = 0; m < uav_count_; ++m) {
    RewardTerms& terms = last_terms_[m];
    if (!served_now_[m])
      terms.individual = potential_shaping ? config_.gamma * potential(m) - potential_before_[m] : potential(m);
    terms.common = config_.common_reward == CommonReward::team ? common : common - served_without_[m];
    const double reward = w[0] * terms.individual + w[1] * terms.common - w[2] * terms.zeta1 - w[3] * terms.zeta2 -
                          w[4] * terms.energy - config_.time_penalty;
    buffers_.rewards[m] = static_cast<float>(reward);
    total_reward_[m] += reward;
  }
}

// 7. The requests each UAV made without serving since it last served or moved (the request
// history and the no-repeat masks), forgotten once they cover the slot's candidate set (the
// users it could have asked for).
void UavbsEnv::remember_failed_requests(std::span<const int> actions) {
  const int Nmax = config_.max_users;
  for (int m = 0; m < uav_count_; ++m) {
    std::uint8_t* failed = failed_requests_of(m);
    const int user = actions[m] - kMoveActionCount;
    if (served_now_[m] || moved_[m]) std::fill(failed, failed + Nmax, std::uint8_t{0});
    else if (user >= 0 && user < user_count_) failed[user] = 1;
    forget_failures_covering(m, candidate_.data() + static_cast<std::size_t>(m) * Nmax, candidate_count_[m],
                             served_.data());
  }
}

EpisodeMetrics UavbsEnv::metrics() const {
  EpisodeMetrics metrics;
  auto& s = metrics.scalars;
  const double N = std::max(user_count_, 1);
  s["served"] = served_count_;
  s["connection_ratio"] = served_count_ / N;
  s["steps_to_full"] = steps_to_full_ > 0 ? steps_to_full_ : std::numeric_limits<double>::quiet_NaN();
  // 1 when every user was served: its mean over episodes is the success rate of steps_to_full.
  s["full_association"] = served_count_ == user_count_ ? 1.0 : 0.0;
  s["steps"] = step_;
  // Link quality of the associations made (section 8); NaN when there were none.
  double sinr_sum = 0.0, rate_sum = 0.0;
  for (const Association& a : associations_) {
    sinr_sum += a.sinr_db;
    rate_sum += a.rate_mbps;
  }
  const double associations = static_cast<double>(associations_.size());
  s["association_sinr_db_mean"] = associations > 0 ? sinr_sum / associations : std::numeric_limits<double>::quiet_NaN();
  s["association_rate_mbps_mean"] = associations > 0 ? rate_sum / associations : std::numeric_limits<double>::quiet_NaN();
  const double window_s = config_.max_steps * config_.slot_s;
  double energy_total = 0.0, power_sum = 0.0, active_sum = 0.0, reward_sum = 0.0;
  for (int m = 0; m < uav_count_; ++m) {
    const double power = spent_[m] / window_s;
    const double active = active_slots_[m] > 0 ? spent_[m] / (active_slots_[m] * config_.slot_s) : 0.0;
    s[fmt::format("energy_j_uav{}", m)] = spent_[m];
    s[fmt::format("avg_power_w_uav{}", m)] = power;
    s[fmt::format("avg_power_active_w_uav{}", m)] = active;
    s[fmt::format("reward_total_agent{}", m)] = total_reward_[m];
    s[fmt::format("served_by_uav{}", m)] = served_per_uav_[m];
    energy_total += spent_[m];
    power_sum += power;
    active_sum += active;
    reward_sum += total_reward_[m];
  }
  s["energy_total_j"] = energy_total;
  s["avg_power_w"] = power_sum / uav_count_;
  s["avg_power_active_w"] = active_sum / uav_count_;
  s["reward_total_mean"] = reward_sum / uav_count_;
  metrics.series["served_cumulative"] = served_cumulative_;
  return metrics;
}

// ---------------------------------------------------------------------------------------------
// Registration

namespace {

ScenarioInfo uavbs_info() {
  ScenarioInfo info;
  info.name = "uavbs";
  info.description =
      "UAV base stations serving indoor users: floor-aware channel, joint SINR association, dual "
      "movement/association actions (scenarios/uavbs/MODEL.md)";
  info.params = uavbs_schema();
  info.make = [](const config::Params& params, std::uint64_t seed) -> std::unique_ptr<MultiAgentEnv> {
    return std::make_unique<UavbsEnv>(UavbsConfig::from_params(params), seed);
  };
  // `marl report`: the paper's tables and figure axes, one column per SINR threshold.
  info.report.tables = {
      {"Converged average total reward (Table VI)", {"total_reward", "return"}, 1.0, 2},
      {"Connection percentage (Table VII)", {"connection_ratio"}, 100.0, 1},
      {"Steps to full association (Fig. 11)", {"steps_to_full"}, 1.0, 1},
      {"Episodes reaching full association, % (Fig. 11)", {"full_association"}, 100.0, 1},
      {"Average power, W (Fig. 12)", {"avg_power_w"}, 1.0, 1},
  };
  info.report.column_axes = {"scenario.channel.sinr_threshold_db"};
  info.report.column_unit = "dB";
  info.report.inference_title = "Inference cost per joint greedy act (Table VIII)";
  // `marl report --aggregate`: an episode ends once every user is served, so its length
  // ("steps") is the slots to full association, the horizon where it never is; random scores 0
  // and the planner 1, each on the run's own layout (paper protocol: the layout follows
  // run.seed). The connection ratio as it is.
  info.report.scores = {
      {"slots to full association", "steps", "random", 0.0, "planner", 1.0, true},
      {"connection ratio", "connection_ratio", "", 0.0, "", 1.0, false},
  };
  return info;
}

}  // namespace

MARL_REGISTER_SCENARIO(uavbs_info);

}  // namespace marl::uavbs
