#include "scenarios/uavbs/geometry.h"

#include <algorithm>
#include <cstdint>
#include <string>

#include <fmt/format.h>

#include "framework/core/error.h"

namespace marl::uavbs {

namespace {

// The shortest text that reads back as `value` ("10", "0.25", "1e+300", "1e-09"): a fixed six
// decimals would print 1e300 with 300 digits and 1e-9 as 0.
std::string number(double value) { return fmt::format("{}", value); }

// True when value is within tolerance of origin + k * step for an integer k.
bool near_multiple(double value, double origin, double step, double tolerance) {
  const double steps = (value - origin) / step;
  return std::abs(steps - std::round(steps)) * step <= tolerance;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Building

void validate_building(const Building& building) {
  for (int axis = 0; axis < 3; ++axis) {
    if (!(building.size_m[axis] > 0.0) || !std::isfinite(building.size_m[axis])) {
      throw Error("building.size_m: every size must be a positive number of metres, got " +
                  number(building.size_m[axis]));
    }
  }
  if (building.floors < 1) {
    throw Error("building.floors: must be at least 1, got " + std::to_string(building.floors));
  }
  for (std::size_t i = 0; i < building.walls.size(); ++i) {
    const InteriorWall& wall = building.walls[i];
    const std::string where = "building.walls[" + std::to_string(i) + "]: ";
    const int normal_axis = wall.axis == WallAxis::x ? 0 : 1;
    const int along_axis = 1 - normal_axis;
    if (!(wall.at_m > 0.0 && wall.at_m < building.size_m[normal_axis])) {
      throw Error(where + "at_m = " + number(wall.at_m) +
                  " must lie strictly inside the building (0, " +
                  number(building.size_m[normal_axis]) + ")");
    }
    if (!(wall.from_m <= wall.to_m) || wall.from_m < 0.0 ||
        wall.to_m > building.size_m[along_axis]) {
      throw Error(where + "need 0 <= from_m <= to_m <= " + number(building.size_m[along_axis]) +
                  ", got from_m = " + number(wall.from_m) + ", to_m = " + number(wall.to_m));
    }
    if (!(wall.z_from_m <= wall.z_to_m) || wall.z_from_m < 0.0 ||
        wall.z_to_m > building.size_m.z()) {
      throw Error(where + "need 0 <= z_from_m <= z_to_m <= " + number(building.size_m.z()) +
                  ", got z_from_m = " + number(wall.z_from_m) +
                  ", z_to_m = " + number(wall.z_to_m));
    }
  }
}

int floor_index(const Building& building, double z_m) {
  const double inverse_floor_height = 1.0 / building.floor_height_m();
  if (z_m < -kFloorBaseTolerance_m) {
    return static_cast<int>(std::floor((z_m + kFloorBaseTolerance_m) * inverse_floor_height));
  }
  return static_cast<int>(floor_index_of_height(z_m, inverse_floor_height));
}

bool strictly_inside(const Building& building, const Vec3& point_m) {
  for (int axis = 0; axis < 3; ++axis) {
    if (!(point_m[axis] > 0.0 && point_m[axis] < building.size_m[axis])) return false;
  }
  return true;
}

bool exits_through_facing_facade(const Vec3& size_m, const Vec3& outside_m, int axis) {
  if (!(outside_m[axis] > size_m[axis] || outside_m[axis] < 0.0)) return false;
  for (int other = 0; other < 3; ++other) {
    if (other == axis) continue;
    if (!(outside_m[other] >= 0.0 && outside_m[other] <= size_m[other])) return false;
  }
  return true;
}

ExitPoint building_exit_point(const Building& building, const Vec3& inside_m,
                              const Vec3& outside_m) {
  const Vec3 direction = outside_m - inside_m;
  const BoxExit exit =
      box_exit(building.size_m.x(), building.size_m.y(), building.size_m.z(), inside_m.x(),
               inside_m.y(), inside_m.z(), direction.x(), direction.y(), direction.z());
  ExitPoint result;
  result.fraction = exit.fraction;
  result.face_axis = exit.face_axis;
  if (exit.face_axis < 0) {
    result.point_m = outside_m;
    return result;
  }
  result.point_m = inside_m + exit.fraction * direction;
  const int axis = exit.face_axis;
  result.point_m[axis] = direction[axis] < 0.0 ? 0.0 : building.size_m[axis];
  return result;
}

// ---------------------------------------------------------------------------------------------
// Walls

int count_walls_crossed(std::span<const InteriorWall> walls, const Vec3& start_m,
                        const Vec3& direction_m, double fraction_limit) {
  int crossed = 0;
  for (const InteriorWall& wall : walls) {
    const int normal = wall.axis == WallAxis::x ? 0 : 1;
    const int along = 1 - normal;
    crossed += crosses_wall(wall, start_m[normal], direction_m[normal], start_m[along],
                            direction_m[along], start_m.z(), direction_m.z(), fraction_limit)
                   ? 1
                   : 0;
  }
  return crossed;
}

int count_walls_crossed_between(std::span<const InteriorWall> walls, const Vec3& from_m,
                                const Vec3& to_m) {
  return count_walls_crossed(walls, from_m, to_m - from_m, 1.0);
}

// ---------------------------------------------------------------------------------------------
// Regions

std::string_view side_name(Side side) {
  switch (side) {
    case Side::east:
      return "east";
    case Side::north:
      return "north";
    case Side::west:
      return "west";
    case Side::south:
      return "south";
  }
  return "unknown";
}

void validate_region_params(const RegionParams& params) {
  if (!(params.min_offset_m > 0.0)) {
    throw Error("uav.min_offset_m: must be > 0 so that a UAV never touches the building, got " +
                number(params.min_offset_m));
  }
  if (!(params.max_offset_m >= params.min_offset_m)) {
    throw Error("uav.max_offset_m: must be >= uav.min_offset_m (" + number(params.min_offset_m) +
                "), got " + number(params.max_offset_m));
  }
  if (!(params.z_max_m >= params.z_min_m)) {
    throw Error("uav.z_max_m: must be >= uav.z_min_m (" + number(params.z_min_m) + "), got " +
                number(params.z_max_m));
  }
  if (!(params.grid_step_m > 0.0)) {
    throw Error("uav.grid_step_m: must be > 0, got " + number(params.grid_step_m));
  }
  const double tolerance = OperationalRegion::kPositionTolerance_m;
  if (params.start_offset_m < params.min_offset_m - tolerance ||
      params.start_offset_m > params.max_offset_m + tolerance) {
    throw Error("uav.start_offset_m: must lie in [uav.min_offset_m, uav.max_offset_m] = [" +
                number(params.min_offset_m) + ", " + number(params.max_offset_m) + "], got " +
                number(params.start_offset_m));
  }
  // East/north regions start their grid at min_offset, west/south at -max_offset; the start
  // offset must be a grid point for both.
  if (!near_multiple(params.start_offset_m, params.min_offset_m, params.grid_step_m, tolerance) ||
      !near_multiple(params.start_offset_m, params.max_offset_m, params.grid_step_m, tolerance)) {
    throw Error("uav.start_offset_m: " + number(params.start_offset_m) +
                " is not a grid point of the region (min_offset_m, max_offset_m and start_offset_m "
                "must differ by multiples of uav.grid_step_m = " +
                number(params.grid_step_m) + ")");
  }
}

std::array<int, 3> OperationalRegion::grid_counts() const {
  std::array<int, 3> counts{};
  for (int axis = 0; axis < 3; ++axis) {
    const double steps = (upper_m[axis] - lower_m[axis]) / grid_step_m;
    counts[axis] = static_cast<int>(std::floor(steps + 1e-9)) + 1;
  }
  return counts;
}

Vec3 OperationalRegion::grid_point(const std::array<int, 3>& index) const {
  return Vec3(lower_m.x() + index[0] * grid_step_m, lower_m.y() + index[1] * grid_step_m,
              lower_m.z() + index[2] * grid_step_m);
}

bool OperationalRegion::contains(const Vec3& point_m) const {
  for (int axis = 0; axis < 3; ++axis) {
    if (!(point_m[axis] >= lower_m[axis] - kPositionTolerance_m &&
          point_m[axis] <= upper_m[axis] + kPositionTolerance_m)) {
      return false;
    }
  }
  return true;
}

bool OperationalRegion::is_on_grid(const Vec3& point_m) const {
  if (!contains(point_m)) return false;
  for (int axis = 0; axis < 3; ++axis) {
    if (!near_multiple(point_m[axis], lower_m[axis], grid_step_m, kPositionTolerance_m))
      return false;
  }
  return true;
}

Vec3 OperationalRegion::normalised(const Vec3& point_m) const {
  Vec3 result;
  for (int axis = 0; axis < 3; ++axis) {
    const double extent = upper_m[axis] - lower_m[axis];
    result[axis] = extent > 0.0 ? (point_m[axis] - lower_m[axis]) / extent : 0.5;
  }
  return result;
}

OperationalRegion operational_region(const Building& building, Side side,
                                     const RegionParams& params) {
  OperationalRegion region;
  region.side = side;
  region.grid_step_m = params.grid_step_m;
  const double xb = building.size_m.x();
  const double yb = building.size_m.y();
  region.lower_m.z() = params.z_min_m;
  region.upper_m.z() = params.z_max_m;
  switch (side) {
    case Side::east:
      region.lower_m.head<2>() << xb + params.min_offset_m, 0.0;
      region.upper_m.head<2>() << xb + params.max_offset_m, yb;
      break;
    case Side::north:
      region.lower_m.head<2>() << 0.0, yb + params.min_offset_m;
      region.upper_m.head<2>() << xb, yb + params.max_offset_m;
      break;
    case Side::west:
      region.lower_m.head<2>() << -params.max_offset_m, 0.0;
      region.upper_m.head<2>() << -params.min_offset_m, yb;
      break;
    case Side::south:
      region.lower_m.head<2>() << 0.0, -params.max_offset_m;
      region.upper_m.head<2>() << xb, -params.min_offset_m;
      break;
  }
  return region;
}

std::vector<OperationalRegion> operational_regions(const Building& building,
                                                   const RegionParams& params, int uav_count) {
  if (uav_count < 1 || uav_count > kSideCount) {
    throw Error("uav.count: the side layout supports 1 to 4 UAVs, got " +
                std::to_string(uav_count));
  }
  std::vector<OperationalRegion> regions;
  regions.reserve(static_cast<std::size_t>(uav_count));
  for (int m = 0; m < uav_count; ++m) {
    regions.push_back(operational_region(building, static_cast<Side>(m), params));
  }
  return regions;
}

// ---------------------------------------------------------------------------------------------
// Layout

void validate_user_layout_params(const Building& building, const UserLayoutParams& params) {
  if (params.count < 1) {
    throw Error("users.count: must be at least 1, got " + std::to_string(params.count));
  }
  const double half_width = 0.5 * std::min(building.size_m.x(), building.size_m.y());
  if (!(params.margin_m > 0.0 && params.margin_m < half_width)) {
    throw Error("users.margin_m: must lie in (0, " + number(half_width) +
                ") so that users stand strictly inside the building, got " +
                number(params.margin_m));
  }
  if (!(params.height_m > 0.0 && params.height_m < building.floor_height_m())) {
    throw Error("users.height_m: must lie in (0, floor height " +
                number(building.floor_height_m()) + "), got " + number(params.height_m));
  }
}

std::vector<Vec3> sample_user_positions(const Building& building, const UserLayoutParams& params,
                                        Rng& rng) {
  const double floor_height = building.floor_height_m();
  std::vector<Vec3> users;
  users.reserve(static_cast<std::size_t>(std::max(params.count, 0)));
  for (int n = 0; n < params.count; ++n) {
    const auto floor =
        static_cast<double>(rng.uniform_int(static_cast<std::uint64_t>(building.floors)));
    const double x = rng.uniform(params.margin_m, building.size_m.x() - params.margin_m);
    const double y = rng.uniform(params.margin_m, building.size_m.y() - params.margin_m);
    users.emplace_back(x, y, floor * floor_height + params.height_m);
  }
  return users;
}

Vec3 sample_start_position(const Building& building, const OperationalRegion& region,
                           double start_offset_m, Rng& rng) {
  const int offset_axis = region.offset_axis();
  const int along_axis = region.along_axis();
  const bool beyond_far_facade = region.side == Side::east || region.side == Side::north;
  Vec3 start;
  start[offset_axis] =
      beyond_far_facade ? building.size_m[offset_axis] + start_offset_m : -start_offset_m;
  const std::array<int, 3> counts = region.grid_counts();
  const auto along_index = rng.uniform_int(static_cast<std::uint64_t>(counts[along_axis]));
  const auto height_index = rng.uniform_int(static_cast<std::uint64_t>(counts[2]));
  start[along_axis] =
      region.lower_m[along_axis] + static_cast<double>(along_index) * region.grid_step_m;
  start.z() = region.lower_m.z() + static_cast<double>(height_index) * region.grid_step_m;
  return start;
}

Layout sample_layout(const Building& building, const UserLayoutParams& users,
                     std::span<const OperationalRegion> regions, double start_offset_m, Rng& rng) {
  Layout layout;
  layout.users_m = sample_user_positions(building, users, rng);
  layout.uav_starts_m.reserve(regions.size());
  for (const OperationalRegion& region : regions) {
    layout.uav_starts_m.push_back(sample_start_position(building, region, start_offset_m, rng));
  }
  return layout;
}

}  // namespace marl::uavbs
