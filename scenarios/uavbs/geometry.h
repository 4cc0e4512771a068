#pragma once
// Geometry of the uavbs scenario (docs: scenarios/uavbs/MODEL.md, sections 1 and 2): the
// building box and its floors, the point where a user's uplink leaves the box (P_int, paper
// eq. 7 generalised to every face), interior walls, the UAVs' operational regions (constraint
// C5) and the random layout of users and UAV start positions.
//
// Coordinates are metres in the building frame: the building is [0, xb] x [0, yb] x [0, zb].
// Everything here is pure; the only randomness comes from the marl::Rng passed in.

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "framework/core/rng.h"

namespace marl::uavbs {

using Vec3 = Eigen::Vector3d;

// ---------------------------------------------------------------------------------------------
// Building and interior walls

// The plane an interior wall lies in: WallAxis::x is the plane x = at_m, whose extent
// [from_m, to_m] is along y; WallAxis::y is the plane y = at_m, extent along x.
enum class WallAxis { x, y };

// A vertical rectangle inside the building ("Scenario 2: with walls"; `[[building.walls]]`).
// The initial values are the defaults of a [[building.walls]] entry: a full-height wall across
// the default building at x = 20 m.
struct InteriorWall {
  WallAxis axis = WallAxis::x;
  double at_m = 20.0;   // the wall's coordinate on `axis`
  double from_m = 0.0;  // extent along the other horizontal axis, from_m <= to_m
  double to_m = 40.0;
  double z_from_m = 0.0;  // vertical extent, z_from_m <= z_to_m
  double z_to_m = 50.0;
};

struct Building {
  Vec3 size_m = Vec3(40.0, 40.0, 50.0);  // building.size_m = [xb, yb, zb]
  int floors = 10;                       // building.floors
  std::vector<InteriorWall> walls;       // building.walls (default: none)

