// CBBA on uavbs, as the seed paper describes its CBBA baseline. Each slot, CBBA (bundle size 1:
// at most one user per UAV per slot) runs over the UAVs' communication graph with the unserved
// users as tasks; UAV m's score for user n is the linear SINR it would achieve on link (m, n)
// with the other UAVs that have candidates transmitting to their own best users (only users in
// its candidate set C_m are bid on). The assigned links are then checked together under the
// joint SINR rule, dropping the weakest while any falls below the threshold; the UAVs left keep
// their request. A UAV without a user, or whose user would fall below the threshold, moves one
// grid step toward the position of its region that maximises its best achievable SNR to an
// unserved user, where the mask allows a move (else it hovers where allowed); where the dual
// space forces a request instead, it requests a user the accepted links tolerate, else one
// another UAV requests with a higher SNR (the scenario drops such a duplicate, so it adds no
// interference), else one another UAV requests that it can take over without breaking the
// accepted links, else its own user, else its best candidate.
// The scores use the full-information view the paper grants CBBA (the channel to every user).

#include <algorithm>
#include <cmath>
#include <limits>

#include "algorithms/cbba/cbba.h"
#include "algorithms/cbba/cbba_params.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "scenarios/uavbs/baselines/region_snr_table.h"
#include "scenarios/uavbs/uavbs_env.h"

namespace marl::uavbs::baselines {
namespace {

class UavbsCbba final : public Learner {
 public:
  UavbsCbba(const EnvSpec& spec, const config::Params& params)
      : spec_(spec), params_(cbba::cbba_parameters().make(params)) {}

  void attach(const MultiAgentEnv& env) override {
    env_ = dynamic_cast<const uavbs::UavbsEnv*>(&env);
    if (!env_) throw Error("cbba: the uavbs adapter needs the uavbs scenario, got '" + env.spec().name + "'");
  }

  void act(const StepView& view, ActMode, Rng&, std::span<int> actions) override {
    if (!env_) throw Error("cbba: act() before attach()");
    if (!table_.built_for(*env_)) table_.build(*env_);
    const int M = env_->uav_count(), N = env_->user_count();
    const double threshold = env_->sinr_threshold_db();
    const auto received = env_->received_power_view();
    // Each UAV's best candidate (the interference the others assume of it).
    std::vector<int> best(M, -1);
    for (int m = 0; m < M; ++m)
      for (int n = 0; n < N; ++n)
        if (env_->is_candidate(m, n) && (best[m] < 0 || env_->snr_db(m, n) > env_->snr_db(m, best[m]))) best[m] = n;
    std::vector<uavbs::Link> links;
    const cbba::PathScore score = [&](int m, std::span<const int> path) -> double {
      if (path.empty()) return 0.0;
      const int user = path[0];
      if (path.size() > 1 || !env_->is_candidate(m, user)) return 0.0;
      links.assign(1, {m, user});
      for (int k = 0; k < M; ++k)
        if (k != m && best[k] >= 0 && best[k] != user) links.push_back({k, best[k]});
      return uavbs::link_sinr_linear(received, links, 0, env_->noise_mw());
    };
    cbba::Options options;
    options.bundle_size = 1;
    options.max_rounds = params_.max_rounds;
    options.warp_bids = params_.warp_bids;
    last_ = cbba::solve(M, N, score, cbba::CommGraph::make(params_.graph, M), options);

    // The assigned links that the joint SINR rule accepts together: drop the weakest link while
    // any falls below the threshold.
    std::vector<int> assigned(M, -1);
    for (int m = 0; m < M; ++m)
      if (!last_.bundles[m].empty()) assigned[m] = last_.bundles[m][0];
    std::vector<uavbs::Link> kept;
    for (int m = 0; m < M; ++m)
      if (assigned[m] >= 0) kept.push_back({m, assigned[m]});
    while (!kept.empty()) {
      const auto sinr = joint_sinr_db(*env_, kept);
      const auto weakest = std::min_element(sinr.begin(), sinr.end()) - sinr.begin();
      if (sinr[weakest] >= threshold) break;
      kept.erase(kept.begin() + weakest);
    }
    std::vector<int> request(M, -1);
    for (const auto& link : kept) request[link.uav] = link.user;

    auto associate = [&](int user) { return uavbs::kMoveActionCount + user; };
    for (int m = 0; m < M; ++m) {
      const auto mask = view.mask(m);
      if (request[m] >= 0 && mask[associate(request[m])]) {
        actions[m] = associate(request[m]);
        continue;
      }
      const int move = step_toward(env_->uav_grid_indices()[m], table_.best_snr_point(*env_, m));
      if (move != uavbs::kHover && mask[move]) {
        actions[m] = move;
        continue;
      }
      if (mask[uavbs::kHover]) {
        actions[m] = uavbs::kHover;
        continue;
      }
      actions[m] = associate(forced_request(m, mask, assigned, kept, threshold));
    }
  }

