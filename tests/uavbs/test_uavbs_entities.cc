// uavbs's users as entities (MODEL.md section 4.3): the declaration, the entity features beyond
// the paper's observation (users' positions, floors, the SNR at the neighbouring grid points)
// and per-episode user counts (users.count_range).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "framework/cli/check_env.h"
#include "framework/config/loader.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "scenarios/uavbs/uavbs_env.h"
#include "tests/framework/test_helpers.h"

namespace marl::uavbs {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using marl::testing::error_of;

config::Params scenario_params(const std::vector<std::string>& sets) {
  config::Table table;
  config::apply_overrides(table, sets);
  return validate_scenario_table(registries().scenarios.get("uavbs"), table);
}

std::unique_ptr<UavbsEnv> make_env(const std::vector<std::string>& sets, std::uint64_t run_seed = 1) {
  return std::make_unique<UavbsEnv>(UavbsConfig::from_params(scenario_params(sets)), run_seed);
}

const std::vector<std::string> kEntityFeatures = {"observation.user_position=true", "observation.user_floor=true",
                                                  "observation.neighbour_snr=true", "observation.user_best_point=true"};

TEST(UavbsEntities, ThePapersObservationDeclaresItsUserSlots) {
  auto env = make_env({});
  const EnvSpec& spec = env->spec();
  ASSERT_TRUE(spec.entities.has_value());
  const EntitySet& users = *spec.entities;
  EXPECT_EQ(users.name, "users");
  EXPECT_EQ(users.max_count, 40);
  EXPECT_EQ(users.first_action, kMoveActionCount);
  ASSERT_EQ(users.feature_count(), 3);
  EXPECT_EQ(users.observation_index(2, 0), 6 + 3 * 2);  // slot 2's SNR
  EXPECT_EQ(users.observation_index(2, 2), 8 + 3 * 2);  // its candidate bit
  EXPECT_EQ(users.presence_feature, -1);  // no bit says which slots hold a user
  EXPECT_TRUE(entity_set_problems(spec).empty());
  EXPECT_EQ(own_feature_indices(spec), (std::vector<int>{0, 1, 2, 3, 4, 5}));
}

TEST(UavbsEntities, EveryOptionalBlockIsAFeatureOfEachSlot) {
  std::vector<std::string> sets = kEntityFeatures;
  sets.insert(sets.end(), {"observation.leakage=true", "observation.request_history=true", "users.max_count=5",
                           "users.count=3"});
  auto env = make_env(sets);
  const EnvSpec& spec = env->spec();
  const UavbsConfig& c = env->config();
  EXPECT_EQ(spec.obs_dim, 6 + 3 * 5 + 5 + 2 * 5 + 5 * 5 + 5 + 6 * 5 + 4 * 5);
  EXPECT_EQ(c.obs_dim(), spec.obs_dim);
  ASSERT_TRUE(entity_set_problems(spec).empty()) << entity_set_problems(spec).front();
  const EntitySet& users = *spec.entities;
  std::vector<std::string> names;
  for (const auto& feature : users.features) names.push_back(feature.name);
  EXPECT_EQ(names, (std::vector<std::string>{"snr", "observed", "candidate", "leakage", "requested_by_other",
                                             "failed_request", "present", "served", "dx", "dy", "dz", "floor",
                                             "snr_at_+x", "snr_at_-x", "snr_at_+y", "snr_at_-y", "snr_at_+z",
                                             "snr_at_-z", "best_dx", "best_dy", "best_dz", "best_snr"}));
  EXPECT_EQ(users.features[static_cast<std::size_t>(users.presence_feature)].name, "present");
  // Every observation entry is an own feature or one slot's feature: nothing unclaimed beyond the 6.
  EXPECT_EQ(own_feature_indices(spec).size(), 6u);
}

TEST(UavbsEntities, PositionFloorAndNeighbourFeaturesHoldTheirValues) {
  auto env = make_env({"observation.user_position=true", "observation.user_floor=true",
                       "observation.neighbour_snr=true", "observation.user_best_point=true", "users.max_count=6",
                       "users.count=4", "users.layout=per_episode", "action_space=flat"});
  const UavbsConfig& c = env->config();
  StepView view = env->reset(21);
  const EntitySet& users = *env->spec().entities;
  const int stride = env->spec().obs_dim;
  const auto feature = [&](const StepView& v, int agent, int slot, const std::string& name) {
    for (int f = 0; f < users.feature_count(); ++f)
      if (users.features[static_cast<std::size_t>(f)].name == name)
        return v.observations[static_cast<std::size_t>(agent) * stride + users.observation_index(slot, f)];
    ADD_FAILURE() << "no feature " << name;
    return 0.0f;
  };
  const Vec3 size = c.building.size_m;
  for (int m = 0; m < env->uav_count(); ++m) {
    const Vec3 uav = env->uav_positions_m()[m];
    for (int n = 0; n < 4; ++n) {
      const Vec3 user = env->user_positions_m()[n];
      EXPECT_EQ(feature(view, m, n, "present"), 1.0f);
      EXPECT_EQ(feature(view, m, n, "served"), 0.0f);
      EXPECT_FLOAT_EQ(feature(view, m, n, "dx"), static_cast<float>((user.x() - uav.x()) / size.x()));
      EXPECT_FLOAT_EQ(feature(view, m, n, "dz"), static_cast<float>((user.z() - uav.z()) / size.z()));
      EXPECT_FLOAT_EQ(feature(view, m, n, "floor"),
                      static_cast<float>(floor_index(c.building, user.z())) / static_cast<float>(c.building.floors - 1));
      // The best point lies in the UAV's region, and its SNR is at least what the UAV's own
      // grid point and every neighbouring one inside the region give.
      const Vec3 best = uav + Vec3(feature(view, m, n, "best_dx") * size.x(), feature(view, m, n, "best_dy") * size.y(),
                                   feature(view, m, n, "best_dz") * size.z());
      const OperationalRegion& region = env->regions()[m];
      for (int axis = 0; axis < 3; ++axis) {
        EXPECT_GE(best[axis], region.lower_m[axis] - 1e-3) << axis;
        EXPECT_LE(best[axis], region.upper_m[axis] + 1e-3) << axis;
      }
      const float best_snr = feature(view, m, n, "best_snr");
      EXPECT_GE(best_snr, static_cast<float>(std::clamp(env->snr_db(m, n) / c.snr_scale_db, -1.0, 1.0)) - 1e-6f);
      for (int move = 1; move < kMoveActionCount; ++move)
        if (env->move_in_region(m, move))
          EXPECT_GE(best_snr, feature(view, m, n, std::string("snr_at_") + kMoveActionNames[move]) - 1e-6f) << move;
    }
    for (int n = 4; n < 6; ++n)  // padding slots: nothing at all
      for (const auto& f : users.features) EXPECT_EQ(feature(view, m, n, f.name), 0.0f) << f.name;
  }
  // The SNR at the +x neighbour is the SNR the UAV sees after moving +x (flat space: moves are legal).
  std::vector<float> at_plus_x(4);
  for (int n = 0; n < 4; ++n) at_plus_x[n] = feature(view, 0, n, "snr_at_+x");
  ASSERT_TRUE(env->move_in_region(0, 1));
  std::vector<int> joint(env->uav_count(), 0);
  joint[0] = 1;
  view = env->step(joint);
  for (int n = 0; n < 4; ++n) {
    if (env->served()[n]) continue;
    EXPECT_FLOAT_EQ(at_plus_x[n], static_cast<float>(std::clamp(env->snr_db(0, n) / c.snr_scale_db, -1.0, 1.0))) << n;
  }
}

TEST(UavbsEntities, ServedUsersStayPresentAndLoseTheirNeighbourSnr) {
  auto env = make_env({"observation.user_position=true", "observation.neighbour_snr=true", "users.max_count=4",
                       "users.count=4", "uav.count=1", "users.layout=per_episode",
                       "dual.allow_hover_in_association=true"});
  // The first of the layouts of seeds 0, 1, ... in which the UAV has a candidate at the start.
  StepView view;
  int candidate = -1;
  for (std::uint64_t seed = 0; seed < 50 && candidate < 0; ++seed) {
    view = env->reset(seed);
    for (int n = 0; n < 4 && candidate < 0; ++n)
      if (env->is_candidate(0, n)) candidate = n;
  }
  ASSERT_GE(candidate, 0) << "no layout of seeds 0-49 gives the UAV a candidate";
  view = env->step(std::vector<int>{kMoveActionCount + candidate});
  ASSERT_EQ(env->served()[candidate], 1);
  const EntitySet& users = *env->spec().entities;
  const auto value = [&](int slot, int f) { return view.observations[users.observation_index(slot, f)]; };
  EXPECT_EQ(value(candidate, users.presence_feature), 1.0f);
  EXPECT_EQ(value(candidate, users.presence_feature + 1), 1.0f);  // served
  for (int f = users.feature_count() - 6; f < users.feature_count(); ++f) EXPECT_EQ(value(candidate, f), 0.0f);
}

TEST(UavbsEntities, CountRangeDrawsEachEpisodesUsersFromItsOwnStream) {
  auto env = make_env({"users.layout=per_episode", "users.count_range=[3, 9]", "users.max_count=9"});
  std::set<int> counts;
  for (std::uint64_t seed = 0; seed < 60; ++seed) {
    env->reset(seed);
    counts.insert(env->user_count());
  }
  EXPECT_EQ(*counts.begin(), 3);
  EXPECT_EQ(*counts.rbegin(), 9);
  EXPECT_GE(counts.size(), 6u);
  // The same seed, the same N; and a range of one count is the fixed count's layout.
  env->reset(17);
  const int n17 = env->user_count();
  env->reset(4);
  env->reset(17);
  EXPECT_EQ(env->user_count(), n17);
  auto range = make_env({"users.layout=per_episode", "users.count_range=[7, 7]", "users.max_count=9"});
  auto fixed = make_env({"users.layout=per_episode", "users.count=7", "users.max_count=9"});
  range->reset(5);
  fixed->reset(5);
  ASSERT_EQ(range->user_count(), 7);
  for (int n = 0; n < 7; ++n) EXPECT_EQ(range->user_positions_m()[n], fixed->user_positions_m()[n]);
}

TEST(UavbsEntities, CountRangeIsValidated) {
  EXPECT_THAT(error_of([] { make_env({"users.count_range=[3, 9]", "users.max_count=9"}); }),
              AllOf(HasSubstr("users.count_range"), HasSubstr("per_episode")));
  EXPECT_THAT(error_of([] { make_env({"users.layout=per_episode", "users.count_range=[3, 50]"}); }),
              AllOf(HasSubstr("users.count_range"), HasSubstr("users.max_count = 40")));
  EXPECT_THAT(error_of([] { make_env({"users.layout=per_episode", "users.count_range=[9, 3]"}); }),
              AllOf(HasSubstr("users.count_range"), HasSubstr("lo <= hi")));
  EXPECT_THAT(error_of([] { make_env({"users.layout=per_episode", "users.count_range=[3]"}); }),
              HasSubstr("users.count_range"));
}

TEST(UavbsEntities, CheckEnvironmentFindsNoLegalActionOnAnEmptySlot) {
  for (const char* space : {"dual", "flat"}) {
    std::vector<std::string> sets = kEntityFeatures;
    sets.insert(sets.end(), {"users.layout=per_episode", "users.count_range=[4, 12]", "users.max_count=16",
                             std::string("action_space=") + space});
    const config::Params params = scenario_params(sets);
    const auto checks = check_environment(
        [&] { return std::make_unique<UavbsEnv>(UavbsConfig::from_params(params), 1); }, 3, 5);
    for (const auto& check : checks) {
      EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << space << ": " << check.name << ": " << check.detail;
      if (check.name == "entity declaration") EXPECT_THAT(check.detail, HasSubstr("none with a legal action"));
    }
  }
}

}  // namespace
}  // namespace marl::uavbs