  double floor_height_m() const { return size_m.z() / floors; }  // hf = zb / floors
};

// Throws marl::Error when the building is unusable (non-positive size or floor count, a wall
// with reversed or out-of-building extents).
void validate_building(const Building& building);

// Heights within this distance below a floor's base count as that floor (see floor_index).
inline constexpr double kFloorBaseTolerance_m = 1e-9;

// The floor of height z, eq. (11)'s floor(z / hf): floor k spans z in [k*hf, (k+1)*hf), with
// its base lowered by kFloorBaseTolerance_m so that rounding in an exit point's height never
// moves a point lying on a slab (the roof, a floor's base) to the floor below. Not clamped: the
// roof z = zb gives `floors` (a signal leaving through the roof crosses the top slab) and z < 0
// gives -1, -2, ...
int floor_index(const Building& building, double z_m);

// floor_index() as a double, for z >= -kFloorBaseTolerance_m and z / hf < 2^31, without a
// division or a branch (the channel kernel uses it; the per-pair path uses it through
// floor_index, so both count the same floors).
inline double floor_index_of_height(double z_m, double inverse_floor_height) {
  const double floors = (z_m + kFloorBaseTolerance_m) * inverse_floor_height;
  return static_cast<double>(static_cast<std::int32_t>(floors));  // truncation = floor here
}

// True when the point lies strictly inside the box (not on a face).
bool strictly_inside(const Building& building, const Vec3& point_m);

// ---------------------------------------------------------------------------------------------
// Exit point of a segment from the box (slab method)

// Where the segment inside -> outside leaves the box [0, size]: point = inside + fraction *
// (outside - inside). `face_axis` is the axis (0 x, 1 y, 2 z) of the face it leaves through, or
// -1 when `outside` is itself in the box (then fraction = 1 and point = outside).
struct BoxExit {
  double fraction = 1.0;
  int face_axis = -1;
};

// Slab method for a start point inside the closed box: per axis, the fraction of `direction`
// after which the segment reaches the face it points at, |face - inside| / |direction| (+inf
// when the direction has no component on that axis); the exit is the smallest of these and 1
// (ties go to the lower axis). Inline because the channel kernel (path_loss.cc) uses exactly
// this arithmetic, so that fast and slow paths agree bit for bit.
inline double axis_exit_fraction(double size, double inside, double direction) {
  const double face = direction < 0.0 ? 0.0 : size;
  return std::abs(face - inside) / std::abs(direction);
}

inline BoxExit box_exit(double size_x, double size_y, double size_z, double inside_x,
                        double inside_y, double inside_z, double direction_x, double direction_y,
                        double direction_z) {
  const double fraction_x = axis_exit_fraction(size_x, inside_x, direction_x);
  const double fraction_y = axis_exit_fraction(size_y, inside_y, direction_y);
  const double fraction_z = axis_exit_fraction(size_z, inside_z, direction_z);
  BoxExit exit;
  exit.face_axis = fraction_x < exit.fraction ? 0 : exit.face_axis;
  exit.fraction = fraction_x < exit.fraction ? fraction_x : exit.fraction;
  exit.face_axis = fraction_y < exit.fraction ? 1 : exit.face_axis;
  exit.fraction = fraction_y < exit.fraction ? fraction_y : exit.fraction;
  exit.face_axis = fraction_z < exit.fraction ? 2 : exit.face_axis;
  exit.fraction = fraction_z < exit.fraction ? fraction_z : exit.fraction;
  return exit;
}

// Whether every segment from a point strictly inside the box to `outside` leaves through the
// single face on `axis` (0 or 1) that `outside` lies beyond: true when `outside` is strictly
// beyond that face and within [0, size] on the other two axes. Then box_exit's fraction is
// exactly axis_exit_fraction(size[axis], inside[axis], direction[axis]) (the other axes give
// fractions >= 1), which lets the channel kernel skip the other two axes.
bool exits_through_facing_facade(const Vec3& size_m, const Vec3& outside_m, int axis);

struct ExitPoint {
  Vec3 point_m = Vec3::Zero();  // P_int
  double fraction = 1.0;        // P_int = inside + fraction * (outside - inside)
  int face_axis = -1;           // 0 x, 1 y, 2 z; -1: `outside` is not outside the box
};

// P_int of the segment from `inside_m` (a point of the closed box, e.g. a user) to `outside_m`
// (e.g. a UAV). Agrees with the paper's eq. (7) on the faces x = xb and y = yb. The coordinate
// of the exit face is set exactly to the face's value (0 or size).
ExitPoint building_exit_point(const Building& building, const Vec3& inside_m,
                              const Vec3& outside_m);

// ---------------------------------------------------------------------------------------------
// Interior walls crossed by a segment

// Whether the segment start + s * direction, 0 < s < fraction_limit, passes through the wall,
// written with the wall's own axes: `normal` is the coordinate on the wall's axis, `along` the
// other horizontal one. Touching the wall's plane at an end of the segment is not a crossing;
// the rectangle's edges count as part of it. Inline and branch-free for the kernel.
inline bool crosses_wall(const InteriorWall& wall, double start_normal, double direction_normal,
                         double start_along, double direction_along, double start_z,
                         double direction_z, double fraction_limit) {
  const double s = (wall.at_m - start_normal) / direction_normal;  // +-inf or NaN when parallel
  const double along = start_along + s * direction_along;
  const double z = start_z + s * direction_z;
  return (s > 0.0) & (s < fraction_limit) & (along >= wall.from_m) & (along <= wall.to_m) &
         (z >= wall.z_from_m) & (z <= wall.z_to_m);
}

// The number of walls the segment start + s * direction, 0 < s < fraction_limit, crosses. The
// channel counts the walls on u -> P_int as start = u, direction = l - u, fraction_limit = the
// exit fraction.
int count_walls_crossed(std::span<const InteriorWall> walls, const Vec3& start_m,
                        const Vec3& direction_m, double fraction_limit);

// The number of walls crossed by the segment from_m -> to_m (open at both ends).
int count_walls_crossed_between(std::span<const InteriorWall> walls, const Vec3& from_m,
                                const Vec3& to_m);

// ---------------------------------------------------------------------------------------------
// Operational regions of the UAVs (constraint C5)

// One UAV per side, in this order (uav index = side index).
enum class Side { east = 0, north = 1, west = 2, south = 3 };
inline constexpr int kSideCount = 4;
std::string_view side_name(Side side);

struct RegionParams {
  double min_offset_m = 5.0;     // uav.min_offset_m: closest distance to the facade
  double max_offset_m = 20.0;    // uav.max_offset_m
  double z_min_m = 2.5;          // uav.z_min_m
  double z_max_m = 47.5;         // uav.z_max_m
  double grid_step_m = 5.0;      // uav.grid_step_m (g)
  double start_offset_m = 10.0;  // uav.start_offset_m (the paper's h)
};

// Throws marl::Error when the regions are unusable: non-positive offsets (a UAV could touch
// the building, the u == l case the channel excludes), min > max, empty height range,
// non-positive grid step, or a start offset that is outside [min, max] or not a grid point.
void validate_region_params(const RegionParams& params);

// The closed box [lower_m, upper_m] a UAV may occupy, and its grid (lower corner plus
// multiples of grid_step_m on each axis, up to upper_m).
struct OperationalRegion {
  Side side = Side::east;
  Vec3 lower_m = Vec3::Zero();
  Vec3 upper_m = Vec3::Zero();
  double grid_step_m = 5.0;