  // The dual space forces UAV m to request a user: one that the accepted links tolerate (the
  // highest SINR), else one the scenario drops as a duplicate (another UAV requests it with a
  // higher SNR), else an accepted user it can take over, else its CBBA user, else its best
  // candidate, else any legal one.
  int forced_request(int m, std::span<const std::uint8_t> mask, const std::vector<int>& assigned,
                     std::vector<uavbs::Link>& kept, double threshold) const {
    const int N = env_->user_count();
    auto legal = [&](int n) { return mask[uavbs::kMoveActionCount + n] != 0; };
    int best_user = -1;
    double best_sinr = -std::numeric_limits<double>::infinity();
    for (int n = 0; n < N; ++n) {
      if (!legal(n) || std::any_of(kept.begin(), kept.end(), [&](const uavbs::Link& l) { return l.user == n; })) continue;
      auto links = kept;
      links.push_back({m, n});
      const auto sinr = joint_sinr_db(*env_, links);
      if (*std::min_element(sinr.begin(), sinr.end()) >= threshold && sinr.back() > best_sinr) {
        best_sinr = sinr.back();
        best_user = n;
      }
    }
    if (best_user >= 0) {
      kept.push_back({m, best_user});
      return best_user;
    }
    for (const auto& link : kept)
      if (link.uav != m && legal(link.user) && env_->snr_db(link.uav, link.user) > env_->snr_db(m, link.user))
        return link.user;
    // A duplicate this UAV hears better takes the request over (the other UAV's is dropped):
    // acceptable when the links stay feasible with this UAV in place of the other.
    for (auto& link : kept) {
      if (link.uav == m || !legal(link.user)) continue;
      const uavbs::Link original = link;
      link.uav = m;
      const auto sinr = joint_sinr_db(*env_, kept);
      if (*std::min_element(sinr.begin(), sinr.end()) >= threshold) return link.user;
      link = original;
    }
    if (assigned[m] >= 0 && legal(assigned[m])) return assigned[m];
    for (int n = 0; n < N; ++n)
      if (legal(n) && (best_user < 0 || env_->snr_db(m, n) > env_->snr_db(m, best_user))) best_user = n;
    if (best_user >= 0) return best_user;
    throw Error("cbba: UAV " + std::to_string(m) + " has no legal action on uavbs");
  }

  Stats diagnostics() const override {
    return {{"cbba_rounds", last_.rounds},
            {"cbba_converged", last_.converged ? 1.0 : 0.0},
            {"cbba_messages", static_cast<double>(last_.messages)}};
  }
  void save(BinaryWriter& out) const override { out.write_tag("cbba"); }
  void load(BinaryReader& in) override { in.expect_tag("cbba"); }

 private:
  EnvSpec spec_;
  cbba::LearnerParams params_;  // bundle_size is 1 here: at most one user per UAV per slot
  const uavbs::UavbsEnv* env_ = nullptr;
  RegionSnrTable table_;
  cbba::Result last_;
};

AdapterInfo cbba_on_uavbs_info() {
  AdapterInfo info;
  info.algorithm = "cbba";
  info.scenario = "uavbs";
  info.description = "the seed paper's CBBA baseline: each slot, bundle size 1 over the unserved users, scored by SINR";
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext&) -> std::unique_ptr<Learner> {
    return std::make_unique<UavbsCbba>(spec, params);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ADAPTER(cbba_on_uavbs_info);

}  // namespace marl::uavbs::baselines
