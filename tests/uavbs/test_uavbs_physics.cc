// Tests of the uavbs physics: geometry, path loss (paper eqs. 2-11), link budget, SINR (eq. 17),
// MCS (Table III) and energy (eqs. 18-20). Reference values are those of
// scenarios/uavbs/MODEL.md, checked to the precision printed there.

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>
#include <set>
#include <string>
#include <vector>

#include "framework/core/error.h"
#include "framework/core/rng.h"
#include "scenarios/uavbs/energy.h"
#include "scenarios/uavbs/geometry.h"
#include "scenarios/uavbs/mcs.h"
#include "scenarios/uavbs/path_loss.h"
#include "scenarios/uavbs/sinr.h"
#include "tests/framework/test_helpers.h"

namespace marl::uavbs {
namespace {

// Half a unit of the last printed digit.
constexpr double kThreeDecimals = 0.5e-3;
constexpr double kFourDecimals = 0.5e-4;

void expect_vec_near(const Vec3& actual, const Vec3& expected, double tolerance) {
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_NEAR(actual[axis], expected[axis], tolerance) << "axis " << axis;
  }
}

FloorAwareOutdoorIndoorLoss default_model() {
  return FloorAwareOutdoorIndoorLoss(Building{}, ChannelParams{});
}

// ---------------------------------------------------------------------------------------------
// Path loss: the reference values of the docs

TEST(UavbsPathLoss, ReferencePairSameFloor) {
  const auto model = default_model();
  const PathLossComponents c = model.components(Vec3(20, 20, 1), Vec3(50, 20, 2.5));
  expect_vec_near(c.p_int_m, Vec3(40, 20, 2), 1e-12);
  EXPECT_NEAR(c.d_out_m, 10.0125, kFourDecimals);
  EXPECT_NEAR(c.d_in_m, 2.0 * c.d_out_m, 1e-12);
  EXPECT_NEAR(c.theta_rad, 0.049958, 0.5e-6);
  EXPECT_EQ(c.n_floor, 0);
  EXPECT_NEAR(c.pl_b_db, 67.974, kThreeDecimals);
  EXPECT_NEAR(c.pl_wall_db, 14.0000, kFourDecimals);
  EXPECT_NEAR(c.pl_in_db, 10.012, kThreeDecimals);
  EXPECT_DOUBLE_EQ(c.pl_floor_db, 0.0);
  EXPECT_EQ(c.interior_walls_crossed, 0);
  EXPECT_DOUBLE_EQ(c.pl_interior_walls_db, 0.0);
  EXPECT_NEAR(c.pl_db, 91.986, kThreeDecimals);
  EXPECT_DOUBLE_EQ(c.pl_db, c.pl_b_db + c.pl_wall_db + c.pl_in_db + c.pl_floor_db);
  EXPECT_DOUBLE_EQ(model.path_loss_db(Vec3(20, 20, 1), Vec3(50, 20, 2.5)), c.pl_db);
}

TEST(UavbsPathLoss, ReferencePairTwoFloorsApart) {
  const auto model = default_model();
  const PathLossComponents c = model.components(Vec3(20, 20, 16), Vec3(50, 20, 2.5));
  expect_vec_near(c.p_int_m, Vec3(40, 20, 7), 1e-12);
  EXPECT_EQ(c.n_floor, 2);
  EXPECT_NEAR(c.pl_floor_db, 38.430, kThreeDecimals);
  EXPECT_NEAR(c.pl_db, 132.276, kThreeDecimals);
}

TEST(UavbsPathLoss, ThetaIsZeroAtEqualHeights) {
  const auto model = default_model();
  const PathLossComponents c = model.components(Vec3(20, 20, 2.5), Vec3(50, 20, 2.5));
  EXPECT_DOUBLE_EQ(c.theta_rad, 0.0);
  EXPECT_DOUBLE_EQ(c.pl_wall_db, 14.0);
  EXPECT_NEAR(c.d_out_m, 10.0, 1e-12);
  EXPECT_NEAR(c.d_in_m, 20.0, 1e-12);
  EXPECT_NEAR(c.pl_b_db, 20.0 * std::log10(60.0) + 32.4, 1e-12);
}

TEST(UavbsPathLoss, FloorCountWithUavAboveOrBelowUser) {
  const auto model = default_model();
  // UAV above the user: P_int at z = 22 (floor 4), user on floor 0.
  const Vec3 user(20, 20, 1);
  PathLossComponents c = model.components(user, Vec3(50, 20, 32.5));
  EXPECT_NEAR(c.p_int_m.z(), 1 + (2.0 / 3.0) * 31.5, 1e-12);
  EXPECT_EQ(c.n_floor, 4);
  // UAV below the user: user on floor 9 (z = 46), P_int at z = 46 - 2/3 * 43.5 = 17 (floor 3).
  c = model.components(Vec3(20, 20, 46), Vec3(50, 20, 2.5));
  EXPECT_NEAR(c.p_int_m.z(), 17.0, 1e-12);
  EXPECT_EQ(c.n_floor, 6);
  // Directly above the building: the exit is the roof (z = 50, index 10 = the top slab).
  c = model.components(Vec3(20, 20, 46), Vec3(20, 20, 60));
  expect_vec_near(c.p_int_m, Vec3(20, 20, 50), 0.0);
  EXPECT_EQ(c.n_floor, 1);
  c = model.components(Vec3(20, 20, 1), Vec3(20, 20, 60));
  EXPECT_EQ(c.n_floor, 10);
  EXPECT_NEAR(c.theta_rad, std::numbers::pi / 2, 1e-12);
  // Below the ground: exit through z = 0, floor 0.
  c = model.components(Vec3(20, 20, 11), Vec3(20, 25, -10));
  EXPECT_DOUBLE_EQ(c.p_int_m.z(), 0.0);
  EXPECT_EQ(c.n_floor, 2);
}

TEST(UavbsPathLoss, WinnerA1FloorLoss) {
  ChannelParams params;
  params.floor_loss = FloorLossModel::winner_a1;
  const FloorAwareOutdoorIndoorLoss model(Building{}, params);
  const FloorAwareOutdoorIndoorLoss paper = default_model();
  const Vec3 uav(50, 20, 2.5);
  // Users above P_int's floor by 0..3 floors (P_int z = z_u - 2/3 (z_u - 2.5)).
  const std::array<std::pair<double, int>, 4> cases = {{{1.0, 0}, {9.0, 1}, {16.0, 2}, {31.0, 4}}};
  for (const auto& [z, expected_floors] : cases) {
    const PathLossComponents c = model.components(Vec3(20, 20, z), uav);
    const PathLossComponents reference = paper.components(Vec3(20, 20, z), uav);
    ASSERT_EQ(c.n_floor, expected_floors) << "z = " << z;
    const double expected = expected_floors == 0 ? 0.0 : 17.0 + 4.0 * (expected_floors - 1);
    EXPECT_DOUBLE_EQ(c.pl_floor_db, expected) << "z = " << z;
    EXPECT_NEAR(c.pl_db - c.pl_floor_db, reference.pl_db - reference.pl_floor_db, 1e-12);
  }
  EXPECT_EQ(parse_floor_loss_model("winner_a1"), FloorLossModel::winner_a1);
  EXPECT_EQ(parse_floor_loss_model("paper"), FloorLossModel::paper);
  EXPECT_FALSE(parse_floor_loss_model("ITU"));
  EXPECT_EQ(floor_loss_model_name(FloorLossModel::winner_a1), "winner_a1");
}

TEST(UavbsPathLoss, InteriorWallsAddTheirLoss) {
  Building building;
  building.walls.push_back({WallAxis::x, 30.0, 10.0, 30.0, 0.0, 50.0});  // crossed
  building.walls.push_back({WallAxis::x, 35.0, 25.0, 40.0, 0.0, 50.0});  // misses along y
  building.walls.push_back({WallAxis::x, 25.0, 0.0, 40.0, 10.0, 20.0});  // misses along z
  building.walls.push_back({WallAxis::y, 20.0, 0.0, 40.0, 0.0, 50.0});   // parallel to the ray
  const FloorAwareOutdoorIndoorLoss model(building, ChannelParams{});
  const PathLossComponents with_walls = model.components(Vec3(20, 20, 1), Vec3(50, 20, 2.5));
  const PathLossComponents open = default_model().components(Vec3(20, 20, 1), Vec3(50, 20, 2.5));
  EXPECT_EQ(with_walls.interior_walls_crossed, 1);
  EXPECT_DOUBLE_EQ(with_walls.pl_interior_walls_db, 5.0);
  EXPECT_NEAR(with_walls.pl_db, open.pl_db + 5.0, 1e-12);
}

// ---------------------------------------------------------------------------------------------
// Geometry: exit point, walls

TEST(UavbsGeometry, ExitPointOnAllFourFacades) {
  const Building building;
  const Vec3 user(10, 30, 6);
  struct Case {
    Vec3 uav;
    Vec3 expected;
    int axis;
  };
  const std::array<Case, 4> cases = {{
      {Vec3(50, 30, 6), Vec3(40, 30, 6), 0},    // east
      {Vec3(10, 50, 16), Vec3(10, 40, 11), 1},  // north: fraction 1/2
      {Vec3(-10, 30, 6), Vec3(0, 30, 6), 0},    // west: fraction 1/2
      {Vec3(10, -10, 26), Vec3(10, 0, 21), 1},  // south: fraction 3/4
  }};
  for (const Case& c : cases) {
    const ExitPoint exit = building_exit_point(building, user, c.uav);
    expect_vec_near(exit.point_m, c.expected, 1e-12);
    EXPECT_EQ(exit.face_axis, c.axis);
    const Vec3 on_segment = user + exit.fraction * (c.uav - user);
    expect_vec_near(on_segment, exit.point_m, 1e-12);
  }
}

TEST(UavbsGeometry, ExitPointMatchesPaperEquation7) {
  // Eq. (7), case 1 (x_int = xb) and case 2 (y_int = yb), for oblique rays.
  const Building building;
  const Vec3 user(12.3, 17.9, 23.4);
  const Vec3 east(55.0, 25.0, 37.5);
  const double k1 = (40.0 - east.x()) / (user.x() - east.x());
  const Vec3 expected1(40.0, east.y() + k1 * (user.y() - east.y()),
                       east.z() + k1 * (user.z() - east.z()));
  expect_vec_near(building_exit_point(building, user, east).point_m, expected1, 1e-12);
  const Vec3 north(20.0, 60.0, 7.5);
  const double k2 = (40.0 - north.y()) / (user.y() - north.y());
  const Vec3 expected2(north.x() + k2 * (user.x() - north.x()), 40.0,
                       north.z() + k2 * (user.z() - north.z()));
  expect_vec_near(building_exit_point(building, user, north).point_m, expected2, 1e-12);
}

TEST(UavbsGeometry, ExitPointAboveBelowAndThroughCorners) {
  const Building building;
  ExitPoint exit = building_exit_point(building, Vec3(20, 20, 10), Vec3(20, 26, 70));
  expect_vec_near(exit.point_m, Vec3(20, 24, 50), 1e-12);
  EXPECT_EQ(exit.face_axis, 2);
  EXPECT_EQ(exit.point_m.z(), 50.0);  // exactly the roof
  exit = building_exit_point(building, Vec3(20, 20, 10), Vec3(30, 20, -10));
  expect_vec_near(exit.point_m, Vec3(25, 20, 0), 1e-12);
  EXPECT_EQ(exit.face_axis, 2);
  EXPECT_EQ(exit.point_m.z(), 0.0);
  // A ray that would reach the roof's plane beyond the facade leaves through the facade.
  exit = building_exit_point(building, Vec3(30, 20, 45), Vec3(60, 20, 55));
  expect_vec_near(exit.point_m, Vec3(40, 20, 45 + 10.0 / 3.0), 1e-12);
  EXPECT_EQ(exit.face_axis, 0);
  // Through the horizontal edge x = xb, z = zb (a tie goes to the lower axis).
  exit = building_exit_point(building, Vec3(30, 20, 45), Vec3(60, 20, 60));
  expect_vec_near(exit.point_m, Vec3(40, 20, 50), 1e-12);
  // Through the vertical edge x = xb, y = yb.
  exit = building_exit_point(building, Vec3(30, 30, 5), Vec3(50, 50, 5));
  expect_vec_near(exit.point_m, Vec3(40, 40, 5), 1e-12);
  // The far end inside the box: no exit, P_int = far end.
  exit = building_exit_point(building, Vec3(30, 30, 5), Vec3(35, 30, 5));
  EXPECT_EQ(exit.face_axis, -1);
  EXPECT_DOUBLE_EQ(exit.fraction, 1.0);
  expect_vec_near(exit.point_m, Vec3(35, 30, 5), 0.0);
}

TEST(UavbsGeometry, FacingFacadeShortcut) {
  const Vec3 size(40, 40, 50);
  EXPECT_TRUE(exits_through_facing_facade(size, Vec3(50, 20, 2.5), 0));   // east
  EXPECT_TRUE(exits_through_facing_facade(size, Vec3(-10, 0, 47.5), 0));  // west, on a corner line
  EXPECT_TRUE(exits_through_facing_facade(size, Vec3(40, 60, 25), 1));    // north
  EXPECT_FALSE(exits_through_facing_facade(size, Vec3(50, 20, 2.5), 1));
  EXPECT_FALSE(exits_through_facing_facade(size, Vec3(50, 45, 2.5), 0));  // beyond a corner
  EXPECT_FALSE(exits_through_facing_facade(size, Vec3(50, 20, 55), 0));   // above the roof
  EXPECT_FALSE(exits_through_facing_facade(size, Vec3(40, 20, 2.5), 0));  // on the facade
  // Where it holds, box_exit's fraction is the facing axis's own, bit for bit.
  Rng rng(11);
  for (int k = 0; k < 2000; ++k) {
    const Vec3 user(rng.uniform(0.01, 39.99), rng.uniform(0.01, 39.99), rng.uniform(0.01, 49.99));
    const Vec3 uav(rng.uniform(40.5, 60.0), rng.uniform(0.0, 40.0), rng.uniform(0.0, 50.0));
    const Vec3 d = uav - user;
    ASSERT_TRUE(exits_through_facing_facade(size, uav, 0));
    const BoxExit exit = box_exit(40, 40, 50, user.x(), user.y(), user.z(), d.x(), d.y(), d.z());
    ASSERT_EQ(exit.fraction, axis_exit_fraction(40, user.x(), d.x()));
  }
}

TEST(UavbsGeometry, FloorIndexAndInside) {
  const Building building;
  EXPECT_DOUBLE_EQ(building.floor_height_m(), 5.0);
  EXPECT_EQ(floor_index(building, 0.0), 0);
  EXPECT_EQ(floor_index(building, 4.999), 0);
  EXPECT_EQ(floor_index(building, 5.0), 1);
  EXPECT_EQ(floor_index(building, 47.5), 9);
  EXPECT_EQ(floor_index(building, 50.0), 10);
  // Within 1 nm below a floor's base counts as that floor (exit points computed with rounding).
  EXPECT_EQ(floor_index(building, 50.0 - 1e-12), 10);
  EXPECT_EQ(floor_index(building, 15.0 - 1e-12), 3);
  EXPECT_EQ(floor_index(building, -1e-12), 0);
  EXPECT_EQ(floor_index(building, 15.0 - 1e-6), 2);
  EXPECT_EQ(floor_index(building, -0.5), -1);
  for (double z : {0.0, 0.3, 1.0, 4.999999, 5.0, 17.5, 49.0, 50.0}) {
    EXPECT_EQ(floor_index_of_height(z, 0.2), std::floor(z / 5.0)) << z;
    EXPECT_EQ(floor_index(building, z), static_cast<int>(std::floor(z / 5.0))) << z;
  }
  EXPECT_TRUE(strictly_inside(building, Vec3(20, 20, 1)));
  EXPECT_FALSE(strictly_inside(building, Vec3(40, 20, 1)));
  EXPECT_FALSE(strictly_inside(building, Vec3(20, 20, 0)));
  EXPECT_FALSE(strictly_inside(building, Vec3(50, 20, 2.5)));
}

// kFloorBaseTolerance_m = 1 nm: a height at most that far below a slab is on the slab's floor,
// one a little farther is on the floor below; on both branches of floor_index (z >= 0 and
// z < 0) and in the kernel's floor_index_of_height.
TEST(UavbsGeometry, FloorBaseToleranceIsOneNanometreEitherWay) {
  EXPECT_EQ(kFloorBaseTolerance_m, 1e-9);
  const Building building;  // floors of 5 m
  const double just_within_m = 0.9e-9, just_beyond_m = 1.1e-9;
  for (const int floor : {1, 3, 10}) {  // a floor's base, and the roof
    SCOPED_TRACE(floor);
    const double base_m = 5.0 * floor;
    EXPECT_EQ(floor_index(building, base_m - just_within_m), floor);
    EXPECT_EQ(floor_index(building, base_m - just_beyond_m), floor - 1);
    EXPECT_EQ(floor_index_of_height(base_m - just_within_m, 0.2), floor);
    EXPECT_EQ(floor_index_of_height(base_m - just_beyond_m, 0.2), floor - 1);
  }
  EXPECT_EQ(floor_index(building, -just_within_m), 0);
  EXPECT_EQ(floor_index(building, -just_beyond_m), -1);
}

TEST(UavbsGeometry, WallCrossingCount) {
  const std::vector<InteriorWall> walls = {
      {WallAxis::x, 10.0, 0.0, 40.0, 0.0, 50.0},
      {WallAxis::x, 20.0, 0.0, 40.0, 0.0, 50.0},
      {WallAxis::x, 30.0, 0.0, 15.0, 0.0, 50.0},  // only y in [0, 15]
      {WallAxis::y, 25.0, 0.0, 40.0, 0.0, 5.0},   // plane y = 25, ground floor only
  };
  const Vec3 from(5, 20, 1);
  EXPECT_EQ(count_walls_crossed_between(walls, from, Vec3(40, 20, 1)), 2);  // x = 10, 20
  EXPECT_EQ(count_walls_crossed_between(walls, from, Vec3(40, 10, 1)), 3);  // + x = 30 at y = 12.9
  EXPECT_EQ(count_walls_crossed_between(walls, from, Vec3(15, 20, 1)), 1);
  EXPECT_EQ(count_walls_crossed_between(walls, from, Vec3(8, 20, 1)), 0);
  EXPECT_EQ(count_walls_crossed_between(walls, Vec3(5, 20, 1), Vec3(5, 40, 1)), 1);    // y = 25
  EXPECT_EQ(count_walls_crossed_between(walls, Vec3(5, 20, 11), Vec3(5, 40, 11)), 0);  // above it
  // Ending exactly on a wall's plane, or starting on it, is not a crossing.
  EXPECT_EQ(count_walls_crossed_between(walls, from, Vec3(10, 20, 1)), 0);
  EXPECT_EQ(count_walls_crossed_between(walls, Vec3(10, 20, 1), Vec3(15, 20, 1)), 0);
  // The rectangle's edge counts.
  EXPECT_EQ(count_walls_crossed_between(walls, Vec3(25, 15, 1), Vec3(35, 15, 1)), 1);
  // The channel's form: start u, direction l - u, limited to the exit fraction.
  const Vec3 user(5, 20, 1), uav(55, 20, 1);
  EXPECT_EQ(count_walls_crossed(walls, user, uav - user, (40.0 - 5.0) / 50.0), 2);
  EXPECT_EQ(count_walls_crossed(walls, user, uav - user, (12.0 - 5.0) / 50.0), 1);
}

// ---------------------------------------------------------------------------------------------
// The row kernel agrees with the per-pair equations

struct RandomGeometry {
  std::vector<Vec3> users;
  std::vector<Vec3> uavs;
};

RandomGeometry random_geometry(const Building& building, std::size_t user_count,
                               std::uint64_t seed) {
  Rng rng(seed);
  RandomGeometry geometry;
  for (std::size_t n = 0; n < user_count; ++n) {
    geometry.users.emplace_back(rng.uniform(0.01, 39.99), rng.uniform(0.01, 39.99),
                                rng.uniform(0.01, 49.99));
  }
  // UAVs in all four regions, plus above, below and at the edges of the box.
  const RegionParams region_params;
  for (int side = 0; side < kSideCount; ++side) {
    const OperationalRegion region =
        operational_region(building, static_cast<Side>(side), region_params);
    for (int k = 0; k < 6; ++k) {
      geometry.uavs.emplace_back(rng.uniform(region.lower_m.x(), region.upper_m.x()),
                                 rng.uniform(region.lower_m.y(), region.upper_m.y()),
                                 rng.uniform(region.lower_m.z(), region.upper_m.z()));
    }
    const std::array<int, 3> counts = region.grid_counts();
    geometry.uavs.push_back(region.grid_point({counts[0] - 1, counts[1] - 1, counts[2] - 1}));
    geometry.uavs.push_back(region.grid_point({0, 0, 0}));
  }
  geometry.uavs.emplace_back(20, 20, 70);
  geometry.uavs.emplace_back(-5, 45, 60);
  geometry.uavs.emplace_back(10, 30, -15);
  geometry.uavs.emplace_back(60, 20, 25);
  return geometry;
}

void expect_row_matches_components(const Building& building, const ChannelParams& params,
                                   std::size_t user_count, std::uint64_t seed) {
  const FloorAwareOutdoorIndoorLoss model(building, params);
  const RandomGeometry geometry = random_geometry(building, user_count, seed);
  const UserColumns columns(building, geometry.users);
  std::vector<double> row(user_count, -1.0);
  for (const Vec3& uav : geometry.uavs) {
    model.path_loss_row_db(uav, columns, row);
    for (std::size_t n = 0; n < user_count; ++n) {
      const PathLossComponents c = model.components(geometry.users[n], uav);
      ASSERT_NEAR(row[n], c.pl_db, 1e-9 * c.pl_db) << "user " << n << " uav " << uav.transpose();
    }
  }
}

TEST(UavbsPathLossKernel, MatchesComponentsPaperFloorLoss) {
  expect_row_matches_components(Building{}, ChannelParams{}, 301, 1);  // > one chunk, odd size
}

TEST(UavbsPathLossKernel, MatchesComponentsWinnerFloorLoss) {
  ChannelParams params;
  params.floor_loss = FloorLossModel::winner_a1;
  expect_row_matches_components(Building{}, params, 77, 2);
}

TEST(UavbsPathLossKernel, MatchesComponentsWithWalls) {
  Building building;
  building.walls = {{WallAxis::x, 20.0, 0.0, 40.0, 0.0, 50.0},
                    {WallAxis::y, 12.5, 5.0, 30.0, 0.0, 25.0},
                    {WallAxis::x, 33.0, 10.0, 20.0, 10.0, 40.0}};
  expect_row_matches_components(building, ChannelParams{}, 257, 3);
  ChannelParams params;
  params.floor_loss = FloorLossModel::winner_a1;
  params.carrier_ghz = 3.5;
  params.interior_wall_loss_db = 7.0;
  expect_row_matches_components(building, params, 40, 4);
}

TEST(UavbsPathLossKernel, GridAlignedLayoutsMatchExactly) {
  // Users and UAVs on round coordinates, where exit points land on floor boundaries: the kernel
  // and the per-pair path must count the same floors.
  const Building building;
  const FloorAwareOutdoorIndoorLoss model(building, ChannelParams{});
  std::vector<Vec3> users;
  for (double x = 5; x < 40; x += 5)
    for (double z = 1; z < 50; z += 2.5) users.emplace_back(x, 20, z);
  const UserColumns columns(building, users);
  std::vector<double> row(users.size());
  for (const OperationalRegion& region : operational_regions(building, RegionParams{}, 4)) {
    const std::array<int, 3> counts = region.grid_counts();
    for (int i = 0; i < counts[0]; ++i)
      for (int j = 0; j < counts[1]; j += 2)
        for (int k = 0; k < counts[2]; ++k) {
          const Vec3 uav = region.grid_point({i, j, k});
          model.path_loss_row_db(uav, columns, row);
          for (std::size_t n = 0; n < users.size(); ++n) {
            ASSERT_NEAR(row[n], model.components(users[n], uav).pl_db, 1e-9) << n;
          }
        }
  }
}

TEST(UavbsPathLossKernel, EmptyRow) {
  const auto model = default_model();
  const UserColumns columns(Building{}, std::vector<Vec3>{});
  std::vector<double> row;
  model.path_loss_row_db(Vec3(50, 20, 2.5), columns, row);
  EXPECT_EQ(columns.size(), 0u);
}

TEST(UavbsPathLossKernel, UserColumnsLayout) {
  const Building building;
  const std::vector<Vec3> users = {Vec3(1, 2, 3), Vec3(4, 5, 16), Vec3(7, 8, 49)};
  UserColumns columns(building, users);
  ASSERT_EQ(columns.size(), 3u);
  EXPECT_EQ(columns.x_m()[1], 4.0);
  EXPECT_EQ(columns.y_m()[2], 8.0);
  EXPECT_EQ(columns.z_m()[0], 3.0);
  EXPECT_EQ(columns.floor_index()[0], 0.0);
  EXPECT_EQ(columns.floor_index()[1], 3.0);
  EXPECT_EQ(columns.floor_index()[2], 9.0);
  columns.assign(building, std::span(users).first(1));
  EXPECT_EQ(columns.size(), 1u);
  const std::vector<Vec3> outside = {Vec3(1, 2, 3), Vec3(40, 5, 16)};
  EXPECT_THROW(columns.assign(building, outside), Error);
}

// ---------------------------------------------------------------------------------------------
// Link budget

TEST(UavbsLinkBudget, ReceivedPowerAndSnr) {
  const ChannelParams params;
  std::vector<double> loss;
  for (double pl = -50.0; pl <= 320.0; pl += 0.37) loss.push_back(pl);
  loss.push_back(91.98638436771961);
  std::vector<double> power(loss.size()), snr_db(loss.size()), snr_linear(loss.size());
  link_budget_row(loss, params, power, snr_db, snr_linear);
  for (std::size_t i = 0; i < loss.size(); ++i) {
    const double expected_mw = std::pow(10.0, (20.0 - loss[i]) / 10.0);
    EXPECT_NEAR(power[i], expected_mw, 1e-13 * expected_mw) << loss[i];
    EXPECT_NEAR(snr_db[i], 140.0 - loss[i], 1e-12);
    const double expected_snr = std::pow(10.0, (140.0 - loss[i]) / 10.0);
    EXPECT_NEAR(snr_linear[i], expected_snr, 1e-13 * expected_snr) << loss[i];
  }
  // Outputs are optional.
  std::vector<double> only_snr(loss.size());
  link_budget_row(loss, params, {}, only_snr, {});
  EXPECT_EQ(only_snr, snr_db);
}

TEST(UavbsLinkBudget, ComputeChannelRow) {
  const Building building;
  const ChannelParams params;
  const auto model = make_path_loss_model(building, params);
  const std::vector<Vec3> users = {Vec3(20, 20, 1), Vec3(20, 20, 16)};
  const UserColumns columns(building, users);
  std::vector<double> loss(2), power(2), snr_db(2), snr_linear(2);
  compute_channel_row(*model, params, Vec3(50, 20, 2.5), columns,
                      {loss, power, snr_db, snr_linear});
  EXPECT_NEAR(loss[0], 91.986, kThreeDecimals);
  EXPECT_NEAR(loss[1], 132.276, kThreeDecimals);
  EXPECT_NEAR(snr_db[0], 140.0 - loss[0], 1e-12);
  EXPECT_NEAR(mw_to_dbm(power[1]), 20.0 - loss[1], 1e-12);
  EXPECT_NEAR(snr_linear[0], power[0] / dbm_to_mw(-120.0), 1e-12 * snr_linear[0]);
  EXPECT_NEAR(dbm_to_mw(20.0), 100.0, 1e-12);
  EXPECT_NEAR(linear_to_db(db_to_linear(-4.4)), -4.4, 1e-12);
  EXPECT_EQ(model->name(), "floor_aware_outdoor_indoor");
  bool has_floor_loss = false;
  for (const ModelAttribute& attribute : model->attributes()) {
    if (attribute.name == "channel.floor_loss") has_floor_loss = attribute.value == "paper";
  }
  EXPECT_TRUE(has_floor_loss);
}

TEST(UavbsLinkBudget, Validation) {
  ChannelParams params;
  params.carrier_ghz = 0.0;
  EXPECT_THROW(validate_channel_params(params), Error);
  params = ChannelParams{};
  params.g3 = -1.0;
  EXPECT_THROW(make_path_loss_model(Building{}, params), Error);
  EXPECT_NO_THROW(validate_channel_params(ChannelParams{}));
}

// ---------------------------------------------------------------------------------------------
// SINR, eq. (17)

TEST(UavbsSinr, TwoLinksByHand) {
  // P[m][n] in mW, 2 UAVs x 3 users.
  const std::vector<double> power = {1e-9, 2e-10, 5e-11, 3e-11, 4e-9, 7e-12};
  const ReceivedPowerView view(power, 2, 3);
  const double noise = 1e-15;
  const std::vector<Link> links = {{0, 0}, {1, 1}};
  std::vector<double> sinr(2);
  link_sinr_linear(view, links, noise, sinr);
  EXPECT_NEAR(sinr[0], 1e-9 / (2e-10 + noise), 1e-12 * sinr[0]);  // user 1 interferes at UAV 0
  EXPECT_NEAR(sinr[1], 4e-9 / (3e-11 + noise), 1e-12 * sinr[1]);  // user 0 interferes at UAV 1
  std::vector<double> sinr_db(2);
  link_sinr_db(view, links, noise, sinr_db);
  EXPECT_NEAR(sinr_db[0], 10.0 * std::log10(sinr[0]), 1e-12);
  // Alone, a link sees only noise.
  EXPECT_NEAR(link_sinr_linear(view, std::span(links).first(1), 0, noise), 1e-9 / noise, 1e-3);
}

TEST(UavbsSinr, ThreeLinksByHand) {
  // 3 UAVs x 4 users, with a row stride of 5 (padding).
  const std::vector<double> power = {
      8e-10, 1e-10, 2e-11, 3e-12, -1.0,  5e-11, 6e-10, 4e-11,
      9e-12, -1.0,  1e-12, 2e-12, 3e-12, 7e-10, -1.0,
  };
  const ReceivedPowerView view(power.data(), 3, 4, 5);
  const double noise = 1e-12;
  const std::vector<Link> links = {{0, 0}, {1, 2}, {2, 3}};
  std::vector<double> sinr(3);
  link_sinr_linear(view, links, noise, sinr);
  EXPECT_NEAR(sinr[0], 8e-10 / (2e-11 + 3e-12 + noise), 1e-12 * sinr[0]);
  EXPECT_NEAR(sinr[1], 4e-11 / (5e-11 + 9e-12 + noise), 1e-12 * sinr[1]);
  EXPECT_NEAR(sinr[2], 7e-10 / (1e-12 + 3e-12 + noise), 1e-12 * sinr[2]);
}

TEST(UavbsSinr, SameUavOrSameUserDoesNotInterfere) {
  // Eq. (17) sums over k != m and j != n only.
  const std::vector<double> power = {1e-9, 2e-10, 3e-10, 4e-10, 5e-9, 6e-10};
  const ReceivedPowerView view(power, 2, 3);
  const std::vector<Link> links = {{0, 0}, {0, 1}, {1, 0}, {1, 2}};
  EXPECT_NEAR(link_sinr_linear(view, links, 0, 1e-12), 1e-9 / (3e-10 + 1e-12), 1e-20);
  EXPECT_NEAR(link_sinr_linear(view, links, 3, 1e-12), 6e-10 / (4e-10 + 5e-9 + 1e-12), 1e-20);
}

// ---------------------------------------------------------------------------------------------
// MCS, Table III

TEST(UavbsMcs, TableRows) {
  const auto table = mcs_table();
  ASSERT_EQ(table.size(), 20u);
  const std::array<double, 20> lower = {-6.4, -4.4, -2.4, -0.1, 1.6,  4.2,  5.3,  6.4,  7.2,  8.1,
                                        8.7,  10.0, 11.1, 12.0, 13.0, 13.7, 14.7, 15.5, 16.5, 17.6};
  const std::array<int, 20> rate = {120, 193, 308, 449, 602, 378, 434, 490, 553, 616,
                                    658, 466, 517, 567, 616, 666, 719, 772, 822, 873};
  for (int i = 0; i < 20; ++i) {
    const McsEntry& row = table[static_cast<std::size_t>(i)];
    EXPECT_EQ(row.index, i);
    EXPECT_EQ(row.sinr_lower_bound_db, lower[static_cast<std::size_t>(i)]);
    EXPECT_EQ(row.code_rate_x1024, rate[static_cast<std::size_t>(i)]);
    const Modulation expected = i <= 4    ? Modulation::qpsk
                                : i <= 10 ? Modulation::qam16
                                          : Modulation::qam64;
    EXPECT_EQ(row.modulation, expected);
    EXPECT_EQ(row.bits_per_symbol(), i <= 4 ? 2 : i <= 10 ? 4 : 6);
    EXPECT_DOUBLE_EQ(row.spectral_efficiency(),
                     row.bits_per_symbol() * rate[static_cast<std::size_t>(i)] / 1024.0);
    const double upper = i < 19 ? lower[static_cast<std::size_t>(i) + 1] : 19.7;
    EXPECT_EQ(row.sinr_upper_bound_db, upper);
  }
  EXPECT_EQ(modulation_name(Modulation::qam16), "16QAM");
  EXPECT_DOUBLE_EQ(table[0].spectral_efficiency(), 0.234375);
}

TEST(UavbsMcs, EveryBoundaryIsAnInclusiveLowerBound) {
  const auto table = mcs_table();
  for (const McsEntry& row : table) {
    const double bound = row.sinr_lower_bound_db;
    const McsEntry* at = mcs_for_sinr(bound);
    ASSERT_NE(at, nullptr) << bound;
    EXPECT_EQ(at->index, row.index) << "at " << bound;
    const McsEntry* below = mcs_for_sinr(std::nextafter(bound, -1e9));
    if (row.index == 0) {
      EXPECT_EQ(below, nullptr);
    } else {
      ASSERT_NE(below, nullptr);
      EXPECT_EQ(below->index, row.index - 1) << "just below " << bound;
    }
    const double middle = 0.5 * (row.sinr_lower_bound_db + row.sinr_upper_bound_db);
    EXPECT_EQ(mcs_for_sinr(middle)->index, row.index) << middle;
  }
  EXPECT_EQ(mcs_for_sinr(-30.0), nullptr);
  EXPECT_EQ(mcs_for_sinr(std::nan("")), nullptr);
  EXPECT_EQ(mcs_for_sinr(19.7)->index, 19);
  EXPECT_EQ(mcs_for_sinr(45.0)->index, 19);
}

TEST(UavbsMcs, DataRateAndPresets) {
  const double bandwidth_hz = 20e6;
  EXPECT_DOUBLE_EQ(data_rate_bps(-7.0, bandwidth_hz), 0.0);
  EXPECT_DOUBLE_EQ(data_rate_bps(-4.4, bandwidth_hz), 20e6 * 2 * 193 / 1024.0);
  EXPECT_DOUBLE_EQ(data_rate_bps(4.2, bandwidth_hz), 20e6 * 4 * 378 / 1024.0);
  EXPECT_DOUBLE_EQ(data_rate_bps(10.0, bandwidth_hz), 20e6 * 6 * 466 / 1024.0);
  EXPECT_DOUBLE_EQ(data_rate_bps(nullptr, bandwidth_hz), 0.0);
  // The named thresholds: the lower bounds of MCS 1, 5 and 11; qpsk is Gamma's default.
  const auto named = named_sinr_thresholds();
  ASSERT_EQ(named.size(), 3u);
  EXPECT_EQ(named[0].name, "qpsk");
  EXPECT_EQ(named[0].sinr_db(), -4.4);
  EXPECT_EQ(named[0].sinr_db(), kQpskSinrThresholdDb);
  EXPECT_EQ(named[1].name, "16qam");
  EXPECT_EQ(named[1].sinr_db(), 4.2);
  EXPECT_EQ(named[2].name, "64qam");
  EXPECT_EQ(named[2].sinr_db(), 10.0);
  for (const NamedSinrThreshold& threshold : named)
    EXPECT_EQ(mcs_for_sinr(threshold.sinr_db())->index, threshold.mcs_index) << threshold.name;
}

// ---------------------------------------------------------------------------------------------
// Energy, eqs. (18)-(20)

TEST(UavbsEnergy, ReferencePowers) {
  const RotorcraftParams rotorcraft;
  EXPECT_NEAR(rotorcraft.weight_n(), 13.484, kThreeDecimals);
  EXPECT_NEAR(blade_profile_power_w(rotorcraft), 79.856, kThreeDecimals);
  EXPECT_NEAR(induced_power_w(rotorcraft), 49.064, kThreeDecimals);
  EXPECT_NEAR(hover_power_w(rotorcraft), 128.920, kThreeDecimals);
  EXPECT_NEAR(propulsion_power_w(rotorcraft, 20.0), 170.330, kThreeDecimals);
  EXPECT_NEAR(propulsion_power_w(rotorcraft, 0.0), hover_power_w(rotorcraft), 1e-12);
  EXPECT_DOUBLE_EQ(battery_energy_j(5870, 15.2), 321206.4);
  EXPECT_NO_THROW(validate_rotorcraft_params(rotorcraft));
  RotorcraftParams broken;
  broken.rotor_radius_m = 0.0;
  EXPECT_THROW(validate_rotorcraft_params(broken), Error);
}

TEST(UavbsEnergy, PaperAndPhysicalMoveModels) {
  const RotorcraftParams rotorcraft;
  const double hover_w = hover_power_w(rotorcraft);
  const double flight_w = propulsion_power_w(rotorcraft, 20.0);
  SlotEnergyParams slot;  // 30 s, 5 m, 20 m/s
  SlotEnergyCosts paper = slot_energy_costs(rotorcraft, slot);
  EXPECT_NEAR(paper.hover_j, hover_w * 30.0, 1e-9);
  EXPECT_NEAR(paper.move_j, flight_w * 30.0, 1e-9);
  EXPECT_NEAR(paper.move_j, 5109.906, kThreeDecimals);
  slot.move_model = MoveEnergyModel::physical;
  const SlotEnergyCosts physical = slot_energy_costs(rotorcraft, slot);
  EXPECT_NEAR(physical.hover_j, paper.hover_j, 1e-9);
  EXPECT_NEAR(physical.move_j, flight_w * 0.25 + hover_w * 29.75, 1e-9);
  EXPECT_GT(physical.move_j, physical.hover_j);
  EXPECT_LT(physical.move_j, paper.move_j);
  // A step longer than a slot of flight is capped at the slot.
  slot.grid_step_m = 1000.0;
  EXPECT_NEAR(slot_energy_costs(rotorcraft, slot).move_j, paper.move_j, 1e-9);
  EXPECT_EQ(parse_move_energy_model("physical"), MoveEnergyModel::physical);
  EXPECT_FALSE(parse_move_energy_model("exact"));
  slot.speed_m_s = 0.0;
  EXPECT_THROW(validate_slot_energy_params(slot), Error);
}

TEST(UavbsEnergy, ChargeClipsAtZero) {
  EnergyCharge charge = charge_energy(1000.0, 300.0);
  EXPECT_DOUBLE_EQ(charge.remaining_j, 700.0);
  EXPECT_DOUBLE_EQ(charge.spent_j, 300.0);
  charge = charge_energy(200.0, 300.0);
  EXPECT_DOUBLE_EQ(charge.remaining_j, 0.0);
  EXPECT_DOUBLE_EQ(charge.spent_j, 200.0);
  charge = charge_energy(0.0, 300.0);
  EXPECT_DOUBLE_EQ(charge.remaining_j, 0.0);
  EXPECT_DOUBLE_EQ(charge.spent_j, 0.0);
  // A full battery lasts floor(E0 / (P_h delta_t)) hovering slots under the paper's rule.
  const RotorcraftParams rotorcraft;
  const double cost = slot_energy_costs(rotorcraft, SlotEnergyParams{}).hover_j;
  double energy = battery_energy_j(5870, 15.2);
  int slots = 0;
  while (energy > 0.0) {
    energy = charge_energy(energy, cost).remaining_j;
    ++slots;
  }
  EXPECT_EQ(slots, static_cast<int>(std::ceil(321206.4 / cost)));
  EXPECT_EQ(energy, 0.0);
}

// ---------------------------------------------------------------------------------------------
// Regions and layout

TEST(UavbsRegions, BoundsOfEachSide) {
  const Building building;
  const RegionParams params;
  const std::vector<OperationalRegion> regions = operational_regions(building, params, 4);
  ASSERT_EQ(regions.size(), 4u);
  expect_vec_near(regions[0].lower_m, Vec3(45, 0, 2.5), 0.0);
  expect_vec_near(regions[0].upper_m, Vec3(60, 40, 47.5), 0.0);
  expect_vec_near(regions[1].lower_m, Vec3(0, 45, 2.5), 0.0);
  expect_vec_near(regions[1].upper_m, Vec3(40, 60, 47.5), 0.0);
  expect_vec_near(regions[2].lower_m, Vec3(-20, 0, 2.5), 0.0);
  expect_vec_near(regions[2].upper_m, Vec3(-5, 40, 47.5), 0.0);
  expect_vec_near(regions[3].lower_m, Vec3(0, -20, 2.5), 0.0);
  expect_vec_near(regions[3].upper_m, Vec3(40, -5, 47.5), 0.0);
  EXPECT_EQ(regions[0].side, Side::east);
  EXPECT_EQ(regions[3].side, Side::south);
  EXPECT_EQ(side_name(Side::north), "north");
  EXPECT_EQ(regions[0].offset_axis(), 0);
  EXPECT_EQ(regions[1].offset_axis(), 1);
  EXPECT_EQ(regions[2].along_axis(), 1);
  EXPECT_EQ((regions[0].grid_counts()), (std::array<int, 3>{4, 9, 10}));
  EXPECT_EQ((regions[1].grid_counts()), (std::array<int, 3>{9, 4, 10}));
  EXPECT_THROW(operational_regions(building, params, 5), Error);
  EXPECT_EQ(operational_regions(building, params, 1).size(), 1u);
}

TEST(UavbsRegions, GridAndContains) {
  const Building building;
  const OperationalRegion west = operational_region(building, Side::west, RegionParams{});
  EXPECT_TRUE(west.is_on_grid(Vec3(-10, 15, 2.5)));
  EXPECT_TRUE(west.is_on_grid(Vec3(-20, 40, 47.5)));
  EXPECT_TRUE(west.is_on_grid(west.grid_point({3, 8, 9})));
  EXPECT_FALSE(west.is_on_grid(Vec3(-10, 15, 5.0)));  // z between grid lines
  EXPECT_FALSE(west.is_on_grid(Vec3(-12, 15, 2.5)));
  EXPECT_FALSE(west.is_on_grid(Vec3(-25, 15, 2.5)));  // on a grid line, outside
  EXPECT_TRUE(west.contains(Vec3(-12, 15, 5.0)));
  EXPECT_TRUE(west.contains(Vec3(-5, 0, 2.5)));
  EXPECT_FALSE(west.contains(Vec3(-4.9, 10, 10)));
  EXPECT_FALSE(west.contains(Vec3(-10, 40.1, 10)));
  EXPECT_FALSE(west.contains(Vec3(-10, 10, 50)));
  // Every grid point is on the grid; one step beyond is outside.
  const std::array<int, 3> counts = west.grid_counts();
  for (int i = 0; i < counts[0]; ++i)
    for (int j = 0; j < counts[1]; ++j)
      for (int k = 0; k < counts[2]; ++k) ASSERT_TRUE(west.is_on_grid(west.grid_point({i, j, k})));
  EXPECT_FALSE(west.contains(west.grid_point({counts[0], 0, 0})));
  expect_vec_near(west.normalised(Vec3(-20, 40, 25)), Vec3(0, 1, 0.5), 1e-12);
}

// OperationalRegion::kPositionTolerance_m = 1 um: contains() admits a point at most that far
// outside the box on any face, is_on_grid() a coordinate at most that far off a grid line on
// either side; 10% beyond the tolerance is refused.
TEST(UavbsRegions, PositionToleranceIsOneMicrometreOnEveryFaceAndGridLine) {
  EXPECT_EQ(OperationalRegion::kPositionTolerance_m, 1e-6);
  const double just_within_m = 0.9e-6, just_beyond_m = 1.1e-6;
  const OperationalRegion west = operational_region(Building{}, Side::west, RegionParams{});
  // The box [-20, -5] x [0, 40] x [2.5, 47.5], from a grid point inside it.
  const Vec3 inside(-10, 15, 2.5 + 5 * 4);
  for (int axis = 0; axis < 3; ++axis) {
    SCOPED_TRACE(axis);
    for (const bool upper : {false, true}) {
      Vec3 point = inside;
      const double face_m = upper ? west.upper_m[axis] : west.lower_m[axis], outward = upper ? 1.0 : -1.0;
      point[axis] = face_m + outward * just_within_m;
      EXPECT_TRUE(west.contains(point)) << (upper ? "upper" : "lower");
      EXPECT_TRUE(west.is_on_grid(point)) << (upper ? "upper" : "lower") << ": every face is a grid line here";
      point[axis] = face_m + outward * just_beyond_m;
      EXPECT_FALSE(west.contains(point)) << (upper ? "upper" : "lower");
      // Exactly the tolerance away is still inside: the bounds are closed.
      point[axis] = upper ? face_m + OperationalRegion::kPositionTolerance_m : face_m - OperationalRegion::kPositionTolerance_m;
      EXPECT_TRUE(west.contains(point)) << (upper ? "upper" : "lower") << ", at the tolerance";
    }
    // Off an interior grid line, on either side.
    for (const double side : {-1.0, 1.0}) {
      Vec3 point = inside;
      point[axis] += side * just_within_m;
      EXPECT_TRUE(west.is_on_grid(point)) << side;
      point[axis] = inside[axis] + side * just_beyond_m;
      EXPECT_FALSE(west.is_on_grid(point)) << side;
      EXPECT_TRUE(west.contains(point));
    }
  }
}

// validate_region_params takes the same tolerance: a start offset within 1 um of [min, max] and
// of a grid point of both the east/north grid (from min_offset_m) and the west/south one (from
// max_offset_m) is accepted, 1.1 um is refused.
TEST(UavbsRegions, StartOffsetValidationHasThePositionTolerance) {
  const double just_within_m = 0.9e-6, just_beyond_m = 1.1e-6;
  const auto with_start = [](double start_offset_m, double max_offset_m = 20.0) {
    RegionParams params;  // min 5, max 20, step 5
    params.start_offset_m = start_offset_m;
    params.max_offset_m = max_offset_m;
    return params;
  };
  // The range [5, 20].
  EXPECT_NO_THROW(validate_region_params(with_start(20.0 + just_within_m)));
  EXPECT_THROW(validate_region_params(with_start(20.0 + just_beyond_m)), Error);
  EXPECT_NO_THROW(validate_region_params(with_start(5.0 - just_within_m)));
  EXPECT_THROW(validate_region_params(with_start(5.0 - just_beyond_m)), Error);
  // A grid point inside the range, on both grids.
  for (const double side : {-1.0, 1.0}) {
    EXPECT_NO_THROW(validate_region_params(with_start(10.0 + side * just_within_m))) << side;
    try {
      validate_region_params(with_start(10.0 + side * just_beyond_m));
      ADD_FAILURE() << "a start offset 1.1 um off the grid was accepted (" << side << ")";
    } catch (const Error& error) {
      EXPECT_NE(std::string(error.what()).find("is not a grid point"), std::string::npos) << error.what();
    }
  }
  // The west/south grid alone: max_offset_m off the east/north grid moves it.
  EXPECT_NO_THROW(validate_region_params(with_start(10.0, 20.0 + just_within_m)));
  EXPECT_THROW(validate_region_params(with_start(10.0, 20.0 + just_beyond_m)), Error);
}

// A refusal prints each number as the shortest text that reads back as it: 1e300 in six
// characters, not three hundred digits, and -1e-9 not as "-0".
TEST(UavbsRegions, RefusalsPrintNumbersAsTheyReadBack) {
  const auto message = [](const RegionParams& params) {
    return marl::testing::error_of([&] { validate_region_params(params); });
  };
  RegionParams huge;  // min 5, max 20, start 10
  huge.grid_step_m = 1e300;
  const std::string huge_text = message(huge);
  EXPECT_NE(huge_text.find("uav.grid_step_m = 1e+300)"), std::string::npos) << huge_text;
  EXPECT_NE(huge_text.find("uav.start_offset_m: 10 is not a grid point"), std::string::npos) << huge_text;
  EXPECT_LT(huge_text.size(), 200u) << huge_text;
  RegionParams tiny;
  tiny.grid_step_m = -1e-9;
  EXPECT_NE(message(tiny).find("must be > 0, got -1e-09"), std::string::npos) << message(tiny);
  RegionParams outside;
  outside.start_offset_m = 20.25;
  EXPECT_NE(message(outside).find("= [5, 20], got 20.25"), std::string::npos) << message(outside);
}

// grid_counts() admits rounding of 1e-9 grid steps: an extent that many steps short of a whole
// number still has its last grid point, a little shorter loses it.
TEST(UavbsRegions, GridCountsAdmitAnExtentOneNanostepShort) {
  OperationalRegion region;
  region.grid_step_m = 5.0;
  region.lower_m = Vec3(0, 0, 0);
  region.upper_m = Vec3(15.0 - 5.0 * 0.9e-9, 15.0, 15.0 - 5.0 * 1.1e-9);
  EXPECT_EQ(region.grid_counts(), (std::array<int, 3>{4, 4, 3}));
}

TEST(UavbsRegions, Validation) {
  RegionParams params;
  EXPECT_NO_THROW(validate_region_params(params));
  params.min_offset_m = 0.0;
  EXPECT_THROW(validate_region_params(params), Error);
  params = RegionParams{};
  params.start_offset_m = 12.0;
  EXPECT_THROW(validate_region_params(params), Error);
  params.start_offset_m = 25.0;
  EXPECT_THROW(validate_region_params(params), Error);
  params = RegionParams{};
  params.grid_step_m = 0.0;
  EXPECT_THROW(validate_region_params(params), Error);

  Building building;
  EXPECT_NO_THROW(validate_building(building));
  building.floors = 0;
  EXPECT_THROW(validate_building(building), Error);
  building = Building{};
  building.walls.push_back({WallAxis::y, 45.0, 0.0, 10.0, 0.0, 5.0});
  EXPECT_THROW(validate_building(building), Error);
  building.walls.back() = {WallAxis::y, 20.0, 10.0, 5.0, 0.0, 5.0};
  EXPECT_THROW(validate_building(building), Error);

  UserLayoutParams users;
  EXPECT_NO_THROW(validate_user_layout_params(Building{}, users));
  users.height_m = 5.0;
  EXPECT_THROW(validate_user_layout_params(Building{}, users), Error);
}

TEST(UavbsLayout, SamplesLieInsideBuildingAndRegions) {
  const Building building;
  const RegionParams region_params;
  const std::vector<OperationalRegion> regions = operational_regions(building, region_params, 4);
  UserLayoutParams user_params;
  user_params.count = 400;
  Rng rng(7);
  const Layout layout =
      sample_layout(building, user_params, regions, region_params.start_offset_m, rng);
  ASSERT_EQ(layout.users_m.size(), 400u);
  ASSERT_EQ(layout.uav_starts_m.size(), 4u);
  std::set<int> floors;
  for (const Vec3& user : layout.users_m) {
    ASSERT_TRUE(strictly_inside(building, user));
    EXPECT_GE(user.x(), 0.5);
    EXPECT_LE(user.x(), 39.5);
    EXPECT_GE(user.y(), 0.5);
    EXPECT_LE(user.y(), 39.5);
    const int floor = floor_index(building, user.z());
    EXPECT_NEAR(user.z(), floor * 5.0 + 1.0, 1e-12);
    floors.insert(floor);
  }
  EXPECT_EQ(floors.size(), 10u);  // all floors drawn (400 users)
  const std::array<Vec3, 4> facade_distance_axis = {Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(-1, 0, 0),
                                                    Vec3(0, -1, 0)};
  for (std::size_t m = 0; m < 4; ++m) {
    const Vec3& start = layout.uav_starts_m[m];
    EXPECT_TRUE(regions[m].is_on_grid(start)) << start.transpose();
    const int axis = regions[m].offset_axis();
    const double facade = facade_distance_axis[m][axis] > 0 ? 40.0 : 0.0;
    EXPECT_NEAR(std::abs(start[axis] - facade), 10.0, 1e-12);
  }
}

TEST(UavbsLayout, SameSeedSameLayoutDifferentSeedsDiffer) {
  const Building building;
  const std::vector<OperationalRegion> regions = operational_regions(building, RegionParams{}, 4);
  const UserLayoutParams users;
  const auto layout_for = [&](std::uint64_t seed) {
    Rng rng(seed);
    return sample_layout(building, users, regions, 10.0, rng);
  };
  const Layout a = layout_for(42), b = layout_for(42), c = layout_for(43);
  ASSERT_EQ(a.users_m.size(), 40u);
  bool users_differ = false, uavs_differ = false;
  for (std::size_t n = 0; n < a.users_m.size(); ++n) {
    EXPECT_EQ(a.users_m[n], b.users_m[n]);
    users_differ |= a.users_m[n] != c.users_m[n];
  }
  for (std::size_t m = 0; m < 4; ++m) {
    EXPECT_EQ(a.uav_starts_m[m], b.uav_starts_m[m]);
    uavs_differ |= a.uav_starts_m[m] != c.uav_starts_m[m];
  }
  EXPECT_TRUE(users_differ);
  // Start positions have 90 grid choices each; over four UAVs and a few seeds they differ.
  for (std::uint64_t seed = 44; seed < 48 && !uavs_differ; ++seed) {
    const Layout d = layout_for(seed);
    for (std::size_t m = 0; m < 4; ++m) uavs_differ |= a.uav_starts_m[m] != d.uav_starts_m[m];
  }
  EXPECT_TRUE(uavs_differ);
}

TEST(UavbsLayout, StartPositionsCoverTheGrid) {
  const Building building;
  const OperationalRegion north = operational_region(building, Side::north, RegionParams{});
  Rng rng(3);
  std::set<std::pair<double, double>> seen;
  for (int i = 0; i < 3000; ++i) {
    const Vec3 start = sample_start_position(building, north, 10.0, rng);
    ASSERT_TRUE(north.is_on_grid(start));
    ASSERT_DOUBLE_EQ(start.y(), 50.0);
    seen.insert({start.x(), start.z()});
  }
  EXPECT_EQ(seen.size(), 90u);  // 9 along-facade x 10 heights
}

}  // namespace
}  // namespace marl::uavbs