  // The axis of the distance from the facade (0 for east/west, 1 for north/south) and of the
  // along-facade coordinate (the other horizontal axis).
  int offset_axis() const { return side == Side::east || side == Side::west ? 0 : 1; }
  int along_axis() const { return 1 - offset_axis(); }

  // Grid points per axis: floor((upper - lower) / g) + 1.
  std::array<int, 3> grid_counts() const;
  // lower_m + index * g, index per axis in [0, grid_counts()).
  Vec3 grid_point(const std::array<int, 3>& index) const;
  // Inside the closed box, up to kPositionTolerance_m.
  bool contains(const Vec3& point_m) const;
  // contains() and every coordinate within kPositionTolerance_m of a grid line.
  bool is_on_grid(const Vec3& point_m) const;
  // (point - lower) / (upper - lower) per axis (0.5 on an axis of zero extent).
  Vec3 normalised(const Vec3& point_m) const;

  static constexpr double kPositionTolerance_m = 1e-6;
};

// The region of the UAV on `side`: distance from its facade in [min_offset_m, max_offset_m],
// along-facade coordinate in [0, xb] (north/south) or [0, yb] (east/west), z in
// [z_min_m, z_max_m]. East: x in [xb + min, xb + max]; west: x in [-max, -min]; north and
// south likewise on y.
OperationalRegion operational_region(const Building& building, Side side,
                                     const RegionParams& params);

// The regions of UAVs 0..uav_count-1 (1 <= uav_count <= 4), in side order.
std::vector<OperationalRegion> operational_regions(const Building& building,
                                                   const RegionParams& params, int uav_count);

// ---------------------------------------------------------------------------------------------
// Random layout

struct UserLayoutParams {
  int count = 40;         // users.count
  double margin_m = 0.5;  // users.margin_m: distance kept from the outer walls
  double height_m = 1.0;  // users.height_m: height above the floor, 0 < height_m < hf
};

// Throws marl::Error when users could not be drawn strictly inside the building.
void validate_user_layout_params(const Building& building, const UserLayoutParams& params);

// Users in index order; per user, in this order: floor k = uniform_int(floors), x uniform in
// [margin, xb - margin], y uniform in [margin, yb - margin]; z = k * hf + height_m.
std::vector<Vec3> sample_user_positions(const Building& building, const UserLayoutParams& params,
                                        Rng& rng);

// A start position in `region`: start_offset_m from the facade, the along-facade coordinate
// then the height drawn uniformly over the grid points (in that order).
Vec3 sample_start_position(const Building& building, const OperationalRegion& region,
                           double start_offset_m, Rng& rng);

struct Layout {
  std::vector<Vec3> users_m;
  std::vector<Vec3> uav_starts_m;  // one per region, in region order
};

// All users first (sample_user_positions), then one start position per region, in order.
Layout sample_layout(const Building& building, const UserLayoutParams& users,
                     std::span<const OperationalRegion> regions, double start_offset_m, Rng& rng);

}  // namespace marl::uavbs
