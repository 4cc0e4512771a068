#pragma once
// The layout CSV of users.layout_file (scenarios/uavbs/MODEL.md section 10.2): a header "x,y,z",
// then one user per row in metres; blank lines and lines starting with '#' are skipped.

#include <string>
#include <vector>

#include "scenarios/uavbs/geometry.h"

namespace marl::uavbs {

// Reads a layout CSV; errors (marl::Error) name the file and line. The positions are not checked
// against a building here (UavbsConfig::from_params does that).
std::vector<Vec3> read_layout_file(const std::string& path);

}  // namespace marl::uavbs
